"""The paper's planar arm (`ArmModel`, closed form) as a model object of the task-space maths.

`ArmModel` gives a 2 × 2 Jacobian of the tip's (x, y) and a tip position (2,); the task-space
maths takes every Cartesian quantity in the base frame's six rows ([linear; angular]) and a
pose (position (3,), rotation (3, 3)). `PlanarArm` is that view of the same arm: the plane is
the base's x–y plane, the tool turns about z by q1 + q2, rows 0:2 are `ArmModel`'s and rows
2:5 are zero.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from imcic_ros.core.arm import ArmModel

__all__ = ["PlanarArm"]

Vec = NDArray[np.float64]
Mat = NDArray[np.float64]


class PlanarArm:
    """`arm` (ArmModel) with the 6-row Jacobian, J̇q̇ and the pose of `UrdfArm`."""

    dof = 2

    def __init__(self, arm: ArmModel) -> None:
        self.arm = arm

    def forward_kinematics(self, q: Vec) -> tuple[Vec, Mat]:
        """The tip's position (3,) m (z = 0) and rotation (3, 3) (about z by q1 + q2)."""
        x, y = self.arm.forward_kinematics(q).tolist()
        c, s = math.cos(q[0] + q[1]), math.sin(q[0] + q[1])
        return np.array([x, y, 0.0]), np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def jacobian(self, q: Vec) -> Mat:
        """J (6, 2): rows 0:2 `ArmModel.jacobian`, row 5 the tool's turning rate [1, 1]."""
        j = np.zeros((6, 2))
        j[0:2] = self.arm.jacobian(q)
        j[5] = 1.0
        return j

    def jacobian_dot_qdot(self, q: Vec, dq: Vec) -> Vec:
        """J̇q̇ (6,): rows 0:2 `ArmModel.jacobian_dot_qdot`, the rest zero."""
        a = np.zeros(6)
        a[0:2] = self.arm.jacobian_dot_qdot(q, dq)
        return a

    def mass_matrix(self, q: Vec) -> Mat:
        """M(q) (2, 2), kg·m²."""
        return self.arm.mass_matrix(q)

    def nonlinear_torque(self, q: Vec, dq: Vec) -> Vec:
        """h(q, q̇) (2,), N·m."""
        return self.arm.nonlinear_torque(q, dq)
