"""The simulator as a stand-in for a ros2_control arm's driver (config/driver.yaml), and the
controller beside it, as real processes (each test on its own ROS_DOMAIN_ID): wall-clock stamps
and no /clock, the joints by name and in either order, a measured effort, an F/T sensor with a
bias, a tool frame and a clock of its own, /diagnostics once a second in either mode, refusals
at start-up, and the controller commanding the arm toward the task's first knot.

The simulator-only tests run the driver at 250 Hz: what they check does not depend on the rate,
and the probe keeps up with every message."""

from __future__ import annotations

import json
import math
import os
import signal
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rclpy.serialization import deserialize_message
from ros_probe import RECORD_QOS, Probe, exe, stamp_ns
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from imcic_ros.core.arm import ArmModel
from imcic_ros.core.force_sensor import base_to_tool
from imcic_ros.core.moves import rest_to_rest_time
from imcic_ros.interface import TOOL_FRAME

pytestmark = pytest.mark.ros

DRIVER = Path(__file__).resolve().parents[1] / "config" / "driver.yaml"
PROFILE = yaml.safe_load(DRIVER.read_text())
SIM = PROFILE["imcic_sim"]["ros__parameters"]
CONTROLLER = PROFILE["imcic_controller"]["ros__parameters"]
ARM = ArmModel(tuple(SIM["arm.link_lengths"]), tuple(SIM["arm.link_masses"]))
SLOW = "rate_hz:=250.0"
STATUS = "imcic_sim: simulation"


def _sim(start_process: Any, ros_env: dict[str, str], *params: str, extra: tuple[str, ...] = ()) -> Any:
    """sim_node with the driver profile, then `params` (NAME:=VALUE) and `extra` ROS arguments."""
    args = [a for p in params for a in ("-p", p)]
    return start_process([*exe("sim_node"), "--ros-args", "--params-file", str(DRIVER), *args, *extra], env=ros_env,
                         name="sim")


def _by_stamp(messages: list[Any]) -> dict[int, Any]:
    return {stamp_ns(m): m for m in messages}


def _stall(process: Any, seconds: float) -> None:
    """Stop `process` (SIGSTOP) for `seconds`, as a driver whose host stalls; it goes on after
    (SIGCONT) whatever interrupts the wait."""
    os.kill(process.pid, signal.SIGSTOP)
    try:
        time.sleep(seconds)
    finally:
        os.kill(process.pid, signal.SIGCONT)


def _command(tau: tuple[float, float]) -> Float64MultiArray:
    return Float64MultiArray(data=list(tau))


@pytest.mark.parametrize("order", ["model", "reversed"])
def test_the_driver_publishes_its_joints_by_name_on_the_wall_clock_and_no_clock(
    probe: Probe, ros_env: dict[str, str], start_process: Any, order: str
) -> None:
    states = probe.record(JointState, "/joint_states")
    truth = probe.record(JointState, "/imcic/ground_truth")
    wrenches = probe.record(WrenchStamped, "/ft_sensor/wrench")
    clocks = probe.record(Clock, "/clock")
    sim = _sim(start_process, ros_env, SLOW, f"sensors.joint_order:={order}")
    assert probe.spin_until(lambda: len(states) >= 250 and len(truth) >= 250, 60.0), start_process.log(sim)
    now = time.time()
    assert sim.poll() is None
    names = ["shoulder", "elbow"] if order == "model" else ["elbow", "shoulder"]
    assert all(list(m.name) == names for m in states)
    assert all(list(m.name) == ["shoulder", "elbow"] for m in truth)  # the truth in the model's order
    # The system time of publication, as a driver stamps: within a second of ours, 4 ms apart.
    stamps = np.array([stamp_ns(m) for m in states]) * 1e-9
    assert abs(stamps[-1] - now) < 1.0
    assert np.all(np.diff(stamps) > 0.0) and 0.003 < np.median(np.diff(stamps)) < 0.005
    assert not clocks and probe.node.count_publishers("/clock") == 0
    assert all(w.header.frame_id == "base_link" for w in wrenches)
    # Each joint's reading is its own: the 20-bit encoder's angle of the true one.
    step = 2 * math.pi / SIM["sensors.encoder_resolution"]
    true_q = {stamp_ns(m): np.array(m.position) for m in truth}
    pairs = [(np.array(m.position), true_q[stamp_ns(m)]) for m in states if stamp_ns(m) in true_q]
    assert len(pairs) > 100
    for position, q in pairs:
        reading = position if order == "model" else position[::-1]
        assert np.all(q - reading >= 0.0) and np.all(q - reading < step)


