"""Any serial arm from its URDF: kinematics and rigid-body dynamics through pinocchio.

`UrdfArm` is the model object (docs/robot-model.md): the chain from a base frame to a tool
frame, the other movable joints locked. `planar_arm_urdf` writes the paper's planar arm
(`ArmModel`) as a URDF. `WallPlane` is a wall for such an arm to push against. The package
imports numpy, pinocchio and the standard library only.
"""

from __future__ import annotations

from imcic_ros.core.robot.contact import WallPlane
from imcic_ros.core.robot.planar import planar_arm_urdf
from imcic_ros.core.robot.urdf_arm import JointLimits, ToolState, UrdfArm

__all__ = ["JointLimits", "ToolState", "UrdfArm", "WallPlane", "planar_arm_urdf"]
