"""A parameter set checked ahead of its use, in stages: a node checks a set one stage at a
time, each between two steps (`PreparedCheck.stages`), and applies it between two later ones
(`PreparedCheck.__call__` then finds the settings kept), each part a fraction of a period.
The controller cores (`controller.ImpedanceController`, `robot.arm_controller.ArmController`)
keep one.

A check in stages is a generator that yields between its stages and returns the settings
(`Stages`); `complete` runs one through. Each stage runs under `arithmetic_refused`: numpy's
overflow, division by zero and invalid values raise there, and only there (the numpy error
state is not held across a yield, when the control loop runs).
"""

from __future__ import annotations

from collections.abc import Callable, Generator, Iterator, Mapping
from contextlib import contextmanager
from typing import Any, Generic, TypeVar

import numpy as np

from imcic_ros.errors import ImcicError, ParameterError

__all__ = ["PreparedCheck", "Stages", "arithmetic_refused", "complete", "guarded"]

S = TypeVar("S")
#: A check in stages: yields between them, returns what it checked.
Stages = Generator[None, None, S]


@contextmanager
def arithmetic_refused() -> Iterator[None]:
    """Overflow, division by zero and NaN raise (FloatingPointError) rather than warn and go on
    with inf, and any arithmetic or value error of a check is a ParameterError: a value at the
    extreme of its range (a control period of 5e-324 s overflowed the TDE stability analysis
    into numpy's LinAlgError, which escaped the parameter callback and stopped the node)."""
    try:
        with np.errstate(over="raise", divide="raise", invalid="raise"):
            yield
    except ImcicError:
        raise
    except (ArithmeticError, ValueError) as err:
        raise ParameterError(
            f"these parameters cannot be used: checking them fails ({type(err).__name__}: {err}); "
            "a value at the extreme of its range (a tiny control_period, a huge gain) is the usual cause"
        ) from err


def guarded(stages: Stages[S]) -> Stages[S]:
    """`stages` with each stage under `arithmetic_refused`."""
    while True:
        try:
            with arithmetic_refused():
                next(stages)
        except StopIteration as done:
            return done.value  # type: ignore[no-any-return]
        yield


def complete(stages: Stages[S]) -> S:
    """Run every stage; the settings they return."""
    while True:
        try:
            next(stages)
        except StopIteration as done:
            return done.value  # type: ignore[no-any-return]


class PreparedCheck(Generic[S]):
    """The settings that `check(changes)` (in stages) gave over the settings `current`, kept for
    the same changes over the same settings; a refused set is not kept (its check runs again
    and says why)."""

    def __init__(self, check: Callable[[Mapping[str, Any]], Stages[S]]) -> None:
        self._check = check
        self._kept: tuple[object, str, S] | None = None

    def __call__(self, current: object, changes: Mapping[str, Any]) -> S:
        """The settings of `changes` over `current`: the kept ones, or checked now (raises)."""
        kept = self._kept
        if kept is not None and kept[0] is current and kept[1] == _key(changes):
            return kept[2]
        return complete(self._check(changes))

    def stages(self, current: object, changes: Mapping[str, Any]) -> Stages[None]:
        """Check `changes` over `current`, one stage per `next`, and keep what it gives."""
        self._kept = None
        key = _key(changes)
        try:
            settings = yield from self._check(changes)
        except ImcicError:
            return
        self._kept = (current, key, settings)


def _key(changes: Mapping[str, Any]) -> str:
    return repr(sorted(changes.items()))
