"""Reading a recorded run of a URDF arm (`robot_description` or `robot_description_file` in the
controller's recorded parameters): its samples in the task's axes, from the bag alone.

The measurement semantics are the controller's own: the recorded controller parameters build
the controller's core (`core.robot.ArmController`, the object the node ran), and each sample is
its `measure` of the recorded state and wrench: q, q̇ of the chain's joints (matched by name,
as the node matches them), x, ẋ of the tool through the model's kinematics, F_e the F/T
sensor's force less the `ft.offset` in force at its time (a ~/tare's parameter event changes
it), in the base frame (`wrench.frame` tool: rotated by the model's R(q)), through the
controller's low-pass (`ft.filter_cutoff` at the start of the run) sample by sample; on a
pose (`task.space: pose`, six axes) also the orientation error e_R = log(R R_dᵀ) (R_d the
tool's rotation at the first sample), ω and the sensor's moment, rotated as the force. The rest
is read as the planar arm's run is (`bags.reader`): the states the controller answered (a
reference of the same stamp), paired with the wrenches by `wrench.pairing`, t the task time,
τ_k the effort of state k+1.

/imcic/ground_truth, when the bag has it (the simulator's), gives the true x, ẋ through the
same kinematics from its q, q̇, and the true F_e [x, y, z] in the base frame from its effort;
on a pose its e_R about the controller's R_d, its ω, and no moment (the simulator's wall
touches the tool at its origin, and its truth carries the force alone).
The wall is the simulator's recorded `wall.point`, `wall.normal` (`sim.urdf.world.wall_of`),
else the wall of the arm's known task (the Panda, the UR5 of urdf/), else none.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from imcic_ros.bags.controller_inputs import TaskClock, input_notes
from imcic_ros.bags.reader import RunTopics, _read, _Rows, require_samples, run_reader, stamp_times
from imcic_ros.bags.recovery import BagError
from imcic_ros.bags.timeline import controller_changes, controller_values, sim_values
from imcic_ros.core.measurements import JointMap
from imcic_ros.core.parameters import CONTROLLER_NODE, specs
from imcic_ros.core.robot.arm_controller import ArmController
from imcic_ros.core.robot.arm_setup import known_task, urdf_source
from imcic_ros.core.sim_time import NS_PER_S as NS
from imcic_ros.core.task_space import rotation_log
from imcic_ros.sim.urdf.contact import WallPlane
from imcic_ros.sim.urdf.world import wall_of
from imcic_ros.wire import (
    JointStateSample,
    ReferenceSample,
    WrenchSample,
    read_joint_state,
    read_reference,
    read_wrench_stamped,
)

__all__ = ["ArmRecording", "arm_controller_of", "is_arm_bag", "is_arm_run", "read_arm_recording", "recorded_wall"]

Vec = NDArray[np.float64]


@dataclass
class ArmRecording:
    """A URDF arm's run, decoded: per sample (k) t (s, task time), q, q̇, τ (k, n), the
    controller's x, ẋ, F_e (k, m) in the base frame (a pose's rows 3:6: e_R rad, ω rad/s, the
    moment N·m), the reference x_d, ẋ_d, ẍ_d (k, m); the
    truth's x, ẋ, F_e (k, m; NaN where a sample has none; None: the bag has no truth); the
    controller's core that read them, the wall (None: none recorded), and the parameter
    timeline as `bags.reader.Recording`'s."""

    path: Path
    t: Vec
    q: Vec
    dq: Vec
    tau: Vec
    x: Vec
    dx: Vec
    f_ext: Vec
    xd: Vec
    dxd: Vec
    ddxd: Vec
    truth: tuple[Vec, Vec, Vec] | None
    controller: ArmController
    wall: WallPlane | None
    parameters: dict[str, dict[str, Any]]
    changes: list[tuple[float, str, dict[str, Any]]]
    counts: dict[str, int]
    recovered: bool = False
    notes: list[str] = field(default_factory=list)
    namespace: str = ""
    task: TaskClock = field(default_factory=TaskClock)

    @property
    def axes(self) -> tuple[str, ...]:
        """The task's coordinates: ("x", "y"), ("x", "y", "z") or a pose's six, with ("rx", "ry", "rz")."""
        return self.controller.axis_names


def _declared(values: dict[str, Any], node: str) -> dict[str, Any]:
    """The recorded values of `node`'s own declarations (not rclpy's use_sim_time, QoS overrides)."""
    table = specs(node)
    return {k: v for k, v in values.items() if k in table}


