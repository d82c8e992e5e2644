"""`ArmWorld`: the simulator's world on a URDF arm, as the simulator node steps it.

From the simulator's parameters when `robot_description` (or `robot_description_file`) names a
URDF: the chain (`base_frame`, `tool_frame`, `locked_joints`, core/robot/arm_setup.py), its
gravity `arm.gravity`, a `payload_mass` at the tool, the joint friction of the URDF's
`<dynamics friction damping>` (or `friction.coulomb` / `friction.viscous`, one value or one
per joint, when they are given; `friction.model`, `friction.smoothing_velocity` as on the
planar arm), the wall plane `wall.point`, `wall.normal` with `wall.stiffness`, `wall.damping`,
`integrator.substeps`, and the sensors of `UrdfPlant` (its per-joint chain from
`sensors.encoder_resolution`, `sensors.velocity`, ..., `noise.*`; the F/T sensor in the tool
frame, with the bias `sensors.force_bias` in that frame: [x, y], [fx, fy, fz] or
[fx, fy, fz, mx, my, mz], N and N·m, the rest 0; changeable while running). Not taken (refused
when set): `sensors.wrench_frame` base, `actuator.delay_steps`.

The arm starts at rest at `initial_positions`, or, for the Panda and the UR5 of urdf/ (the
robots of core/robot/tasks.py, recognised by the URDF's robot name and the chain's frames), at
the inverse kinematics of their task's first knot (`tasks.task_joints`, the in-process run's
start); their task's wall is the default wall too.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from imcic_ros.core.force_sensor import wrench_offset
from imcic_ros.core.parameters import SIM_NODE, defaults, specs
from imcic_ros.core.robot.arm_setup import arm_from_parameters, known_task, merge_arm, spread, urdf_source
from imcic_ros.core.robot.tasks import RobotTask, task_joints
from imcic_ros.errors import ParameterError
from imcic_ros.sim.sensors import SensorParams as PlanarSensorParams
from imcic_ros.sim.urdf.contact import WallPlane
from imcic_ros.sim.urdf.friction import JointFriction
from imcic_ros.sim.urdf.plant import UrdfPlant
from imcic_ros.sim.urdf.sensors import SensorParams

__all__ = ["ArmMeasurement", "ArmWorld", "arm_world_from_parameters", "wall_of"]

Vec = NDArray[np.float64]
#: Simulator parameters of the planar arm's sensor chain that a URDF arm does not take.
_NOT_TAKEN = ("actuator.delay_steps",)


class ArmMeasurement(NamedTuple):
    """One step's values: t (s), q (n,), q̇ (n,), the effort (n,), the force (3,) and torque (3,)
    of the F/T sensor (tool frame; the truth: the contact force in the base frame, no torque)."""

    t: float
    q: Vec
    dq: Vec
    tau: Vec
    f_ext: Vec
    torque: Vec


class ArmWorld:
    """The URDF plant, its sensors and its start; `observe`, `step`, `set_runtime`, `reset`
    as the planar `sim.world.World`."""

    def __init__(self, plant: UrdfPlant, q0: Vec) -> None:
        self.plant = plant
        self._q0 = q0
        self.zero: tuple[float, ...] = (0.0,) * plant.arm.dof

    @property
    def period(self) -> float:
        return self.plant.period

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.plant.joint_names

    def observe(self) -> tuple[ArmMeasurement, ArmMeasurement]:
        """(what the sensors give, the truth) at the current step."""
        r = self.plant.read()
        s = self.plant.state()
        measured = ArmMeasurement(r.t, r.position, r.velocity, r.effort, r.wrench[:3], r.wrench[3:])
        return measured, ArmMeasurement(s.t, s.q, s.dq, s.tau, s.contact_force, np.zeros(3))

    def step(self, command: Any) -> None:
        """One period with the torque `command` (n,) N·m held."""
        self.plant.step(command)

    def set_runtime(self, values: Mapping[str, Any]) -> None:
        """The payload and the F/T sensor's bias from the next period on."""
        payload = float(values["payload_mass"])
        bias = wrench_offset(values["sensors.force_bias"], "sensors.force_bias")
        if payload != self.plant.arm.payload_mass:
            self.plant.set_payload(payload)
        self.plant.set_wrench_bias(bias)

    def reset(self) -> None:
        """Back to rest at the initial posture, t = 0, the sensors emptied."""
        self.plant.reset(self._q0)