def test_the_wrench_carries_the_bias_the_tool_frame_and_a_stamp_of_its_own(
    probe: Probe, ros_env: dict[str, str], start_process: Any
) -> None:
    """The tip pushed against the wall (commands from the probe: command_source ''), an exact F/T
    sensor at the tip with a bias, on a clock 4 ms behind the joints'."""
    truth = probe.record(JointState, "/imcic/ground_truth")
    wrenches = probe.record(WrenchStamped, "/ft_sensor/wrench")
    start = (0.30, 0.44)
    q0 = ARM.inverse_kinematics(np.array(start))
    push = tuple(float(v) for v in ARM.jacobian(q0).T @ np.array([0.0, 40.0]))  # 40 N toward the wall
    commands = probe.publisher(Float64MultiArray, "/effort_controller/commands")
    sim = _sim(
        start_process, ros_env, SLOW, f"initial_position:=[{start[0]}, {start[1]}]", "command_source:=''",
        "noise.force:=0.0", "sensors.force_resolution:=0.0", "sensors.force_bias:=[1.5, -2.0]",
        "sensors.wrench_frame:=tool", "sensors.wrench_stamp_offset:=-0.004",
    )
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline and sum(abs(m.effort[1]) > 5.0 for m in truth) < 200:
        commands.publish(_command(push))
        probe.spin_for(0.02)
    assert sim.poll() is None, start_process.log(sim)
    assert all(w.header.frame_id == TOOL_FRAME for w in wrenches)  # the URDF's tool link
    by_stamp = _by_stamp(truth)
    offset_ns = -4_000_000
    checked = 0
    for w in wrenches:
        m = by_stamp.get(stamp_ns(w) - offset_ns)  # the state of the same step
        if m is None:
            continue
        f_tool = base_to_tool((m.effort[0], m.effort[1]), m.position[0], m.position[1])
        expected = (f_tool[0] + 1.5, f_tool[1] - 2.0)
        assert (w.wrench.force.x, w.wrench.force.y) == pytest.approx(expected, abs=1e-9)
        checked += abs(m.effort[1]) > 5.0
    assert checked >= 100, f"{checked} wrenches in contact matched a state 4 ms later"


@pytest.mark.parametrize("effort", ["measured", "applied"])
def test_a_measured_effort_is_the_applied_torque_plus_noise_of_its_std(
    probe: Probe, ros_env: dict[str, str], start_process: Any, effort: str
) -> None:
    """Torques below the joints' stiction hold the arm at rest: the torque applied is the command."""
    states = probe.record(JointState, "/joint_states")
    commands = probe.publisher(Float64MultiArray, "/effort_controller/commands")
    tau = (1.0, -0.5)
    sim = _sim(start_process, ros_env, SLOW, "command_source:=''", f"sensors.effort:={effort}")

    def applied() -> list[Any]:
        return [m for m in states if abs(m.effort[0] - tau[0]) < 0.5 and abs(m.effort[1] - tau[1]) < 0.5]

    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline and len(applied()) < 600:
        commands.publish(_command(tau))
        probe.spin_for(0.02)
    assert sim.poll() is None, start_process.log(sim)
    err = np.array([m.effort for m in applied()]) - tau
    assert len(err) >= 600
    if effort == "applied":
        assert np.all(err == 0.0)
        return
    std = SIM["noise.effort"]
    assert 0.0 < std and np.all(np.abs(err.mean(axis=0)) < 0.3 * std)
    np.testing.assert_allclose(err.std(axis=0), [std, std], rtol=0.2)


