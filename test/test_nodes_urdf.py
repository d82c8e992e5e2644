"""Both nodes on a URDF arm, as real processes over ROS 2 (each test on its own ROS_DOMAIN_ID,
localhost only, every process stopped by PID at teardown): the Panda through the nodes in
lockstep is the in-process run of its task (position, and the pose's first 1.2 s), a URDF
that cannot be ends a node at start with the culprit named, `~/target` moves the Panda's
reference (a bad one refused with the reason), and `~/tare` takes its F/T sensor's bias."""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from geometry_msgs.msg import PointStamped, Vector3Stamped, WrenchStamped
from ros_probe import Probe, exe
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, Header
from trajectory_msgs.msg import JointTrajectory

from imcic_ros.core.robot.tasks import PANDA, default_urdf_dir
from imcic_ros.core.sim_time import from_stamp
from imcic_ros.interface import CONTROLLER_NODE, IMPEDANCE_ERROR, IMPEDANCE_ERROR_ROTATIONAL, SIM_NODE
from imcic_ros.sim.urdf.task_run import TaskRun, TaskRunSettings, TaskSetUp, run_task, set_up_task

pytestmark = pytest.mark.ros

DURATION_S = 4.5
#: The Panda's run: its task with the paper's 6 kg payload, shortened to the free motion, the
#: approach and the impact on the table (first contact at 3.904 s).
SETTINGS = TaskRunSettings(payload_mass=6.0, duration=DURATION_S)
#: The pose task's segment: the free motion's start (the six axes through the nodes, cheaply).
POSE_DURATION_S = 1.2
POSE_SETTINGS = TaskRunSettings(payload_mass=6.0, duration=POSE_DURATION_S, space="pose")
IMPEDANCE_ERROR_TOPIC = "/" + IMPEDANCE_ERROR
ROTATIONAL_TOPIC = "/" + IMPEDANCE_ERROR_ROTATIONAL


def _key(msg: Any) -> int:
    stamp = msg.header.stamp
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _params_file(path: Path, node: str, values: dict[str, Any]) -> Path:
    path.write_text(yaml.safe_dump({node: {"ros__parameters": values}}))
    return path


@dataclass
class Lockstep:
    """A lockstep run of both nodes on the Panda and its in-process twin: the states, wrenches,
    references and σ the probe recorded (by state stamp, ms), the commands' first answers."""

    setup: TaskSetUp
    run: TaskRun
    steps: int
    states: dict[int, Any]
    wrenches: list[Any]
    references: dict[int, Any]
    sigmas: dict[str, dict[int, Any]]
    tau: np.ndarray
    stats: dict[str, Any]