def arm_controller_of(controller: dict[str, Any]) -> ArmController | None:
    """The controller's core of a run's recorded controller parameters (`controller_values`)
    when they name a URDF, None for the paper's planar arm. ParameterError names what cannot be
    built (a `robot_description_file` that is no longer where the run read it)."""
    values = _declared(controller, CONTROLLER_NODE)
    if urdf_source(values) is None:
        return None
    return ArmController(values)


def is_arm_run(parameters: dict[str, dict[str, Any]]) -> bool:
    """Does the run's controller name a URDF (`robot_description` or `_file`)?"""
    return urdf_source(_declared(controller_values(parameters), CONTROLLER_NODE)) is not None


def is_arm_bag(path: Path | str, namespace: str | None = None) -> bool:
    """Is the run in `path` a URDF arm's (its recorded controller parameters name a URDF)? Reads
    the bag's parameter events only. False for a bag that cannot be read as a run (BagError:
    the planar arm's reading says what is wrong with it)."""
    try:
        with run_reader(path, namespace) as (_, _, run):
            return is_arm_run(run.timeline()[0])
    except BagError:
        return False


def recorded_wall(parameters: dict[str, dict[str, Any]], controller: ArmController) -> WallPlane | None:
    """The run's wall: the simulator's (`wall_of` its recorded parameters), else the wall of the
    controller's arm's known task, else None."""
    source = urdf_source(_declared(controller_values(parameters), CONTROLLER_NODE))
    task = None if source is None else known_task(source, controller.settings.model)
    return wall_of(sim_values(parameters), task)


class _ArmTopics:
    """The decoding of a URDF arm's sensor messages into (kind, stamp ns, row): the chain's n
    joints (q, q̇, effort), the force (3,) (a pose: force and moment (6,)), the reference (x_d,
    ẋ_d, ẍ_d of m axes, task ns), the truth (q, q̇, F_e (3,))."""

    def __init__(self, run: RunTopics, controller: ArmController) -> None:
        self.run = run
        self.n, self.m = controller.settings.dof, controller.settings.space.dimension
        self.pose = controller.settings.space.orientation
        self.joints = JointMap(controller.joint_names)
        self.truth_joints = JointMap(controller.joint_names)
        self.widths = {"joints": 3 * self.n, "wrench": 6 if self.pose else 3, "reference": 3 * self.m + 1,
                       "truth": 2 * self.n + 3}

    def decode(self, reader: Any, conn: Any, t_log: int, raw: bytes) -> tuple[str, int, Sequence[float]]:
        kind = self.run.kinds[conn.topic]
        where = f"a {conn.topic} message logged at {t_log / NS:.3f} s"
        if kind in ("joints", "truth"):
            js = _read(reader, raw, conn.msgtype, read_joint_state, JointStateSample.of, t_log)
            joints = self.joints if kind == "joints" else self.truth_joints
            index = joints.measured(js.name, len(js.position), len(js.velocity))
            if index is None:
                raise BagError(
                    f"{where} names {list(js.name)} with {len(js.position)} positions and {len(js.velocity)} "
                    f"velocities: need position and velocity of the arm's joints {list(joints.joints)}"
                )
            q, dq = [js.position[i] for i in index], [js.velocity[i] for i in index]
            if kind == "truth":
                if len(js.effort) < 3:
                    raise BagError(f"{where} has {len(js.effort)} efforts: its effort must begin with the true "
                                   "F_e [x, y, z]")
                return kind, js.sec * NS + js.nanosec, (*q, *dq, *js.effort[:3])
            effort = [js.effort[i] for i in index] if len(js.effort) == len(js.position) else [np.nan] * self.n
            return kind, js.sec * NS + js.nanosec, (*q, *dq, *effort)
        if kind == "wrench":
            w = _read(reader, raw, conn.msgtype, read_wrench_stamped, WrenchSample.of, t_log)
            return kind, w.sec * NS + w.nanosec, (*w.force, *w.torque) if self.pose else w.force[:3]
        p = _read(reader, raw, conn.msgtype, read_reference, ReferenceSample.of, t_log)
        m = self.m
        if min(len(p.positions), len(p.velocities), len(p.accelerations)) < m:
            raise BagError(f"{where} holds {len(p.positions)} positions: the task has {m} axes")
        ref = (*p.positions[:m], *p.velocities[:m], *p.accelerations[:m], float(p.task_ns))
        return kind, p.sec * NS + p.nanosec, ref


