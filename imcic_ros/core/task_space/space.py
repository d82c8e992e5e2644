"""The task space a law works in (`task.space`): its dimension, the rows it takes of the tool's
6 × n Jacobian and J̇q̇, and its error x − x_d and rate ẋ − ẋ_d.

Every Cartesian quantity is in the base frame (`UrdfArm`'s convention): the tool's position
p (m) and rotation R, the twist [v; ω] = J q̇ (m/s, rad/s) with rows 0:3 linear and 3:6
angular. The kinds:

- `planar`: x = (p_x, p_y), m = 2, rows 0:2; the paper's task.
- `position`: x = p, m = 3, rows 0:3.
- `pose`: x = (p, R), m = 6, rows 0:6. The orientation error is the rotation vector of the
  rotation from the reference to the tool, in the base frame:
  e_R = log(R R_dᵀ) = R_d log(R_dᵀ R), rad, and its rate the angular velocity error ω − ω_d
  (base frame). A rotational spring −K_R e_R then turns the tool back to R_d about the
  shortest axis; see `rotation.rotation_log` for the one discontinuity, at θ = π.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from imcic_ros.core.task_space.operational import (
    DEFAULT_INERTIA_LIMIT,
    DynamicsModel,
    OperationalSpace,
    operational_space,
    operational_space_from_inverse,
)
from imcic_ros.core.task_space.rotation import rotation_exp, rotation_log
from imcic_ros.errors import ParameterError

__all__ = ["TASK_SPACES", "Pose", "TaskSpace"]

Vec = NDArray[np.float64]
Mat = NDArray[np.float64]

#: `task.space`'s choices → (dimension m, whether the orientation is part of the task).
TASK_SPACES: Mapping[str, tuple[int, bool]] = MappingProxyType(
    {"planar": (2, False), "position": (3, False), "pose": (6, True)}
)


class Pose(NamedTuple):
    """A point of the task: the tool's position (3,) m and rotation (3, 3) in the base frame
    (a kind without orientation reads only the position)."""

    position: Vec
    rotation: Mat


_IDENTITY: Mat = np.eye(3)
_IDENTITY.flags.writeable = False


@dataclass(frozen=True)
class TaskSpace:
    """The task space `kind` (one of TASK_SPACES; ParameterError lists them for another).

    inertia_limit: the bound on the operational inertia Λ, kg (kg·m² about a rotation), beyond
    which `operational_space` caps it near a singularity (`operational.operational_space`).
    """

    kind: str = "planar"
    inertia_limit: float = DEFAULT_INERTIA_LIMIT

    def __post_init__(self) -> None:
        if self.kind not in TASK_SPACES:
            raise ParameterError(f"unknown task.space {self.kind!r}; known task spaces: {', '.join(TASK_SPACES)}")
        if not (np.isfinite(self.inertia_limit) and self.inertia_limit > 0.0):
            raise ParameterError(f"the inertia limit must be finite and > 0 kg, got {self.inertia_limit}")

    @property
    def dimension(self) -> int:
        """m, the number of task coordinates."""
        return TASK_SPACES[self.kind][0]

    @property
    def orientation(self) -> bool:
        """Whether the tool's orientation is part of the task (`pose`)."""
        return TASK_SPACES[self.kind][1]

    @property
    def rows(self) -> slice:
        """The rows of the 6 × n Jacobian, of J̇q̇ and of the twist that the task takes."""
        return slice(0, self.dimension)

    def check_arm(self, dof: int) -> None:
        """ParameterError unless an arm of `dof` joints can hold the task (n ≥ m)."""
        if dof < self.dimension:
            raise ParameterError(
                f"task.space {self.kind!r} has {self.dimension} coordinates and the arm only {dof} joints: "
                f"choose a task space of at most {dof} ({', '.join(k for k, v in TASK_SPACES.items() if v[0] <= dof)})"
            )

    def select(self, full: Vec | Mat) -> Vec | Mat:
        """The task's rows of a (6,) or (6, n) base-frame quantity: (m,) or (m, n)."""
        return full[: self.dimension]

    def pose(self, kinematics: tuple[Vec, Mat]) -> Pose:
        """The task pose of a forward kinematics result (position (3,) m, rotation (3, 3))."""
        position, rotation = kinematics
        return Pose(position, rotation)

    def reference(self, x: Sequence[float] | Vec, rotation: Mat | None = None) -> Pose:
        """The Pose of task coordinates `x`: (x, y) m for `planar` (z = 0), (x, y, z) m for the
        others; `rotation` (3, 3), required for `pose`, else the identity."""
        p = np.zeros(3)
        values = np.asarray(x, dtype=np.float64).reshape(-1)
        width = 2 if self.kind == "planar" else 3
        if values.shape != (width,):
            raise ParameterError(f"a {self.kind} reference has {width} coordinates, got {values.tolist()}")
        p[:width] = values
        if rotation is None:
            if self.orientation:
                raise ParameterError("a pose reference needs its rotation (3, 3)")
            return Pose(p, _IDENTITY)
        return Pose(p, np.asarray(rotation, dtype=np.float64))

    def error(self, pose: Pose, reference: Pose) -> Vec:
        """x − x_d, (m,): the position difference, m; for `pose` followed by the orientation
        error e_R = log(R R_dᵀ), rad, in the base frame."""
        m = self.dimension
        if not self.orientation:
            return pose.position[:m] - reference.position[:m]
        e = np.empty(6)
        e[:3] = pose.position - reference.position
        e[3:] = rotation_log(pose.rotation @ reference.rotation.T)
        return e

    def error_rate(self, twist: Vec, reference_velocity: Vec) -> Vec:
        """ẋ − ẋ_d, (m,): the tool's twist J q̇ (6,) in the task's rows minus the reference's
        velocity (m,) (m/s; for `pose` then ω − ω_d, rad/s, base frame)."""
        return twist[: self.dimension] - reference_velocity

    def displace(self, pose: Pose, delta: Vec) -> Pose:
        """x ⊕ δ: `pose` moved by the task displacement `delta` (m,), the inverse of `error`
        (error(displace(x_d, δ), x_d) = δ): the position plus δ's first m (at most 3)
        coordinates; for `pose` the rotation exp([δ_R]×) R, δ_R in the base frame."""
        p = pose.position.copy()
        k = min(self.dimension, 3)
        p[:k] += delta[:k]
        if not self.orientation:
            return Pose(p, pose.rotation)
        return Pose(p, rotation_exp(delta[3:]) @ pose.rotation)

    def operational_space(self, mass_matrix: Mat, jacobian: Mat) -> OperationalSpace:
        """Λ, J̄ and N of this task for M (n, n) and the tool's 6 × n Jacobian."""
        return operational_space(mass_matrix, jacobian[: self.dimension], self.inertia_limit)

    def operational_space_from_inverse(self, mass_inverse: Mat, jacobian: Mat) -> OperationalSpace:
        """`operational_space` from M⁻¹ (n, n) and the tool's 6 × n Jacobian."""
        return operational_space_from_inverse(mass_inverse, jacobian[: self.dimension], self.inertia_limit)

    def operational_space_of(self, model: DynamicsModel, q: Vec) -> OperationalSpace:
        """`operational_space` from a model object's M(q) and J(q)."""
        return operational_space(model.mass_matrix(q), model.jacobian(q)[: self.dimension], self.inertia_limit)