def _lockstep(settings: TaskRunSettings, joint_order: str, probe: Probe, ros_env: dict[str, str],
              start_process: Any, tmp_path: Path, sigma_topics: tuple[str, ...] = ()) -> Lockstep:
    """Both nodes through `settings`' segment of the Panda's task; the states' q, q̇ and effort
    checked against the in-process run bit for bit on the way. The references and σ (the
    `sigma_topics`) are recorded only when some are asked for (the probe's load)."""
    urdf_dir = default_urdf_dir()
    setup = set_up_task(PANDA, urdf_dir, settings)
    run = run_task(PANDA, urdf_dir, settings)
    assert settings.duration is not None
    chain = {k: setup.values[k] for k in ("robot_description_file", "base_frame", "tool_frame", "locked_joints")}
    # The controller takes no state before the readers of its answers are matched on its side:
    # the simulator's and the probe's of the commands, the probe's of the reference and of
    # /imcic/impedance_error when it records them.
    readers = 2 + (1 if sigma_topics else 0) + (1 if IMPEDANCE_ERROR_TOPIC in sigma_topics else 0)
    controller = _params_file(tmp_path / "controller.yaml", CONTROLLER_NODE,
                              {**setup.values, "wait_for_subscribers": readers})
    stats = tmp_path / "sim.json"
    sim_values = {
        **chain,
        "task.space": settings.space,
        "payload_mass": settings.payload_mass,
        "duration": settings.duration,
        "wall.point": list(PANDA.wall_point),
        "wall.normal": list(PANDA.normal),
        # initial_positions left empty: the Panda's task's first knot by inverse kinematics
        "wait_for_subscribers": 2,
        "stats_file": str(stats),
        "command_timeout": 10.0,  # every command waited for, however loaded the machine
        "sensors.joint_order": joint_order,
    }
    sim_file = _params_file(tmp_path / "sim.yaml", SIM_NODE, sim_values)
    states = probe.record(JointState, "/joint_states")
    wrenches = probe.record(WrenchStamped, "/ft_sensor/wrench")
    commands = probe.record(Float64MultiArray, "/effort_controller/commands")
    references = probe.record(JointTrajectory, "/imcic/reference") if sigma_topics else []
    sigmas = {topic: probe.record(Vector3Stamped, topic) for topic in sigma_topics}
    start_process([*exe("controller_node"), "--ros-args", "--params-file", str(controller)], env=ros_env,
                  name="controller")
    # Both sides of the probe's readers of the answers matched before the first state: the
    # controller waits for them on its side (wait_for_subscribers), the probe here on its own.
    answers = ["/effort_controller/commands", *(["/imcic/reference"] if sigma_topics else []), *sigma_topics]
    probe.wait_for_publishers(answers)
    sim = start_process([*exe("sim_node"), "--ros-args", "--params-file", str(sim_file)], env=ros_env, name="sim")
    assert probe.spin_until(lambda: sim.poll() is not None, 180.0), "the simulator did not finish"
    assert sim.returncode == 0, start_process.log(sim)
    steps = round(settings.duration / settings.period)  # states 0 … steps are published and answered
    last = steps * 1_000_000
    assert probe.spin_until(lambda: bool(states) and _key(states[-1]) >= last, 60.0)
    assert probe.spin_until(lambda: len({m.layout.dim[0].label for m in commands}) > steps, 30.0)
    answered = [references, *sigmas.values()] if sigma_topics else []
    assert probe.spin_until(lambda: all(bool(r) and _key(r[-1]) >= last for r in answered), 30.0)
    order = slice(None, None, -1 if joint_order == "reversed" else 1)  # the chain's order from the states'
    names = tuple(states[0].name)[order]
    assert names == setup.controller.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    got = {_key(m) // 1_000_000: m for m in states}
    missing = sorted(set(range(steps + 1)) - set(got))
    assert not missing, f"missing states {missing[:10]}"
    ks = list(range(steps + 1))
    # The nodes add transport, not behaviour: the same numbers, bit for bit.
    np.testing.assert_array_equal(np.array([got[k].position[order] for k in ks]), run.q)
    np.testing.assert_array_equal(np.array([got[k].velocity[order] for k in ks]), run.dq)
    # Each state's effort is the torque applied over the period before it: τ_{k-1}.
    np.testing.assert_array_equal(np.array([got[k].effort[order] for k in ks[1:]]), run.tau[:steps])
    answers: dict[str, Any] = {}
    for m in commands:  # the first answer to each state (a repeated state is answered again)
        answers.setdefault(m.layout.dim[0].label, m.data)
    tau = np.array(list(answers.values()))
    assert tau.shape == (steps + 1, 7)
    np.testing.assert_array_equal(tau, run.tau)
    assert {m.header.frame_id for m in wrenches} == {"panda_link8"}
    return Lockstep(setup, run, steps, got, list(wrenches), {_key(m) // 1_000_000: m for m in references},
                    {topic: {_key(m) // 1_000_000: m for m in r} for topic, r in sigmas.items()}, tau,
                    json.loads(stats.read_text()))


def _finished(run: Lockstep) -> None:
    """The simulator's own account of the run: every step commanded, the in-process end state."""
    s = run.stats
    assert s["steps"] == run.steps and s["fresh_steps"] == run.steps and s["zero_torque_steps"] == 0
    np.testing.assert_array_equal(s["final_q"], run.run.q[run.steps])
    np.testing.assert_array_equal(s["final_dq"], run.run.dq[run.steps])


# The states' names in either order; the reversed run over the free motion only (the names'
# mapping is the same at every step: the impact adds nothing to it, and its run costs a third).
@pytest.mark.parametrize("joint_order", ["model", "reversed"])
def test_the_panda_through_the_nodes_in_lockstep_is_the_in_process_run_bit_for_bit(
    joint_order: str, probe: Probe, ros_env: dict[str, str], start_process: Any, tmp_path: Path
) -> None:
    settings = SETTINGS if joint_order == "model" else replace(SETTINGS, duration=POSE_DURATION_S)
    run = _lockstep(settings, joint_order, probe, ros_env, start_process, tmp_path)
    if joint_order == "model":
        assert np.linalg.norm(run.run.f_ext, axis=1).max() > 50.0, "the segment must include the impact"
    _finished(run)


def test_the_panda_s_pose_task_through_the_nodes_is_the_in_process_run_bit_for_bit(
    probe: Probe, ros_env: dict[str, str], start_process: Any, tmp_path: Path
) -> None:
    """task.space pose: the wrench's torque read, the reference on six axes, the rotational σ
    on its own topic; the free motion's first POSE_DURATION_S."""
    run = _lockstep(POSE_SETTINGS, "model", probe, ros_env, start_process, tmp_path,
                    (IMPEDANCE_ERROR_TOPIC, ROTATIONAL_TOPIC))
    _finished(run)
    ks = range(run.steps + 1)
    refs = [run.references[k] for k in ks]
    assert {tuple(r.joint_names) for r in refs} == {("x", "y", "z", "rx", "ry", "rz")}
    x_d = np.array([r.points[0].positions for r in refs])
    np.testing.assert_array_equal(x_d[:, :3], run.run.xd)
    assert not x_d[:, 3:].any()  # the orientation held at activation's: its error's reference is 0
    e_r = run.run.orientation_error
    assert e_r is not None and np.abs(e_r).max() > 0.0  # the orientation moves off R_d in the free motion
    # σ of the six axes, from a fresh core stepped on the very messages the controller read: the
    # translational on /imcic/impedance_error, the rotational (N·m) on its sibling, base frame.
    core = set_up_task(PANDA, default_urdf_dir(), POSE_SETTINGS).controller
    wrench = {_key(m) // 1_000_000: m.wrench for m in run.wrenches}
    expected = []
    for k in ks:
        m, w = run.states[k], wrench[k]
        f = (w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z)
        state = core.measure(from_stamp(m.header.stamp.sec, m.header.stamp.nanosec), m.position, m.velocity, f)
        expected.append(core.live_sigma(state, core.step(state).reference))
    for topic, rows in ((IMPEDANCE_ERROR_TOPIC, slice(0, 3)), (ROTATIONAL_TOPIC, slice(3, 6))):
        got = run.sigmas[topic]
        assert sorted(got) == list(ks) and {m.header.frame_id for m in got.values()} == {"panda_link0"}
        sigma = np.array([[m.vector.x, m.vector.y, m.vector.z] for m in (got[k] for k in ks)])
        np.testing.assert_array_equal(sigma, np.array(expected)[:, rows])
        assert np.abs(sigma).max() > 0.0


def test_a_torque_the_integration_cannot_hold_ends_the_simulator_with_an_error_never_a_nan(
    probe: Probe, ros_env: dict[str, str], start_process: Any, tmp_path: Path
) -> None:
    # A law run away to the command gate's ±1e4 N·m on every joint of the Panda (its joints
    # take 87 / 12 N·m): the plant's step leaves the finite numbers within a few dozen steps.
    setup = set_up_task(PANDA, default_urdf_dir(), SETTINGS)
    stats = tmp_path / "sim.json"
    values = {k: setup.values[k] for k in ("robot_description_file", "base_frame", "tool_frame", "locked_joints")}
    values.update({"task.space": "position", "wall.point": list(PANDA.wall_point), "wall.normal": list(PANDA.normal),
                   "duration": 1.0, "command_source": "", "command_timeout": 10.0, "wait_for_subscribers": 1,
                   "stats_file": str(stats)})
    states = probe.record(JointState, "/joint_states")
    probe.record(WrenchStamped, "/ft_sensor/wrench")  # the simulator starts once both have a reader
    commands = probe.publisher(Float64MultiArray, "/effort_controller/commands")
    sim = start_process([*exe("sim_node"), "--ros-args", "--params-file",
                         str(_params_file(tmp_path / "sim.yaml", SIM_NODE, values))], env=ros_env, name="sim")
    rng = np.random.default_rng(0)
    answered = 0

    def answer() -> bool:  # one command per new state, as a controller in lockstep
        nonlocal answered
        if len(states) > answered:
            answered = len(states)
            commands.publish(Float64MultiArray(data=rng.choice([-1e4, 1e4], size=7).tolist()))
        return sim.poll() is not None

    assert probe.spin_until(answer, 60.0), start_process.log(sim)
    log = start_process.log(sim)
    assert sim.returncode == 2 and "diverged" in log and "[ERROR]" in log and "Traceback" not in log, log
    assert 1 < len(states) < 200
    assert all(np.all(np.isfinite(m.position)) and np.all(np.isfinite(m.velocity)) for m in states)
    s = json.loads(stats.read_text())
    assert np.all(np.isfinite(s["final_q"])) and np.all(np.isfinite(s["final_dq"]))


_INERTIA = '<inertial><mass value="1"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial>'


def _two_links(second: str = _INERTIA, extra: str = "") -> str:
    joint = ('<joint name="{0}" type="revolute"><parent link="{1}"/><child link="{2}"/><axis xyz="0 0 1"/>'
             '<limit lower="-2" upper="2" effort="10" velocity="2"/></joint>')
    return (f'<robot name="two"><link name="base">{_INERTIA}</link><link name="l1">{second}</link>'
            f'<link name="l2">{_INERTIA}</link>{joint.format("j1", "base", "l1")}{joint.format("j2", "l1", "l2")}'
            f'{extra}</robot>')


BAD_URDFS = {
    "xml": ({"robot_description": "<robot name='x'><link name='a'>", "tool_frame": "a"},
            "robot_description is not readable XML: no element found: line 1"),
    "tool frame": ({"robot_description_file": str(default_urdf_dir() / "panda.urdf"), "tool_frame": "flange",
                    "locked_joints": ["panda_finger_joint1:0.02", "panda_finger_joint2:0.02"]},
                   "tool_frame 'flange' is not a frame of"),
    "closed chain": ({"robot_description": _two_links(extra='<joint name="j3" type="fixed"><parent link="base"/>'
                                                           '<child link="l2"/></joint>'), "tool_frame": "l2"},
                     "link 'l2' is the child of joints 'j2' and 'j3': a closed chain"),
    "inertia": ({"robot_description": _two_links(second=""), "tool_frame": "l2"},
                "link 'l1', moved by joint 'j1', has no inertia"),
}


@pytest.mark.parametrize("executable, node", [("sim_node", SIM_NODE), ("controller_node", CONTROLLER_NODE)])
@pytest.mark.parametrize("case", sorted(BAD_URDFS))
def test_a_urdf_that_cannot_be_ends_the_node_at_start_naming_the_culprit(
    case: str, executable: str, node: str, ros_env: dict[str, str], start_process: Any, tmp_path: Path
) -> None:
    values, reason = BAD_URDFS[case]
    params = _params_file(tmp_path / "params.yaml", node, values)
    proc = start_process([*exe(executable), "--ros-args", "--params-file", str(params)], env=ros_env, name=node)
    assert proc.wait(timeout=60) == 2
    log = start_process.log(proc)
    assert reason in log and "Traceback" not in log, log
    assert "active:" not in log and "stats" not in log, log  # nothing started: no law, no run


def test_a_controller_whose_states_lack_the_urdf_joints_ends_before_any_command(
    probe: Probe, ros_env: dict[str, str], start_process: Any, tmp_path: Path
) -> None:
    setup = set_up_task(PANDA, default_urdf_dir(), SETTINGS)
    params = _params_file(tmp_path / "controller.yaml", CONTROLLER_NODE, setup.values)
    commands = probe.record(Float64MultiArray, "/effort_controller/commands")
    states = probe.publisher(JointState, "/joint_states")
    wrenches = probe.publisher(WrenchStamped, "/ft_sensor/wrench")
    proc = start_process([*exe("controller_node"), "--ros-args", "--params-file", str(params)], env=ros_env,
                         name="controller")

    def publish() -> bool:
        if proc.poll() is not None:
            return True
        w = WrenchStamped()
        wrenches.publish(w)
        js = JointState(name=["joint1", "joint2"], position=[0.0, 1.0], velocity=[0.0, 0.0])
        states.publish(js)
        return False

    assert probe.spin_until(publish, 60.0), "the controller did not end"
    assert proc.returncode == 2
    log = start_process.log(proc)
    assert "without panda_joint1, panda_joint2" in log and "Traceback" not in log, log
    assert not commands


def test_a_target_on_the_panda_moves_the_reference_and_a_bad_one_is_refused_with_the_reason(
    probe: Probe, ros_env: dict[str, str], start_process: Any, tmp_path: Path
) -> None:
    """reference.source target through the controller node: ~/target takes (x, y, z) in
    base_frame; a stand-in driver holds the Panda still at the task's first knot."""
    setup = set_up_task(PANDA, default_urdf_dir(), SETTINGS)
    values = {**setup.values, "reference.source": "target", "use_sim_time": False, "wrench.pairing": "latest",
              "safety.max_saturated_time": 0.0}
    params = _params_file(tmp_path / "controller.yaml", CONTROLLER_NODE, values)
    refs = probe.record(JointTrajectory, "/imcic/reference")
    states, wrenches = probe.publisher(JointState, "/joint_states"), probe.publisher(WrenchStamped, "/ft_sensor/wrench")
    q = setup.plant.read().position.tolist()
    names = [f"panda_joint{i}" for i in range(1, 8)]

    def publish() -> None:
        stamp = probe.node.get_clock().now().to_msg()
        wrenches.publish(WrenchStamped(header=Header(stamp=stamp, frame_id=values["tool_frame"])))
        states.publish(JointState(header=Header(stamp=stamp), name=names, position=q, velocity=[0.0] * 7))

    probe.node.create_timer(0.005, publish)
    proc = start_process([*exe("controller_node"), "--ros-args", "--params-file", str(params)], env=ros_env,
                         name="controller")
    assert probe.spin_until(lambda: len(refs) > 20, 60.0), start_process.log(proc)
    held = np.array(refs[-1].points[0].positions)
    target = probe.publisher(PointStamped, "/imcic_controller/target")
    probe.wait_for_subscribers(target)
    goal = held + np.array([0.0, -0.03, 0.0])  # a move of 1.875 · 0.03 m / 0.1 m/s
    for point, frame in ((goal, values["base_frame"]), ((2.0, 0.0, 0.5), ""), (held, "tool0")):
        msg = PointStamped(header=Header(frame_id=frame))
        msg.point.x, msg.point.y, msg.point.z = (float(v) for v in point)
        target.publish(msg)
    assert probe.spin_until(lambda: np.allclose(refs[-1].points[0].positions, goal, atol=1e-9), 10.0)
    log = start_process.log(proc)
    assert "a move of 0.56 s" in log and "out of reach" in log and "its frame is 'tool0'" in log, log


def test_a_tare_on_the_panda_takes_the_sensors_six_axis_bias_and_the_bag_reads_the_force_the_controller_read(
    probe: Probe, ros_env: dict[str, str], start_process: Any, tmp_path: Path
) -> None:
    """The simulator's F/T sensor with a bias in the tool frame (5 N along z and a moment); the
    controller holds the Panda in lockstep and is pushed off by bias / K; `~/tare` at rest sets
    `ft.offset` to the six values, the tool comes back, and the recorded bag's F_e (the
    controller's measurement rebuilt with the `ft.offset` in force at each sample) is the bias
    turned into the base frame before the tare and 0 after it."""
    from std_srvs.srv import Trigger

    from imcic_ros.bags.arm_reader import read_arm_recording

    bias = [0.0, 0.0, 5.0, 0.1, -0.2, 0.05]
    setup = set_up_task(PANDA, default_urdf_dir(), SETTINGS)
    chain = {k: setup.values[k] for k in ("robot_description_file", "base_frame", "tool_frame", "locked_joints")}
    bag = tmp_path / "bag"
    params = tmp_path / "nodes.yaml"
    params.write_text(yaml.safe_dump(json.loads(json.dumps({  # no YAML aliases: rcl refuses them
        SIM_NODE: {"ros__parameters": {
            **chain, "duration": 0.0, "wall.point": list(PANDA.wall_point), "wall.normal": list(PANDA.normal),
            "wait_for_subscribers": 2, "command_timeout": 10.0, "sensors.force_bias": bias}},
        CONTROLLER_NODE: {"ros__parameters": {
            **setup.values, "reference.source": "hold", "impedance.damping": [200.0], "wait_for_subscribers": 4}},
        "imcic_recorder": {"ros__parameters": {"output": str(bag)}},
    }))))
    newest: list[JointState] = []
    sub = probe.node.create_subscription(JointState, "/joint_states", lambda m: newest.__setitem__(slice(None), [m]), 1)
    args = ["--ros-args", "--params-file", str(params)]
    procs = [start_process([*exe(name), *args], env=ros_env, name=name)
             for name in ("recorder_node", "controller_node", "sim_node")]

    def sim_time() -> float:
        return _key(newest[-1]) * 1e-9 if newest else 0.0

    assert probe.spin_until(lambda: sim_time() > 2.0, 180.0), start_process.log(procs[2])  # 4 time constants B/K
    answer = probe.call(Trigger, f"/{CONTROLLER_NODE}/tare", Trigger.Request())
    assert answer.success and "N, N·m" in answer.message, answer
    offset = probe.get_parameters(CONTROLLER_NODE, ["ft.offset"])[0]
    np.testing.assert_allclose(offset, bias, atol=1e-9)
    tared = sim_time()
    assert probe.spin_until(lambda: sim_time() > tared + 2.0, 180.0)
    for proc in procs[::-1]:
        start_process.stop(proc)
    probe.node.destroy_subscription(sub)
    rec = read_arm_recording(bag)
    held = rec.x[0]
    drift = np.linalg.norm(rec.x - held, axis=1)
    t_tare = next(t for t, node, changed in rec.changes if node == f"/{CONTROLLER_NODE}" and "ft.offset" in changed)
    before, after = rec.t < t_tare, rec.t >= t_tare
    rotation = np.array([setup.controller.settings.model.forward_kinematics(q)[1] for q in rec.q[before][-1:]])[0]
    print(f"\nhold drift {1e3 * drift[before][-1]:.2f} mm before the tare, {1e3 * drift[-1]:.3f} mm 2 s after; "
          f"|F_e| {np.linalg.norm(rec.f_ext[before][-1]):.3f} N before, {np.abs(rec.f_ext[after]).max():.1e} N after")
    assert drift[before][-1] == pytest.approx(5.0 / 400.0, rel=0.05), drift[before][-1]
    assert drift[-1] < 1e-3, drift[-1]
    np.testing.assert_allclose(rec.f_ext[before][-1], rotation @ bias[:3], atol=1e-6)
    assert np.abs(rec.f_ext[after]).max() < 1e-6, np.abs(rec.f_ext[after]).max()


def test_an_effort_limit_above_the_urdfs_is_named_in_a_warning_at_activation(
    probe: Probe, ros_env: dict[str, str], start_process: Any, tmp_path: Path
) -> None:
    """effort_limit 50 N·m on the Panda, whose wrist joints take 12 N·m (its URDF): the controller
    takes it (a study may want it) and says at activation which joints it exceeds."""
    setup = set_up_task(PANDA, default_urdf_dir(), SETTINGS)
    params = _params_file(tmp_path / "controller.yaml", CONTROLLER_NODE,
                          {**setup.values, "effort_limit": [50.0], "use_sim_time": False})
    proc = start_process([*exe("controller_node"), "--ros-args", "--params-file", str(params)], env=ros_env,
                         name="controller")
    assert probe.spin_until(lambda: "active:" in start_process.log(proc) or proc.poll() is not None, 60.0)
    probe.spin_for(0.2)
    log = start_process.log(proc)
    assert ("effort_limit above the URDF's <limit effort> (panda_joint5 50 > 12, panda_joint6 50 > 12, "
            "panda_joint7 50 > 12 N·m)") in log, log
    assert "panda_joint1 50" not in log and proc.poll() is None
