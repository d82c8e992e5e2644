"""Joint friction of a URDF arm: Coulomb friction with stiction plus viscous friction, per joint.

The model is the planar simulator's (docs/scenario.md), joint by joint: a sliding joint feels
τ_f = c·sign(q̇) + b·q̇; a joint at rest stays exactly at rest while the torque that holds it
is within ±c (`stick_slip`, integrated event by event by `UrdfPlant`), or the Coulomb part is
smoothed as c·tanh(q̇/v_s) (`tanh`). A joint with c = 0 never sticks. By default c and b are
the URDF's `<dynamics friction damping>` (`UrdfArm.limits`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from imcic_ros.core.robot.urdf_arm import UrdfArm
from imcic_ros.errors import ParameterError
from imcic_ros.sim.plant import FRICTION_MODELS, check_friction_model

__all__ = ["FRICTION_MODELS", "JointFriction"]



def _per_joint(values: Sequence[float] | NDArray[np.float64], n: int, name: str) -> tuple[float, ...]:
    out = tuple(float(v) for v in values)
    if len(out) != n or not all(math.isfinite(v) and v >= 0.0 for v in out):
        raise ParameterError(f"friction.{name} must be {n} finite values >= 0 (one per joint), got {list(out)}")
    return out


@dataclass(frozen=True)
class JointFriction:
    """Per joint, in chain order: coulomb c (N·m, or N for a prismatic joint), viscous b
    (N·m·s/rad, or N·s/m); smoothing_velocity v_s (rad/s or m/s, `tanh` only); model:
    `stick_slip` | `tanh`."""

    coulomb: tuple[float, ...]
    viscous: tuple[float, ...]
    smoothing_velocity: float = 1e-3
    model: str = "stick_slip"

    def __post_init__(self) -> None:
        n = len(tuple(self.coulomb))
        object.__setattr__(self, "coulomb", _per_joint(self.coulomb, n, "coulomb"))
        object.__setattr__(self, "viscous", _per_joint(self.viscous, n, "viscous"))
        check_friction_model(self.smoothing_velocity, self.model, "")  # rad/s or m/s, per joint

    @property
    def dof(self) -> int:
        return len(self.coulomb)

    @classmethod
    def of(
        cls,
        arm: UrdfArm,
        coulomb: Sequence[float] | NDArray[np.float64] | None = None,
        viscous: Sequence[float] | NDArray[np.float64] | None = None,
        smoothing_velocity: float = 1e-3,
        model: str = "stick_slip",
    ) -> JointFriction:
        """The friction of `arm`: the URDF's `<dynamics friction>` as c and `damping` as b, each
        replaced by `coulomb` / `viscous` where given (one value per chain joint)."""
        n = arm.dof
        c = arm.limits.friction if coulomb is None else coulomb
        b = arm.limits.damping if viscous is None else viscous
        return cls(_per_joint(c, n, "coulomb"), _per_joint(b, n, "viscous"), smoothing_velocity, model)

    @classmethod
    def none(cls, n: int) -> JointFriction:
        """No friction on any of n joints."""
        return cls((0.0,) * n, (0.0,) * n)
