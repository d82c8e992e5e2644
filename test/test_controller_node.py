"""The controller node beside an arm's driver, through processes: the test's probe publishes
/joint_states and /ft_sensor/wrench as joint_state_broadcaster and an F/T driver do (wall-clock
stamps, names of its own, a wrench on its own clock) and reads what the controller commands."""

from __future__ import annotations

import math
import signal
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, WrenchStamped
from ros_probe import Probe, exe
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from imcic_ros.core.arm import ArmModel
from imcic_ros.core.parameters import CONTROLLER_NODE, defaults

pytestmark = pytest.mark.ros

CTL = defaults(CONTROLLER_NODE)
MODEL = ArmModel(tuple(CTL["model.link_lengths"]), tuple(CTL["model.link_masses"]), 0.0, 0.0)
FIRST_KNOT = (CTL["trajectory.x"][0], CTL["trajectory.y"][0])
#: Beside a driver: wall time, the newest wrench, a measured effort.
DRIVER_ARGS = ["-p", "use_sim_time:=false", "-p", "wrench.pairing:=latest", "-p", "effort_feedback:=measured"]


class Driver:
    """A stand-in for joint_state_broadcaster and an F/T broadcaster: the arm at rest at
    `x` (m), a force `force` (N) on the tip, at `rate_hz`, stamped with the wall clock."""

    def __init__(self, probe: Probe, x: tuple[float, float] = FIRST_KNOT, rate_hz: float = 500.0,
                 names: tuple[str, str] = ("joint1", "joint2"), namespace: str = "") -> None:
        self.probe = probe
        self.q = [float(v) for v in MODEL.inverse_kinematics(np.array(x))]
        self.names = list(names)
        self.force = (0.0, 0.0)
        self.wrench_offset_ns = 0
        self.running = True
        self.published = 0
        self.last_wall = 0.0
        self.times: list[float] = []  # monotonic time of every state published
        self.states = probe.publisher(JointState, f"{namespace}/joint_states")
        self.wrenches = probe.publisher(WrenchStamped, f"{namespace}/ft_sensor/wrench")
        self.timer = probe.node.create_timer(1.0 / rate_hz, self.publish)

    def publish(self, now: int | None = None) -> None:
        """One state and one wrench, stamped `now` (ns, default: the wall clock)."""
        if not self.running:
            return
        now = time.time_ns() if now is None else now
        js = JointState()
        js.header.stamp.sec, js.header.stamp.nanosec = divmod(now, 1_000_000_000)
        order = [0, 1] if self.names[0] in ("joint1", "shoulder") else [1, 0]
        js.name = self.names
        js.position = [self.q[i] for i in order]
        js.velocity = [0.0, 0.0]
        js.effort = [0.0, 0.0]
        w = WrenchStamped()
        w.header.stamp.sec, w.header.stamp.nanosec = divmod(now + self.wrench_offset_ns, 1_000_000_000)
        w.header.frame_id = "base_link"
        w.wrench.force.x, w.wrench.force.y = self.force
        self.wrenches.publish(w)
        self.states.publish(js)
        self.published += 1
        self.last_wall = time.monotonic()
        self.times.append(self.last_wall)

    def stop(self) -> None:
        self.running = False


def _commands(probe: Probe, topic: str = "/effort_controller/commands",
              labels: dict[str, tuple[float, ...]] | None = None) -> list[tuple[float, tuple[float, ...]]]:
    """(arrival on the monotonic clock, data) of every command; `labels` gets the data by the
    stamp of the state each command answers (the label's last word)."""
    store: list[tuple[float, tuple[float, ...]]] = []

    def take(m: Float64MultiArray) -> None:
        store.append((time.monotonic(), tuple(m.data)))
        if labels is not None and m.layout.dim:
            labels[m.layout.dim[0].label.rsplit(" ", 1)[-1]] = tuple(m.data)

    probe.node.create_subscription(Float64MultiArray, topic, take, 1000)
    return store