def _sensors(v: Mapping[str, Any]) -> SensorParams:
    """The planar chain's sensor parameters (`sim.sensors.SensorParams.from_parameters`), per
    joint; the F/T sensor's moment ideal but for its bias (`sensors.force_bias`, six values)."""
    bias = wrench_offset(v["sensors.force_bias"], "sensors.force_bias")
    planar = PlanarSensorParams.from_parameters({**v, "sensors.force_bias": list(bias[:2])})
    shared = {f.name for f in dataclasses.fields(SensorParams)} & {f.name for f in dataclasses.fields(planar)}
    return SensorParams(**{name: getattr(planar, name) for name in shared}, wrench_bias=bias)


def wall_of(values: Mapping[str, Any], task: RobotTask | None) -> WallPlane | None:
    """The wall of the simulator's parameters `values` (all of them, merged): the plane
    `wall.point`, `wall.normal` with `wall.stiffness`, `wall.damping`; when neither is given,
    the wall of `task` (the arm's known task, `arm_setup.known_task`), or None (no wall)."""
    point, normal = list(values["wall.point"]), list(values["wall.normal"])
    if bool(point) != bool(normal):
        raise ParameterError("wall.point and wall.normal come together: give both (a plane), or neither")
    if not point and task is not None:
        point, normal = list(task.wall_point), list(task.normal)
    if not point:
        return None
    return WallPlane(point=tuple(point), normal=tuple(normal), stiffness=float(values["wall.stiffness"]),
                     damping=float(values["wall.damping"]))


def arm_world_from_parameters(values: Mapping[str, Any]) -> ArmWorld:
    """The world of a URDF arm from the simulator's parameters (defaults for those not given);
    ParameterError names what cannot be."""
    table = specs(SIM_NODE)
    own = defaults(SIM_NODE)
    v = merge_arm(table, own, values, SIM_NODE)
    source = urdf_source(v)
    if source is None:
        raise ParameterError("no URDF: set robot_description or robot_description_file")
    for name in _NOT_TAKEN:
        if v[name] != own[name]:
            raise ParameterError(f"{name} = {v[name]!r}: not taken on a URDF arm yet (leave it at {own[name]!r})")
    if v["sensors.wrench_frame"] != "tool" and v["sensors.wrench_frame"] != own["sensors.wrench_frame"]:
        raise ParameterError("sensors.wrench_frame: a URDF arm's F/T sensor is in tool_frame")
    arm = arm_from_parameters(v, source, gravity=v["arm.gravity"])
    n = arm.dof
    friction = JointFriction.of(
        arm,
        None if v["friction.coulomb"] == own["friction.coulomb"] else spread(v, table, "friction.coulomb", n, "joint"),
        None if v["friction.viscous"] == own["friction.viscous"] else spread(v, table, "friction.viscous", n, "joint"),
        float(v["friction.smoothing_velocity"]),
        str(v["friction.model"]),
    )
    task = known_task(source, arm)
    wall = wall_of(v, task)
    q0 = np.array(v["initial_positions"], dtype=np.float64)
    if not q0.size:
        if task is None:
            raise ParameterError(
                f"initial_positions is empty: give the {n} joints' positions at start ({', '.join(arm.joint_names)}, "
                "rad); only the Panda and the UR5 of urdf/ have a task whose first knot stands in for them"
            )
        q0 = task_joints(task, arm)[0]
    if q0.shape != (n,):
        raise ParameterError(f"initial_positions has {q0.size} values and the arm {n} joints "
                             f"{list(arm.joint_names)}: give one per joint")
    plant_arm = arm.with_payload(float(v["payload_mass"])) if float(v["payload_mass"]) else arm
    plant = UrdfPlant(plant_arm, wall=wall, friction=friction, sensors=_sensors(v), period=1.0 / float(v["rate_hz"]),
                      substeps=int(v["integrator.substeps"]), q0=q0)
    return ArmWorld(plant, q0)