@pytest.mark.serial
@pytest.mark.parametrize("mode", ["realtime", "lockstep"])
def test_diagnostics_arrive_once_a_second_with_the_counters_in_either_mode(
    probe: Probe, ros_env: dict[str, str], start_process: Any, mode: str
) -> None:
    """The probe commands (command_source ''), at 50 Hz in realtime (late steps: WARN), answering
    every state in lockstep (OK); then it stops, and the next status is an ERROR."""
    statuses: list[tuple[float, Any]] = []
    probe.node.create_subscription(
        DiagnosticArray, "/diagnostics",
        lambda msg: statuses.extend((stamp_ns(msg) * 1e-9, s) for s in msg.status if s.name == STATUS), 10,
    )
    commands = probe.publisher(Float64MultiArray, "/effort_controller/commands")
    answering = [True]
    if mode == "realtime":
        sim = _sim(start_process, ros_env, SLOW, "command_source:=''", "command_timeout:=0.5")
    else:
        # Lockstep on sim time (the defaults), paced by the probe's answers to each state.
        def answer(_: JointState) -> None:
            if answering[0]:
                commands.publish(_command((0.0, 0.0)))

        probe.node.create_subscription(JointState, "/joint_states", answer, 10)
        params = ["command_source:=''", "duration:=0.0", "command_timeout:=0.5", "wait_for_subscribers:=0"]
        sim = start_process([*exe("sim_node"), "--ros-args", *(a for p in params for a in ("-p", p))], env=ros_env,
                            name="sim")
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline and len(statuses) < 4:
        if mode == "realtime":
            commands.publish(_command((0.0, 0.0)))
        probe.spin_for(0.02)
    assert len(statuses) >= 4, start_process.log(sim)
    stamps = np.array([t for t, _ in statuses])
    assert np.all(np.abs(np.diff(stamps) - 1.0) < 0.3), np.diff(stamps)
    last = {kv.key: kv.value for kv in statuses[-1][1].values}
    keys = {"steps", "fresh_share", "zero_torque_steps", "command_losses", "late_steps", "latency_p50_us",
            "latency_p99_us", "mode", "clock"}
    assert keys <= set(last), last
    assert (last["mode"], last["clock"]) == (mode, "wall" if mode == "realtime" else "sim")
    assert int(last["steps"]) > 0 and last["command_losses"] == "0"
    assert float(last["latency_p50_us"]) <= float(last["latency_p99_us"])
    if mode == "realtime":  # one command in every 50 Hz period of 4 ms steps: most steps late
        assert statuses[-1][1].level == DiagnosticStatus.WARN and int(last["late_steps"]) > 0
        assert float(last["fresh_share"]) < 0.5
    else:
        assert statuses[-1][1].level == DiagnosticStatus.OK and float(last["fresh_share"]) == 1.0
    # The commands stop: zero torque after command_timeout, an ERROR in the period it happens.
    answering[0] = False
    seen = len(statuses)
    assert probe.spin_until(lambda: any(s.level == DiagnosticStatus.ERROR for _, s in statuses[seen:]), 10.0)
    error = next(s for _, s in statuses[seen:] if s.level == DiagnosticStatus.ERROR)
    assert "no command" in error.message and {kv.key: kv.value for kv in error.values}["command_losses"] == "1"


@pytest.mark.parametrize(
    "params, reason",
    [
        (["mode:=lockstep"], "clock = wall needs mode = realtime"),
        (["sensors.wrench_frame:=world"], "sensors.wrench_frame = 'world' is not allowed: one of base, tool"),
        (["sensors.effort:=estimated"], "sensors.effort = 'estimated' is not allowed: one of applied, measured"),
    ],
)
def test_a_driver_that_cannot_be_is_refused_at_start_up_with_its_reason(
    ros_env: dict[str, str], start_process: Any, params: list[str], reason: str
) -> None:
    sim = _sim(start_process, ros_env, *params)
    assert sim.wait(timeout=60) == 2
    log = start_process.log(sim)
    assert reason in log and "Traceback" not in log


@pytest.mark.serial
def test_the_controller_beside_the_driver_commands_the_arm_to_the_tasks_first_knot(
    probe: Probe, ros_env: dict[str, str], start_process: Any
) -> None:
    """Both nodes from config/driver.yaml, the wrench on ros2_control's topic (standard remaps of
    the relative name): the controller matches the joints by name, pairs each state with the
    newest wrench on the wall clock and moves the tip from 0.2 m away toward the first knot over
    reference.approach_time. The probe keeps the raw bytes while the nodes run (it must not take
    the CPU from the 1 kHz loop) and decodes them after the approach. On a loaded machine the
    loop falls behind the wall clock and the tip lags the approach: the bound is half the way,
    where an idle machine gets to the knot."""
    commands: list[bytes] = []
    truth: list[bytes] = []
    wrenches: list[bytes] = []
    for msg_type, topic, store in (
        (Float64MultiArray, "/effort_controller/commands", commands),
        (JointState, "/imcic/ground_truth", truth),
        (WrenchStamped, "/force_torque_sensor_broadcaster/wrench", wrenches),
    ):
        probe.node.create_subscription(msg_type, topic, store.append, RECORD_QOS, raw=True)
    sim = _sim(start_process, ros_env, extra=("-r", "ft_sensor/wrench:=force_torque_sensor_broadcaster/wrench"))
    assert probe.spin_until(lambda: len(truth) > 10 and len(wrenches) > 10, 60.0), start_process.log(sim)
    controller = start_process(
        [*exe("controller_node"), "--ros-args", "--params-file", str(DRIVER),
         "-r", "ft_sensor/wrench:=/force_torque_sensor_broadcaster/wrench"],
        env=ros_env, name="controller",
    )
    assert probe.spin_until(lambda: bool(commands), 60.0), start_process.log(controller)
    # reference.approach_time, or longer where reference.max_speed asks.
    approach = rest_to_rest_time(
        0.2, float(CONTROLLER["reference.approach_time"]), float(CONTROLLER["reference.max_speed"])
    )
    started = time.monotonic()
    probe.spin_until(lambda: time.monotonic() - started > approach + 1.5, 30.0)
    knot = np.array([CONTROLLER["trajectory.x"][0], CONTROLLER["trajectory.y"][0]])

    def distance(m: JointState) -> float:
        return float(np.linalg.norm(ARM.forward_kinematics(np.array(m.position)) - knot))

    rest = deserialize_message(truth[0], JointState)
    assert distance(rest) == pytest.approx(0.2, abs=1e-6)  # at rest where the profile starts it
    # The takeover, dated by the arm itself: its first true state off the rest position. The
    # probe cannot date it: discovery matches the probe with the controller on its own time, and
    # the commands before that never reach the probe.
    moved = next((i for i, raw in enumerate(truth)
                  if not np.array_equal(deserialize_message(raw, JointState).position, rest.position)), None)
    assert moved is not None, "the arm never left its rest position"
    # The approach and the task's first hold (1 s), on the states' stamps; then the task moves
    # away from the knot. A probe behind the stream catches up first.
    end = stamp_ns(deserialize_message(truth[moved], JointState)) + round((approach + 1.0) * 1e9)
    assert probe.spin_until(lambda: stamp_ns(deserialize_message(truth[-1], JointState)) >= end, 30.0)
    assert sim.poll() is None and controller.poll() is None
    assert probe.node.count_publishers("/ft_sensor/wrench") == 0
    assert len(commands) > 1000, start_process.log(sim)
    states = [deserialize_message(raw, JointState) for raw in truth[moved:]]
    window = [distance(m) for m in states if stamp_ns(m) <= end]
    path = window[::100]
    # Toward the knot: the figures of the approach itself are test_real_arm_runs's.
    assert min(path) < path[0] - 0.1, path
    assert window[-1] < 0.1, path


