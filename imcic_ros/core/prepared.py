"""A parameter set checked ahead of its use: a node checks a set between two steps
(`prepare`) and applies it between the next two (`check`), each part shorter than a period.
The controller cores (`controller.ImpedanceController`, `robot.arm_controller.ArmController`)
keep one."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, Generic, TypeVar

from imcic_ros.errors import ImcicError

__all__ = ["PreparedCheck"]

S = TypeVar("S")


class PreparedCheck(Generic[S]):
    """The settings that `check(changes)` gave over the settings `current`, kept for the same
    changes over the same settings; a refused set is not kept (its check runs again and says why)."""

    def __init__(self, check: Callable[[Mapping[str, Any]], S]) -> None:
        self._check = check
        self._kept: tuple[object, str, S] | None = None

    def __call__(self, current: object, changes: Mapping[str, Any]) -> S:
        """The settings of `changes` over `current`: the kept ones, or checked now (raises)."""
        kept = self._kept
        if kept is not None and kept[0] is current and kept[1] == repr(sorted(changes.items())):
            return kept[2]
        return self._check(changes)

    def prepare(self, current: object, changes: Mapping[str, Any]) -> None:
        """Check `changes` over `current` now and keep what it gives."""
        self._kept = None
        try:
            settings = self(current, changes)
        except ImcicError:
            return
        self._kept = (current, repr(sorted(changes.items())), settings)