def _controller(start_process: Any, ros_env: dict[str, str], *args: str, name: str = "controller") -> Any:
    return start_process([*exe("controller_node"), "--ros-args", *args], env=ros_env, name=name)


@pytest.mark.parametrize(
    "args, expected",
    [([], True), (["-p", "use_sim_time:=false"], False), (["--params-file", "FILE"], False)],
    ids=["default", "command_line", "parameter_file"],
)
def test_use_sim_time_is_true_by_default_and_honoured_from_the_command_line_and_a_parameter_file(
    args: list[str], expected: bool, probe: Probe, ros_env: dict[str, str], start_process: Any, tmp_path: Path
) -> None:
    params = tmp_path / "wall.yaml"
    params.write_text("imcic_controller:\n  ros__parameters:\n    use_sim_time: false\n")
    _controller(start_process, ros_env, *[str(params) if a == "FILE" else a for a in args])
    assert probe.spin_until(lambda: probe.node.count_publishers("/effort_controller/commands") > 0, 60.0)
    assert probe.get_parameters(CONTROLLER_NODE, ["use_sim_time"]) == [expected]


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_a_stopped_controller_leaves_zero_torque_as_the_last_command(
    sig: str, probe: Probe, ros_env: dict[str, str], start_process: Any
) -> None:
    """A forward command controller holds the last command it got: that must be [0, 0]."""
    commands = _commands(probe)
    driver = Driver(probe)
    driver.force = (0.0, 8.0)  # the impedance yields to it: a torque that is not zero
    ctl = _controller(start_process, ros_env, *DRIVER_ARGS, "-p", "reference.source:=hold")
    assert probe.spin_until(lambda: len(commands) > 200, 60.0), start_process.log(ctl)
    assert any(abs(v) > 0.1 for v in commands[-1][1]), commands[-1]
    ctl.send_signal(getattr(signal, sig))
    assert probe.spin_until(lambda: ctl.poll() is not None, 20.0)
    probe.spin_for(0.3)
    driver.stop()
    assert ctl.returncode == 0, start_process.log(ctl)
    assert commands[-1][1] == (0.0, 0.0), commands[-5:]
    assert "commanded zero torque" in start_process.log(ctl)


@pytest.mark.serial
def test_states_that_stop_give_zero_torque_within_state_timeout_and_silence_until_they_return(
    probe: Probe, ros_env: dict[str, str], start_process: Any
) -> None:
    commands = _commands(probe)
    driver = Driver(probe)
    driver.force = (0.0, 8.0)
    timeout = 0.05
    ctl = _controller(start_process, ros_env, *DRIVER_ARGS, "-p", "reference.source:=hold",
                      "-p", f"state_timeout:={timeout}")
    delays = []
    for _ in range(3):
        driver.running = True
        assert probe.spin_until(lambda: len(commands) > 100 and commands[-1][1] != (0.0, 0.0), 60.0)
        driver.stop()
        stopped_at, n = driver.last_wall, len(commands)
        assert probe.spin_until(lambda: commands[-1][1] == (0.0, 0.0), 5.0), commands[-3:]
        zero_at = next(t for t, c in commands[n - 1:] if c == (0.0, 0.0))
        delays.append(zero_at - stopped_at)
        probe.spin_for(0.3)
        assert commands[-1][1] == (0.0, 0.0)  # silent after its zero command
        silent = len(commands)
        probe.spin_for(0.2)
        assert len(commands) == silent, "commands while no state comes"
        commands.clear()
    assert max(delays) <= timeout + 0.02, delays
    assert "no state for" in (log := start_process.log(ctl)) and "zero torque until paired inputs return" in log, log


