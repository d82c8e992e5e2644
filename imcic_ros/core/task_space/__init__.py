"""The task space of any dimension, without ROS: the maths the n-D laws are written on.

`TaskSpace` (the `task.space` kinds `planar`, `position`, `pose`) takes the task's rows of
the tool's 6 × n Jacobian and J̇q̇ and gives the task error x − x_d and its rate, with the
log-map orientation error for `pose`. `operational_space` gives Λ, J̄ and the null-space
projector from a model's M and J (`operational_space_from_inverse` from M⁻¹), `TaskInertia` its
range per axis group along a task (a pose's translation and rotation); `NullspacePosture`
the posture torque of a redundant arm; `compensated_torque` eq. (5) in any dimension.
`PlanarArm` makes the paper's closed-form arm a model object like `UrdfArm`. docs/scenario.md
("Task space of any dimension") derives them. Imports numpy and the standard library only.
"""

from __future__ import annotations

from imcic_ros.core.task_space.axis_groups import AxisGroup, TaskInertia, pose_task_inertia
from imcic_ros.core.task_space.operational import (
    DEFAULT_INERTIA_LIMIT,
    DynamicsModel,
    NullspacePosture,
    OperationalSpace,
    compensated_torque,
    operational_space,
    operational_space_from_inverse,
)
from imcic_ros.core.task_space.planar import PlanarArm
from imcic_ros.core.task_space.rotation import rotation_exp, rotation_log
from imcic_ros.core.task_space.space import TASK_SPACES, Pose, TaskSpace

__all__ = [
    "DEFAULT_INERTIA_LIMIT",
    "TASK_SPACES",
    "AxisGroup",
    "DynamicsModel",
    "NullspacePosture",
    "OperationalSpace",
    "PlanarArm",
    "Pose",
    "TaskInertia",
    "TaskSpace",
    "compensated_torque",
    "operational_space",
    "operational_space_from_inverse",
    "pose_task_inertia",
    "rotation_exp",
    "rotation_log",
]