def read_arm_recording(path: Path | str, namespace: str | None = None) -> ArmRecording:
    """Decode a URDF arm's run (recovering its bag if needed); `namespace` as in
    `bags.reader.read_recording`. BagError for a run of the planar arm or a bag that cannot be
    read, ParameterError for recorded parameters that build no arm (a URDF file moved away)."""
    with run_reader(path, namespace) as (folder, reader, run):
        start, _, _ = run.timeline()
        controller = arm_controller_of(controller_values(start))
        if controller is None:
            raise BagError(f"{folder} is a run of the planar arm (no robot_description): read it with "
                           "read_recording")
        topics = _ArmTopics(run, controller)
        rows = {kind: _Rows(width) for kind, width in topics.widths.items()}
        for conn, t_log, raw in reader.messages(connections=run.sensor_connections):
            kind, stamp, row = topics.decode(reader, conn, t_log, raw)
            rows[kind].add(stamp, row)
    n, m = topics.n, topics.m
    (jt, jv), (wt, wv), (rt, rv) = rows["joints"].table(), rows["wrench"].table(), rows["reference"].table()
    keys, at_wrench, unpaired = run.inputs.paired(jt, wt, rt)
    require_samples(folder, len(keys))
    r = rv[np.searchsorted(rt, keys)]
    clock = TaskClock()
    clock.see(keys, r[:, 3 * m])
    parameters, changes, notes = run.timeline(clock.origin)
    t = stamp_times(keys - clock.origin if clock.origin else keys)
    js = jv[np.searchsorted(jt, keys)]
    q, dq, effort = js[:, :n].copy(), js[:, n : 2 * n].copy(), js[:, 2 * n :]
    x, dx, f_ext = _measured(controller, t, q, dq, wv[at_wrench], changes)
    tau = np.vstack([effort[1:], effort[-1:]])  # effort of k+1 = the torque applied after k
    notes += input_notes(run.inputs, parameters, changes, clock, unpaired, len(keys), filter_replayed=True)
    truth = _truth(controller, keys, rows["truth"], notes, run.truth_topic, n)
    return ArmRecording(
        folder, t, q, dq, tau, x, dx, f_ext, r[:, :m].copy(), r[:, m : 2 * m].copy(), r[:, 2 * m : 3 * m].copy(),
        truth, controller, recorded_wall(parameters, controller), parameters, changes, run.counts,
        run.note is not None, notes, run.namespace, clock,
    )


def _measured(controller: ArmController, t: Vec, q: Vec, dq: Vec, wrench: Vec,
              changes: Sequence[tuple[float, str, dict[str, Any]]]) -> tuple[Vec, Vec, Vec]:
    """x, ẋ, F_e (k, m) of each sample as the controller measured it (`ArmController.measure`),
    with the `ft.offset` in force at its time (a ~/tare changes it through a parameter event)."""
    m = controller.settings.space.dimension
    out = np.empty((3, len(t), m))
    offsets = [(at, changed["ft.offset"]) for at, changed in controller_changes(changes) if "ft.offset" in changed]
    for k, (tk, qk, dqk, fk) in enumerate(zip(t.tolist(), q, dq, wrench)):
        while offsets and tk >= offsets[0][0]:  # as the node took it: its chain continued
            controller.set_parameters({"ft.offset": offsets.pop(0)[1]})
        state = controller.measure(tk, qk, dqk, fk)
        out[0, k], out[1, k], out[2, k] = state.x, state.dx, state.f_ext
    return out[0], out[1], out[2]


def _truth(controller: ArmController, keys: Vec, truths: _Rows, notes: list[str], topic: str,
           n: int) -> tuple[Vec, Vec, Vec] | None:
    """(x, ẋ, F_e) of the truth at the stamps `keys`, NaN where a stamp has none; None when the
    bag holds none. x, ẋ through the model's kinematics (`UrdfArm.tool_state`); a pose's rows
    3:6 e_R about the controller's R_d (its `orientation_reference`, set by the first sample's
    measurement), ω, and a zero moment (the module)."""
    if not len(truths):
        return None
    gt, gv = truths.table()
    at = np.minimum(np.searchsorted(gt, keys), len(gt) - 1)
    found = gt[at] == keys
    missing = int(np.count_nonzero(~found))
    if missing:
        notes.append(f"{topic} has no message for {missing} of {len(keys)} samples: the true figures leave them out")
    m, p = controller.settings.space.dimension, controller.position_axes
    held = controller.orientation_reference
    x, dx = np.full((len(keys), m), np.nan), np.full((len(keys), m), np.nan)
    model = controller.settings.model
    for k in np.flatnonzero(found).tolist():
        row = gv[at[k]]
        tool = model.tool_state(row[:n], row[n : 2 * n])
        x[k, :p], dx[k] = tool.position[:p], tool.velocity[:m]
        if held is not None:
            x[k, p:] = rotation_log(tool.rotation @ held.T)
    f = np.full((len(keys), m), np.nan)
    f[:, :p] = np.where(found[:, None], gv[at, 2 * n : 2 * n + p], np.nan)
    f[found, p:] = 0.0
    return x, dx, f