@pytest.mark.parametrize("pairing", ["latest", "stamp"])
def test_a_wrench_on_its_own_clock_is_paired_by_latest_and_stamp_pairing_says_why_it_commands_nothing(
    pairing: str, probe: Probe, ros_env: dict[str, str], start_process: Any
) -> None:
    commands = _commands(probe)
    driver = Driver(probe)
    driver.wrench_offset_ns = 300_000  # 0.3 ms
    ctl = _controller(start_process, ros_env, "-p", "use_sim_time:=false", "-p", f"wrench.pairing:={pairing}",
                      "-p", "effort_feedback:=measured", "-p", "reference.source:=hold")
    assert probe.spin_until(lambda: len(commands) > 1000 or (pairing == "stamp" and driver.published > 2000), 60.0)
    probe.spin_for(0.2)
    if pairing == "latest":
        # Every state that reached the controller found its wrench (within 1 %): the states
        # themselves are read newest-first (a controller that falls behind skips to the newest).
        start_process.stop(ctl)
        stats = dict(kv.split("=") for kv in start_process.log(ctl).split("stats ", 1)[1].split()[:3])
        assert int(stats["steps"]) >= 0.99 * int(stats["states"]) and int(stats["steps"]) > 1000, stats
    else:
        assert commands == []
        log = start_process.log(ctl)
        assert "no wrench has the stamp of a state" in log and "wrench.pairing:=latest" in log, log


def test_joint_names_in_another_order_give_the_same_commands(
    probe: Probe, ros_env: dict[str, str], start_process: Any
) -> None:
    """Two controllers, one reading joint1/joint2, one shoulder/elbow listed elbow first, fed
    the same states: the same commands."""
    by_a: dict[str, tuple[float, ...]] = {}
    by_b: dict[str, tuple[float, ...]] = {}
    a = _commands(probe, "/a/effort_controller/commands", by_a)
    b = _commands(probe, "/b/effort_controller/commands", by_b)
    da = Driver(probe, x=(0.25, 0.30), namespace="/a")
    db = Driver(probe, x=(0.25, 0.30), names=("elbow", "shoulder"), namespace="/b")
    for d in (da, db):
        d.force = (3.0, -2.0)
        d.timer.cancel()
    # DB-IC: its torque is a function of the state alone, whichever state each controller took first.
    common = [*DRIVER_ARGS, "-p", "reference.source:=hold", "-p", "state_timeout:=5.0", "-p", "law:=db_ic"]
    _controller(start_process, ros_env, "-r", "__ns:=/a", *common, name="a")
    _controller(start_process, ros_env, "-r", "__ns:=/b", *common, "-p", "joints:=[shoulder, elbow]", name="b")

    def both() -> None:
        now = time.time_ns()
        for d in (da, db):
            d.publish(now)

    for d in (da, db):  # both controllers take the same first state
        probe.wait_for_subscribers(d.states, timeout=60.0)
        probe.wait_for_subscribers(d.wrenches, timeout=60.0)
    timer = probe.node.create_timer(0.002, both)
    assert probe.spin_until(lambda: len(a) > 300 and len(b) > 300, 60.0)
    timer.cancel()
    probe.spin_for(0.3)
    both_answered = sorted(set(by_a) & set(by_b))
    assert len(both_answered) > 250
    np.testing.assert_allclose([by_a[k] for k in both_answered], [by_b[k] for k in both_answered], rtol=1e-12)
    assert any(abs(v) > 0.01 for k in both_answered for v in by_a[k])


def test_diagnostics_say_ok_while_controlling_and_error_when_states_are_lost(
    probe: Probe, ros_env: dict[str, str], start_process: Any
) -> None:
    diags = probe.record(DiagnosticArray, "/diagnostics")
    driver = Driver(probe)
    _controller(start_process, ros_env, *DRIVER_ARGS, "-p", "reference.source:=hold")

    def status(level: bytes) -> bool:
        return any(s.level == level and s.name.startswith("imcic_controller") for m in diags for s in m.status)

    assert probe.spin_until(lambda: status(b"\x00") and len(diags) >= 2, 60.0), diags
    values = {kv.key: kv.value for kv in diags[-1].status[0].values}
    assert int(values["steps"]) > 0 and float(values["paired_share"]) > 0.99, values
    driver.stop()
    assert probe.spin_until(lambda: status(b"\x02"), 10.0)


