"""Any serial arm from its URDF: kinematics and rigid-body dynamics through pinocchio.

`UrdfArm` is the model object (docs/robot-model.md): the chain from a base frame to a tool
frame, the other movable joints locked. `solve_ik` and `solve_ik_path` are its inverse
kinematics (`inverse_kinematics`). `planar_arm_urdf` writes the paper's planar arm
(`ArmModel`) as a URDF; `tasks` places the paper's task in front of each robot of urdf/. The
package imports numpy, pinocchio and the standard library only; the simulated plant of such an
arm is the simulator's (`imcic_ros.sim.urdf`).
"""

from __future__ import annotations

from imcic_ros.core.robot.inverse_kinematics import IkSolution, solve_ik, solve_ik_path
from imcic_ros.core.robot.planar import planar_arm_urdf
from imcic_ros.core.robot.urdf_arm import JointLimits, ToolState, UrdfArm

__all__ = ["IkSolution", "JointLimits", "ToolState", "UrdfArm", "planar_arm_urdf", "solve_ik", "solve_ik_path"]
