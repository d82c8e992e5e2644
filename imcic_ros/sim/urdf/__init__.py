"""The simulated truth of any serial arm from its URDF (docs/robot-model.md, "A plant for any
arm"): `UrdfPlant` integrates the arm's dynamics (`core.robot.UrdfArm`, pinocchio's ABA) with
the payload at the tool, joint friction (`JointFriction`) and a wall plane (`WallPlane`), per
control period, and reads its sensors (`SensorParams`, `SensorReading`: the joints and a
six-axis F/T in the tool frame). ROS-free, as the rest of `imcic_ros.sim`.
"""

from __future__ import annotations

from imcic_ros.sim.urdf.contact import WallPlane
from imcic_ros.sim.urdf.friction import FRICTION_MODELS, JointFriction
from imcic_ros.sim.urdf.plant import PlantState, UrdfPlant
from imcic_ros.sim.urdf.sensors import SensorParams, SensorReading

__all__ = ["FRICTION_MODELS", "JointFriction", "PlantState", "SensorParams", "SensorReading", "UrdfPlant", "WallPlane"]