def test_bad_targets_and_a_tare_in_contact_are_refused_with_the_reason_and_change_nothing(
    probe: Probe, ros_env: dict[str, str], start_process: Any
) -> None:
    refs = probe.record(JointTrajectory, "/imcic/reference")
    driver = Driver(probe)
    driver.force = (0.0, 40.0)  # pressing on something: in contact
    # The stand-in's arm never moves, so the law winds up to effort_limit against the 40 N and
    # the guard would stop it after safety.max_saturated_time: off here, where refusals are tested.
    ctl = _controller(start_process, ros_env, *DRIVER_ARGS, "-p", "reference.source:=target",
                      "-p", "safety.max_saturated_time:=0.0")
    assert probe.spin_until(lambda: len(refs) > 50, 60.0)
    held = tuple(refs[-1].points[0].positions)
    target = probe.publisher(PointStamped, "/imcic_controller/target")
    probe.wait_for_subscribers(target)
    for x, y, frame in ((0.9, 0.0, "base_link"), (math.nan, 0.2, "base_link"), (0.3, 0.3, "tool0")):
        msg = PointStamped()
        msg.header.frame_id = frame
        msg.point.x, msg.point.y = x, y
        target.publish(msg)
    probe.spin_for(0.5)
    log = start_process.log(ctl)
    assert "out of reach" in log and "not a finite point" in log and "its frame is 'tool0'" in log, log
    n = len(refs)
    probe.spin_for(0.3)
    assert all(tuple(r.points[0].positions) == held for r in refs[n:]), "a refused target moved the reference"
    answer = probe.call(Trigger, "/imcic_controller/tare", Trigger.Request())
    assert not answer.success and "in contact" in answer.message, answer
    assert list(probe.get_parameters(CONTROLLER_NODE, ["ft.offset"])[0]) == [0.0, 0.0]
    # Refused parameters: an unknown frame, a reference source that is none.
    for name, value, reason in (("wrench.frame", "sensor", "one of base, tool"),
                                ("reference.source", "joystick", "one of task, hold, target")):
        result = probe.set_parameters(CONTROLLER_NODE, {name: value})[0]
        assert not result.successful and reason in result.reason, result
    # A tare at rest in free space takes the sensor's bias.
    driver.force = (1.5, -4.0)
    probe.spin_for(1.0)
    answer = probe.call(Trigger, "/imcic_controller/tare", Trigger.Request())
    assert answer.success, answer
    np.testing.assert_allclose(probe.get_parameters(CONTROLLER_NODE, ["ft.offset"])[0], (1.5, -4.0), atol=1e-9)


def test_the_standard_qos_overrides_set_the_subscriptions_and_the_command_publisher(
    probe: Probe, ros_env: dict[str, str], start_process: Any
) -> None:
    """rclpy's `qos_overrides./TOPIC.subscription|publisher.POLICY` parameters, as a driver's
    configuration sets them (a best-effort joint_state_broadcaster, say)."""
    from rclpy.qos import ReliabilityPolicy

    _controller(start_process, ros_env, "-p", "qos_overrides./joint_states.subscription.reliability:=best_effort",
                "-p", "qos_overrides./effort_controller/commands.publisher.depth:=3")

    def subs() -> list[Any]:
        found = probe.node.get_subscriptions_info_by_topic("/joint_states")
        return [i for i in found if i.node_name == CONTROLLER_NODE]

    assert probe.spin_until(lambda: bool(subs()), 60.0)
    assert subs()[0].qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
    # A history depth is the writer's own (discovery does not carry it): its parameter says it.
    depth = probe.get_parameters(CONTROLLER_NODE, ["qos_overrides./effort_controller/commands.publisher.depth"])
    assert depth == [3]