def test_on_the_wall_clock_the_arm_does_not_wait_for_a_stalled_driver(
    probe: Probe, ros_env: dict[str, str], start_process: Any, tmp_path: Path
) -> None:
    """A driver stalled for 0.5 s (SIGSTOP): the periods it missed pass as the arm's time, with
    the command held and no state published, so that the states' wall-clock stamps stay the
    arm's own time: at the end sim time and the run's wall time differ by far less than
    the stall."""
    stats = tmp_path / "stats.json"
    states = probe.record(JointState, "/joint_states")
    sim = _sim(start_process, ros_env, "duration:=3.0", f"stats_file:={stats}")
    assert probe.spin_until(lambda: len(states) > 200, 60.0), start_process.log(sim)
    _stall(sim, 0.5)
    assert probe.spin_until(lambda: stats.exists(), 60.0), start_process.log(sim)
    run = json.loads(stats.read_text())
    assert run["overruns"] >= 1, run
    assert run["sim_time_s"] == pytest.approx(3.0, abs=0.0015), run
    # Measured 0.06-0.09 s with the stall passed as the arm's time (the run's end is in wall_s
    # too), 0.6 s when the arm waited for the driver.
    assert abs(run["wall_s"] - run["sim_time_s"]) < 0.25, run
    gaps = np.diff(sorted(stamp_ns(m) for m in states)) * 1e-9
    assert gaps.max() > 0.4, "the stall left no gap in the states"


def test_a_driver_stalled_past_its_duration_ends_the_run_at_the_duration_with_its_last_state(
    probe: Probe, ros_env: dict[str, str], start_process: Any, tmp_path: Path
) -> None:
    """A driver stalled (SIGSTOP) until after its run's wall-clock end: the periods it missed
    pass up to the run's last step and no further, and that step's state is published. (The run
    starts once the probe reads its states and wrenches: on a loaded machine discovery alone can
    outlast a 2 s run.)"""
    stats = tmp_path / "stats.json"
    states = probe.record(JointState, "/joint_states")
    truth = probe.record(JointState, "/imcic/ground_truth")
    probe.record(WrenchStamped, "/ft_sensor/wrench")
    sim = _sim(start_process, ros_env, "duration:=2.0", f"stats_file:={stats}", "wait_for_subscribers:=1")
    assert probe.spin_until(lambda: len(states) > 200, 60.0), start_process.log(sim)
    _stall(sim, 2.5)  # from at least 0.2 s: past the end
    assert probe.spin_until(lambda: stats.exists(), 60.0), start_process.log(sim)
    run = json.loads(stats.read_text())
    assert run["overruns"] >= 1 and run["wall_s"] > 2.5, run
    assert (run["steps"], run["sim_time_s"]) == (2000, pytest.approx(2.0, abs=1e-9)), run
    assert probe.spin_until(lambda: sim.poll() is not None, 30.0) and sim.returncode == 0
    probe.spin_for(0.2)
    assert list(truth[-1].position) == pytest.approx(run["final_q"], abs=1e-12), (truth[-1], run)
    assert stamp_ns(states[-1]) == stamp_ns(truth[-1])
