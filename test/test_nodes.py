"""The nodes as real processes, talked to over ROS 2 (each test on its own ROS_DOMAIN_ID,
localhost only, every process stopped by PID at teardown)."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from geometry_msgs.msg import Vector3Stamped, WrenchStamped
from rclpy.serialization import serialize_message
from ros_probe import Probe, exe, stamp_ns
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

from imcic_ros.core.parameters import CONTROLLER_NODE, defaults
from imcic_ros.sim.simulation import simulate
from sim_node.stats import DurationHistogram

pytestmark = pytest.mark.ros


def _ns(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _key(msg: Any) -> int:
    return stamp_ns(msg)


def _stamp(msg: Any, t: float) -> None:
    ns = round(t * 1e9)
    msg.sec, msg.nanosec = divmod(ns, 1_000_000_000)


def _plain(values: list[Any]) -> list[Any]:
    return [v if isinstance(v, (str, int, float)) else list(v) for v in values]


def _state(t: float, q: list[float], dq: list[float], names: list[str] | None = None) -> JointState:
    js = JointState()
    _stamp(js.header.stamp, t)
    js.name = names if names is not None else ["joint1", "joint2"]
    js.position, js.velocity = q, dq
    return js


def _wrench(t: float, fy: float = 0.0) -> WrenchStamped:
    w = WrenchStamped()
    _stamp(w.header.stamp, t)
    w.header.frame_id = "base_link"
    w.wrench.force.y = fy
    return w


def _clock(t: float) -> Clock:
    c = Clock()
    _stamp(c.clock, t)
    return c


def test_lockstep_ros_run_equals_the_in_process_runner(
    probe: Probe, ros_env: dict[str, str], start_process: Any, tmp_path: Path
) -> None:
    states = probe.record(JointState, "/joint_states")
    wrenches = probe.record(WrenchStamped, "/ft_sensor/wrench")
    refs = probe.record(JointTrajectory, "/imcic/reference")
    sigmas = probe.record(Vector3Stamped, "/imcic/impedance_error")
    start_process(exe("controller_node"), env=ros_env, name="controller")
    stats = tmp_path / "sim.json"
    sim = start_process(
        [
            *exe("sim_node"),
            "--ros-args",
            "-p",
            "duration:=4.5",
            "-p",
            "wait_for_subscribers:=2",
            "-p",
            f"stats_file:={stats}",
            "-p",
            "command_timeout:=10.0",  # every command waited for, however loaded the machine
        ],
        env=ros_env,
        name="sim",
    )
    assert probe.spin_until(lambda: sim.poll() is not None, 120.0), "the simulator did not finish"
    assert sim.returncode == 0
    # The probe is slower than the nodes: let it work through what it has been sent.
    last = 4499 * 1_000_000
    assert probe.spin_until(lambda: all(m and _key(m[-1]) >= last for m in (states, wrenches, refs)), 60.0)
    run = simulate({"law": "imc_tde"}, {}, duration=4.5)
    k_of = {round(t * 1000): k for k, t in enumerate(run.samples.t)}
    got = {_key(m) // 1_000_000: m for m in states}
    common = sorted(set(got) & set(k_of))
    missing = sorted(set(k_of) - set(got))
    assert not missing, f"received {len(common)} of {len(k_of)} states, missing {missing[:10]}..."
    q_ros = np.array([got[k].position for k in common])
    dq_ros = np.array([got[k].velocity for k in common])
    idx = [k_of[k] for k in common]
    # The nodes add transport, not behaviour: the same numbers, bit for bit.
    np.testing.assert_array_equal(q_ros, run.q[idx])
    np.testing.assert_array_equal(dq_ros, run.dq[idx])
    fe = {_key(m) // 1_000_000: m.wrench.force.y for m in wrenches}
    assert max(fe.values()) > 50.0, "the segment must include the impact"
    np.testing.assert_array_equal(
        [fe[k] for k in common if k in fe], run.samples.f_ext[[k_of[k] for k in common if k in fe], 1]
    )
    ref = {_key(m) // 1_000_000: m.points[0].positions for m in refs}
    np.testing.assert_array_equal(
        [ref[k] for k in common if k in ref], run.samples.xd[[k_of[k] for k in common if k in ref]]
    )
    assert sigmas and all(math.isfinite(m.vector.x) and math.isfinite(m.vector.y) for m in sigmas)
    s = json.loads(stats.read_text())
    assert s["steps"] == 4500 and s["fresh_steps"] == 4500 and s["zero_torque_steps"] == 0


def test_sim_waits_in_lockstep_then_steps_once_per_command_then_times_out_to_zero_torque(
    probe: Probe, ros_env: dict[str, str], start_process: Any
) -> None:
    states = probe.record(JointState, "/joint_states")
    probe.record(WrenchStamped, "/ft_sensor/wrench")  # the sim waits for readers of both sensor topics
    cmd = probe.publisher(Float64MultiArray, "/effort_controller/commands")
    # The test drives the simulator by hand: it applies every publisher's commands.
    args = ["--ros-args", "-p", "command_timeout:=0.3", "-p", "command_source:=''"]
    sim = start_process([*exe("sim_node"), *args], env=ros_env, name="sim")
    assert probe.spin_until(lambda: len(states) >= 1, 30.0)
    probe.wait_for_subscribers(cmd)
    probe.spin_for(1.0)
    # No controller yet: the initial state is offered again and again, sim time stands still.
    assert {_key(m) for m in states} == {0}
    # Bad commands (NaN, the wrong count, bytes that are no Float64MultiArray) do not step it.
    for bad in (Float64MultiArray(data=[math.nan, 0.0]), Float64MultiArray(data=[1.0]), b"\x00\x01\x00\x00\x07"):
        cmd.publish(bad)
    probe.spin_for(0.5)
    assert {_key(m) for m in states} == {0}
    for k in range(1, 11):
        cmd.publish(Float64MultiArray(data=[0.5, -0.2]))
        assert probe.spin_until(lambda k=k: _key(states[-1]) == k * 1_000_000, 10.0), f"no state {k}"
    probe.spin_for(0.2)
    assert _key(states[-1]) == 10 * 1_000_000, "the sim must not step without a command"
    assert list(states[-1].effort) == [0.5, -0.2], "effort is the torque applied over the last period"
    # Commands stop: after command_timeout the sim steps with zero torque and says so.
    assert probe.spin_until(lambda: _key(states[-1]) >= 12 * 1_000_000, 10.0)
    assert list(states[-1].effort) == [0.0, 0.0]
    log = start_process.log(sim)
    assert "XMLPARSER" not in log, "the node's Fast DDS profile must load without errors"
    assert "stepping with zero torque" in log
    assert "dropped a command of 2 values [nan, 0.0]" in log and "dropped a malformed command" in log


@pytest.mark.serial  # a 1 kHz wall-clock loop
def test_realtime_sim_publishes_every_topic_every_millisecond_and_holds_then_drops_the_command(
    probe: Probe, ros_env: dict[str, str], start_process: Any
) -> None:
    states = probe.record(JointState, "/joint_states")
    wrenches = probe.record(WrenchStamped, "/ft_sensor/wrench")
    clocks = probe.record(Clock, "/clock")
    start_process(
        [*exe("sim_node"), "--ros-args", "-p", "mode:=realtime", "-p", "command_timeout:=0.2"], env=ros_env, name="sim"
    )
    ctl = start_process(exe("controller_node"), env=ros_env, name="controller")
    assert probe.spin_until(lambda: len(states) > 1500 and any(abs(e) > 0 for e in states[-1].effort), 60.0)
    stamps = np.array([_key(m) for m in states[-1000:]])
    assert np.all(np.diff(stamps) == 1_000_000), "one state per 1 ms of sim time"
    probe.spin_for(0.5)  # let the other topics' last messages in
    assert {_key(m) for m in wrenches} >= set(stamps.tolist())
    assert {_ns(m.clock) for m in clocks} >= set(stamps.tolist())
    start_process.stop(ctl)
    # The controller is gone: within command_timeout the arm gets zero torque, not the last command.
    assert probe.spin_until(lambda: list(states[-1].effort) == [0.0, 0.0], 10.0)


def test_parameters_are_set_and_refused_through_the_parameter_services(
    probe: Probe, ros_env: dict[str, str], start_process: Any
) -> None:
    start_process(exe("controller_node"), env=ros_env, name="controller")
    start_process(exe("sim_node"), env=ros_env, name="sim")
    ok = probe.set_parameters("imcic_controller", {"law": "pb_ic", "pb_ic.kp": [4e4, 4e4]})
    assert all(r.successful for r in ok), [r.reason for r in ok]
    assert _plain(probe.get_parameters("imcic_controller", ["law", "pb_ic.kp"])) == ["pb_ic", [4e4, 4e4]]

    bad = probe.set_parameters("imcic_controller", {"tde.mbar": [20.0, 20.0]})
    assert not bad[0].successful and "tde.mbar" in bad[0].reason and "must lie in" in bad[0].reason
    bad = probe.set_parameters("imcic_controller", {"law": "pid"})
    assert not bad[0].successful and "one of db_ic, pb_ic, im_ic, imc_tde" in bad[0].reason
    bad = probe.set_parameters("imcic_controller", {"impedance.mass": [0.0, 20.0]})
    assert not bad[0].successful and "impedance.mass[0] = 0.0 is out of range" in bad[0].reason
    # Atomic: one bad value and the whole set is refused.
    res = probe.set_parameters("imcic_controller", {"law": "db_ic", "impedance.damping": [-1.0, 900.0]}, atomic=True)
    assert not res[0].successful and "impedance.damping" in res[0].reason
    assert _plain(probe.get_parameters("imcic_controller", ["law", "tde.mbar", "impedance.mass"])) == [
        "pb_ic",
        defaults(CONTROLLER_NODE)["tde.mbar"],
        [20.0, 20.0],
    ]

    res = probe.set_parameters("imcic_sim", {"payload_mass": 6.0})
    assert res[0].successful, res[0].reason
    res = probe.set_parameters("imcic_sim", {"payload_mass": -1.0})
    assert not res[0].successful and "payload_mass" in res[0].reason
    res = probe.set_parameters("imcic_sim", {"wall.stiffness": 1e4})
    assert not res[0].successful and "read-only" in res[0].reason
    assert probe.get_parameters("imcic_sim", ["payload_mass", "wall.stiffness"]) == [6.0, 1.5e5]


def test_law_switch_mid_contact_over_ros_has_no_torque_jump(
    probe: Probe, ros_env: dict[str, str], start_process: Any
) -> None:
    states = probe.record(JointState, "/joint_states")
    start_process(exe("controller_node"), env=ros_env, name="controller")
    sim = start_process([*exe("sim_node"), "--ros-args", "-p", "duration:=7.5"], env=ros_env, name="sim")
    assert probe.spin_until(lambda: bool(states) and _key(states[-1]) >= 6_000_000_000, 120.0)
    res = probe.set_parameters("imcic_controller", {"law": "pb_ic"})
    assert res[0].successful, res[0].reason
    switched_at = _key(states[-1])
    assert probe.spin_until(lambda: sim.poll() is not None, 120.0)
    probe.spin_for(0.3)
    t = np.array([_key(m) for m in states]) * 1e-9
    effort = np.array([m.effort for m in states])
    jumps = np.max(np.abs(np.diff(effort, axis=0)), axis=1)
    t_switch = switched_at * 1e-9
    assert t_switch < 7.4
    # Against the wall the arm sticks and slips, and the torque moves from step to step on its
    # own; across the switch it moves no more than that (the offline test's criterion).
    typical = np.max(jumps[(t[1:] > 5.5) & (t[1:] < t_switch - 0.05)])
    around = np.max(jumps[(t[1:] >= t_switch - 0.05) & (t[1:] < t_switch + 0.05)])
    assert around < max(0.05, 5 * typical), f"step-to-step change {around:.4f} N·m at the switch, {typical:.4f} before"


def test_stale_and_malformed_input_never_reaches_the_law(
    probe: Probe, ros_env: dict[str, str], start_process: Any
) -> None:
    commands = probe.record(Float64MultiArray, "/effort_controller/commands")
    js_pub = probe.publisher(JointState, "/joint_states")
    w_pub = probe.publisher(WrenchStamped, "/ft_sensor/wrench")
    clock_pub = probe.publisher(Clock, "/clock")
    ctl = start_process(exe("controller_node"), env=ros_env, name="controller")
    probe.wait_for_subscribers(js_pub)
    probe.wait_for_subscribers(w_pub)
    probe.wait_for_subscribers(clock_pub)
    probe.spin_for(0.5)
    q, dq = [0.3, 1.9], [0.0, 0.0]
    clock_pub.publish(_clock(10.0))
    probe.spin_for(0.3)
    # The controller reads only the newest state (depth 1): inputs are sent one at a time.
    # Stale: 9 s older than the clock. Malformed: NaN, inf, too few values, wrong names, NaN wrench.
    for t, js, fy in [
        (1.0, _state(1.0, q, dq), 0.0),
        (10.001, _state(10.001, [math.nan, 1.9], dq), 0.0),
        (10.002, _state(10.002, q, [math.inf, 0.0]), 0.0),
        (10.003, _state(10.003, [0.3], [0.0]), 0.0),
        (10.004, _state(10.004, q, dq, names=["shoulder", "elbow"]), 0.0),
        (10.005, _state(10.005, q, dq), math.nan),
    ]:
        js_pub.publish(js)
        w_pub.publish(_wrench(t, fy))
        probe.spin_for(0.2)
    # Bytes that are not the message at all: a cut-off joint state, a wrench of noise.
    js_pub.publish(serialize_message(_state(10.0055, q, dq))[:30])
    w_pub.publish(b"\x00\x01\x00\x00" + bytes(range(7)))
    probe.spin_for(0.2)
    probe.spin_for(0.5)
    assert commands == [], "no command may come from stale or malformed input"
    # A good measurement after all that is answered, with finite torques.
    js_pub.publish(_state(10.006, q, dq))
    w_pub.publish(_wrench(10.006))
    assert probe.spin_until(lambda: len(commands) == 1, 10.0)
    assert all(math.isfinite(v) for v in commands[0].data) and len(commands[0].data) == 2
    assert ctl.poll() is None
    start_process.stop(ctl)
    log = start_process.log(ctl)
    assert "no command from a state" in log and "dropped a joint state" in log and "dropped a wrench" in log
    assert "dropped a malformed joint state" in log and "dropped a malformed wrench" in log
    assert "dropped_states=5 dropped_wrenches=2 stale=1" in log


def test_a_controller_waiting_for_the_readers_of_its_answers_takes_no_state_before_they_are_matched(
    probe: Probe, ros_env: dict[str, str], start_process: Any
) -> None:
    """`wait_for_subscribers` 3: no subscription to the states (so a simulator that waits for
    its subscribers does not start) while the answers have 2 readers; taken with the third,
    and the very first state is then answered to every reader."""
    js_pub = probe.publisher(JointState, "/joint_states")
    w_pub = probe.publisher(WrenchStamped, "/ft_sensor/wrench")
    clock_pub = probe.publisher(Clock, "/clock")
    references = probe.record(JointTrajectory, "/imcic/reference")
    sigmas = probe.record(Vector3Stamped, "/imcic/impedance_error")
    ctl = start_process([*exe("controller_node"), "--ros-args", "-p", "wait_for_subscribers:=3"], env=ros_env,
                        name="controller")
    assert probe.spin_until(lambda: "waiting for 3 reader(s)" in start_process.log(ctl), 30.0), start_process.log(ctl)
    probe.spin_for(1.0)
    assert js_pub.get_subscription_count() == 0 and w_pub.get_subscription_count() == 0
    assert probe.node.count_subscribers("/joint_states") == 0, "the controller subscribed with 2 readers of 3"
    commands = probe.record(Float64MultiArray, "/effort_controller/commands")
    probe.wait_for_subscribers(js_pub)
    probe.wait_for_subscribers(w_pub)
    probe.wait_for_subscribers(clock_pub)
    clock_pub.publish(_clock(0.0))
    probe.spin_for(0.3)
    js_pub.publish(_state(0.0, [0.3, 1.9], [0.0, 0.0]))
    w_pub.publish(_wrench(0.0))
    assert probe.spin_until(lambda: len(commands) == len(references) == len(sigmas) == 1, 10.0)
    assert [_key(m) for m in references] == [0]
    assert ctl.poll() is None


def test_duration_histogram_percentiles_match_numpy_to_the_microsecond() -> None:
    rng = np.random.default_rng(3)
    seconds = rng.gamma(4.0, 150e-6, 20_000)
    hist = DurationHistogram()
    for v in seconds:
        hist.add(float(v))
    hist.add(5.0)  # longer than the last bin: counted there, not lost
    assert hist.count == 20_001
    for p in (50, 90, 99):
        assert abs(hist.percentile(p) - np.percentile(seconds, p) * 1e6) <= 2.0


@pytest.mark.parametrize(
    "arg, reason",
    [
        ("duration:=10", "expecting type 'DOUBLE'"),
        ("rate_hz:=-5.0", "rate_hz out of range Min: 10.0"),
        ("mode:=fast", "one of lockstep, realtime"),
    ],
)
def test_a_start_up_parameter_that_cannot_be_is_refused_with_its_reason(
    arg: str, reason: str, ros_env: dict[str, str], start_process: Any
) -> None:
    sim = start_process([*exe("sim_node"), "--ros-args", "-p", arg], env=ros_env, name="sim")
    assert sim.wait(timeout=60) == 2
    log = start_process.log(sim)
    assert reason in log and "Traceback" not in log, log


def _wait_until_it_catches(proc: Any, signum: int, timeout: float) -> None:
    """Wait until process PROC has a handler of its own for SIGNUM (bit SIGNUM - 1 of SigCgt in
    /proc/PID/status). Python never catches SIGTERM by itself, and an exec resets the mask, so
    for SIGTERM this is the moment the program's own code first ran in its final process."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        assert proc.poll() is None, f"process {proc.pid} exited with {proc.returncode} before it caught {signum}"
        status = Path(f"/proc/{proc.pid}/status").read_text()
        caught = int(status.split("SigCgt:", 1)[1].split()[0], 16)
        if caught >> (signum - 1) & 1:
            return
        time.sleep(0.002)
    raise AssertionError(f"process {proc.pid} caught no signal {signum} within {timeout} s")


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
@pytest.mark.parametrize("node", ["sim_node", "controller_node"])
def test_a_node_stopped_while_it_starts_exits_quietly(
    node: str, sig: str, ros_env: dict[str, str], start_process: Any
) -> None:
    """Ctrl-C (or SIGTERM) while the node still imports rclpy and numba and builds itself (its
    first 1-2 s): exit code 0 and no traceback, as later in its run.

    The delays count from the moment the program's own code runs (its console script has taken
    SIGTERM over), not from the fork: a signal that lands while the interpreter itself starts
    (its `site` import, the ROS wheels' re-exec) is Python's, before any code of the project."""
    import signal

    for delay in (0.05, 0.3, 0.7, 1.2, 2.0):
        proc = start_process(exe(node), env=ros_env, name=f"{node}-{delay}")
        _wait_until_it_catches(proc, signal.SIGTERM, timeout=60.0)
        time.sleep(delay)
        proc.send_signal(getattr(signal, sig))
        rc = proc.wait(timeout=20)
        log = start_process.log(proc)
        assert rc == 0 and "Traceback" not in log and "KeyboardInterrupt" not in log, (delay, rc, log)


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_nodes_stopped_mid_run_exit_quietly(
    sig: str, probe: Probe, ros_env: dict[str, str], start_process: Any
) -> None:
    """Ctrl-C (or SIGTERM) on a controller that is stepping a lockstep run, then on the
    simulator: exit code 0, the stats, and no error: no callback or publish cut off by a
    shut-down context ("[FATAL] Exception in 'subscriptions' callback: ... publisher's context
    is invalid", a traceback, "Failed to publish log message to rosout")."""
    import signal

    states = probe.record(JointState, "/joint_states")
    probe.record(WrenchStamped, "/ft_sensor/wrench")  # the simulator waits for both of its readers
    ctl = start_process(exe("controller_node"), env=ros_env, name="controller")
    sim = start_process([*exe("sim_node"), "--ros-args", "-p", "duration:=0.0", "-p", "wait_for_subscribers:=2"],
                        env=ros_env, name="sim")
    assert probe.spin_until(lambda: bool(states) and stamp_ns(states[-1]) >= 500_000_000, 120.0)
    for node, stats in ((ctl, "stats states="), (sim, "stats {")):
        node.send_signal(getattr(signal, sig))
        assert node.wait(timeout=10) == 0
        log = start_process.log(node)
        assert stats in log, log
        for bad in ("FATAL", "Traceback", "Error occurred", "context is invalid"):
            assert bad not in log, log


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_composed_nodes_stopped_mid_run_take_no_step_without_a_command(
    sig: str, probe: Probe, ros_env: dict[str, str], start_process: Any, tmp_path: Path
) -> None:
    """One signal stops the simulator, the controller and the recorder of `composed_nodes` at
    once: the simulator, waiting for the command that its stopped controller will not send,
    must stop there, not step with zero torque (a last state in the bag that no law made)."""
    import signal

    states = probe.record(JointState, "/joint_states")
    probe.record(WrenchStamped, "/ft_sensor/wrench")
    params = tmp_path / "nodes.yaml"
    params.write_text(
        # command_timeout long: a stall of a loaded machine mid-run is not a zero-torque step
        # (the stop itself ends the wait at once, whatever the timeout).
        "imcic_sim:\n  ros__parameters:\n    duration: 0.0\n    wait_for_subscribers: 3\n"
        "    command_timeout: 10.0\n"
        f"imcic_recorder:\n  ros__parameters:\n    output: {tmp_path / 'bag'}\n"
    )
    nodes = start_process([*exe("composed_nodes"), "--ros-args", "--params-file", str(params)], env=ros_env,
                          name="nodes")
    assert probe.spin_until(lambda: bool(states) and stamp_ns(states[-1]) >= 500_000_000, 120.0)
    nodes.send_signal(getattr(signal, sig))
    assert nodes.wait(timeout=30) == 0
    log = start_process.log(nodes)
    stats = json.loads("{" + log.split("stats {", 1)[1].split("\n", 1)[0])
    assert stats["steps"] > 400 and stats["zero_torque_steps"] == 0, stats
    assert "Traceback" not in log and "stepping with zero torque" not in log, log


