"""Any serial arm from its URDF: kinematics and rigid-body dynamics through pinocchio, and a
simulated plant of it.

`UrdfArm` is the model object (docs/robot-model.md): the chain from a base frame to a tool
frame, the other movable joints locked. `planar_arm_urdf` writes the paper's planar arm
(`ArmModel`) as a URDF. `UrdfPlant` is the simulated truth of such an arm: its dynamics with
joint friction (`JointFriction`), a payload and a wall plane (`WallPlane`), integrated per
control period, and its sensors (`SensorParams`, `SensorReading`). The package imports numpy,
pinocchio and the standard library only.
"""

from __future__ import annotations

from imcic_ros.core.robot.contact import WallPlane
from imcic_ros.core.robot.friction import FRICTION_MODELS, JointFriction
from imcic_ros.core.robot.planar import planar_arm_urdf
from imcic_ros.core.robot.plant import PlantState, UrdfPlant
from imcic_ros.core.robot.sensors import SensorParams, SensorReading
from imcic_ros.core.robot.urdf_arm import JointLimits, ToolState, UrdfArm

__all__ = [
    "FRICTION_MODELS",
    "JointFriction",
    "JointLimits",
    "PlantState",
    "SensorParams",
    "SensorReading",
    "ToolState",
    "UrdfArm",
    "UrdfPlant",
    "WallPlane",
    "planar_arm_urdf",
]
