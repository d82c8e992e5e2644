"""Parameter changes that a run applies as sim time passes them."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

from imcic_ros.core.parameters import CONTROLLER_NODE, SIM_NODE, merge, runtime_names, specs
from imcic_ros.errors import ParameterError, RunError

__all__ = ["NODES", "AppliedChange", "Change", "ChangeRefusedError", "NodeKey", "check_changes"]

NodeKey = Literal["controller", "sim"]
NODES: dict[str, str] = {"controller": CONTROLLER_NODE, "sim": SIM_NODE}


@dataclass(frozen=True)
class Change:
    """Set `params` on a node once sim time reaches `t` (s): `node` is "controller"
    (/imcic_controller) or "sim" (/imcic_sim, whose `payload_mass` alone changes at runtime)."""

    t: float
    node: NodeKey
    params: Mapping[str, Any]

    def __post_init__(self) -> None:
        if self.node not in NODES:
            raise ParameterError(f"Change.node must be 'controller' or 'sim', got {self.node!r}")
        if isinstance(self.t, bool) or not isinstance(self.t, (int, float)) or not math.isfinite(self.t) or self.t < 0:
            raise ParameterError(f"Change.t must be a sim time >= 0 s, got {self.t!r}")
        if not self.params:
            raise ParameterError(f"the change at t = {self.t:g} s sets no parameter")
        object.__setattr__(self, "params", dict(self.params))


@dataclass(frozen=True)
class AppliedChange:
    """A change and the sim time (s) at which its node's answer arrived: it took effect in
    [change.t, sim_time]."""

    change: Change
    sim_time: float


class ChangeRefusedError(RunError):
    """A node refused a scheduled parameter change; `reasons` holds its answer per parameter."""

    def __init__(self, change: Change, reasons: Mapping[str, str]) -> None:
        self.change = change
        self.reasons = dict(reasons)
        text = "; ".join(f"{name} = {change.params[name]!r}: {why}" for name, why in reasons.items())
        super().__init__(f"/{NODES[change.node]} refused the change at t = {change.t:g} s: {text}")


def check_changes(changes: Sequence[Change], duration: float, urdf: bool = False) -> list[Change]:
    """The changes in time order, each value normalised to its parameter's type; the checks
    that need no running node (names, types, ranges, runtime-changeable) are made here. On a
    URDF arm (`urdf`) an array takes any length (its node checks it against the arm)."""
    out = []
    for c in changes:
        if not isinstance(c, Change):
            raise ParameterError(f"expected a Change, got {c!r}")
        if c.t >= duration:
            raise ParameterError(f"the change at t = {c.t:g} s comes at or after the end of the run ({duration:g} s)")
        runtime = runtime_names(NODES[c.node])
        if set(c.params) - runtime:
            fixed = ", ".join(sorted(set(c.params) - runtime))
            raise ParameterError(
                f"the change at t = {c.t:g} s: {fixed} of {NODES[c.node]} cannot change while it runs "
                f"(read-only; only {', '.join(sorted(runtime))}); set it at start-up instead"
            )
        try:
            table = None
            if urdf:  # pinocchio: only for a URDF arm
                from imcic_ros.core.robot.arm_setup import arm_specs

                table = arm_specs(specs(NODES[c.node]))
            values = merge(NODES[c.node], {}, c.params, table)
        except ParameterError as err:
            raise ParameterError(f"the change at t = {c.t:g} s: {err}") from err
        out.append(Change(float(c.t), c.node, values))
    return sorted(out, key=lambda c: c.t)