def test_fast_log_says_what_rclpy_logger_says(ros_env: dict[str, str], tmp_path: Path) -> None:
    """The nodes' FastLog: the same console line as the rclpy logger (severity, logger name,
    message), the same severity threshold (no DEBUG at the default INFO level)."""
    import subprocess
    import sys

    script = tmp_path / "log.py"
    script.write_text(
        "import rclpy\n"
        "from imcic_ros.nodes.log import FastLog\n"
        "rclpy.init()\n"
        "node = rclpy.create_node('logcheck')\n"
        "node.get_logger().warning('through rclpy')\n"
        "log = FastLog(node.get_logger())\n"
        "log.warning('through rcutils')\n"
        "log.info('an info')\n"
        "log.error('an error')\n"
        "log.debug('a debug')\n"
        "node.destroy_node()\n"
        "rclpy.shutdown()\n"
    )
    proc = subprocess.run([sys.executable, str(script)], env=ros_env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.startswith("[")]
    shape = [(line.split("]")[0], line.split("] ", 2)[2]) for line in lines]
    assert shape == [
        ("[WARN", "[logcheck]: through rclpy"),
        ("[WARN", "[logcheck]: through rcutils"),
        ("[INFO", "[logcheck]: an info"),
        ("[ERROR", "[logcheck]: an error"),
    ], proc.stderr
