"""The controller's safety beside the simulator standing in for an arm's driver (config/driver.yaml:
wall clock, joints shoulder and elbow, a measured effort, the realistic sensors), as real
processes: the defaults hold with no parameter file, the watchdog zeroes the torque when the
wrench stops pairing and the law starts again when it returns, the guard stops a law that
runs away, and a second publisher on the command topic is an ERROR on /diagnostics.

Each test prints its figures (`pytest -s`): the largest torque and the drift, the watchdog's
delays, the guard's trip time."""

from __future__ import annotations

import re
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from ros_probe import Probe, exe, stamp_ns
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from imcic_ros.core.arm import ArmModel
from imcic_ros.core.parameters import CONTROLLER_NODE, defaults

pytestmark = [pytest.mark.ros, pytest.mark.serial]  # a 1 kHz wall-clock loop

DRIVER = Path(__file__).resolve().parents[1] / "config" / "driver.yaml"
SIM = yaml.safe_load(DRIVER.read_text())["imcic_sim"]["ros__parameters"]
ARM = ArmModel(tuple(SIM["arm.link_lengths"]), tuple(SIM["arm.link_masses"]))
NAMES = ("shoulder", "elbow")
TIMEOUT = defaults(CONTROLLER_NODE)["state_timeout"]
#: The README's line beside a driver: no parameter file, only what the driver decides.
README_LINE = ["-p", "use_sim_time:=false", "-p", "joints:=[shoulder, elbow]", "-p", "wrench.pairing:=latest",
               "-p", "effort_feedback:=measured"]


class Commands:
    """Every command the probe hears: (arrival s on the monotonic clock, answered stamp ns, τ)."""

    def __init__(self, probe: Probe) -> None:
        self.got: list[tuple[float, int, tuple[float, ...]]] = []
        self.sub = probe.node.create_subscription(Float64MultiArray, "/effort_controller/commands", self._take, 100_000)

    def _take(self, m: Float64MultiArray) -> None:
        sec, _, nsec = m.layout.dim[0].label.rsplit(" ", 1)[-1].partition(".")
        self.got.append((time.monotonic(), int(sec) * 1_000_000_000 + int(nsec), tuple(m.data)))

    def since(self, t: float) -> list[tuple[float, int, tuple[float, ...]]]:
        return [c for c in self.got if c[0] >= t]


def _start(start_process: Any, ros_env: dict[str, str], probe: Probe, *ctl: str) -> tuple[Commands, Any]:
    """The controller with `ctl` arguments, then the driver once the probe hears the commands;
    (the commands, the controller's process)."""
    commands = Commands(probe)
    proc = start_process([*exe("controller_node"), "--ros-args", *ctl, "-p", "wait_for_subscribers:=2"],
                         env=ros_env, name="controller")
    assert probe.spin_until(lambda: commands.sub.get_publisher_count() >= 1, 60.0), "no controller"
    start_process([*exe("sim_node"), "--ros-args", "--params-file", str(DRIVER)], env=ros_env, name="sim")
    assert probe.spin_until(lambda: len(commands.got) > 500, 60.0), "no commands"
    return commands, proc


def _tip(msg: JointState) -> np.ndarray:
    i, j = msg.name.index(NAMES[0]), msg.name.index(NAMES[1])
    return np.asarray(ARM.forward_kinematics(np.array([msg.position[i], msg.position[j]])))


def _figures(values: list[float]) -> str:
    return f"min {min(values):.1f} / median {statistics.median(values):.1f} / max {max(values):.1f}"


def test_with_no_parameter_file_the_controller_holds_and_the_watchdog_zeroes_a_lost_wrench(
    probe: Probe, ros_env: dict[str, str], start_process: Any
) -> None:
    states = probe.record(JointState, "/joint_states")
    commands, controller = _start(start_process, ros_env, probe, *README_LINE, "-p", "reference.source:=hold")
    # The probe's own reader of the states is discovered apart from the controller's.
    assert probe.spin_until(lambda: len(states) > 100, 30.0), "the probe hears no /joint_states"
    answer = probe.call(Trigger, "/imcic_controller/tare", Trigger.Request())
    assert answer.success, answer.message
    held_from = time.monotonic()
    hold = _tip(states[-1])
    probe.spin_for(10.0)
    during = commands.since(held_from)
    largest = max(abs(v) for _, _, tau in during for v in tau)
    drift = max(float(np.hypot(*(_tip(m) - hold))) for m in states[-9000:])
    print(f"\nhold 10 s with the defaults: largest command {largest:.2f} N*m, drift {1e3 * drift:.2f} mm")
    assert largest < 30.0 and drift < 0.005

    # The wrench stops pairing: its stamps 1 s behind (a stalled F/T driver's last samples).
    for _ in range(10):
        broke = time.monotonic()
        assert probe.set_parameters("imcic_sim", {"sensors.wrench_stamp_offset": -1.0})[0].successful
        assert probe.spin_until(lambda t=broke: any(tau == (0.0, 0.0) for _, _, tau in commands.since(t)), 5.0)
        zero = next(c for c in commands.since(broke) if c[2] == (0.0, 0.0))
        probe.spin_for(0.2)
        assert all(tau == (0.0, 0.0) for _, _, tau in commands.since(zero[0])), "torque while the wrench is stale"
        back = time.monotonic()
        assert probe.set_parameters("imcic_sim", {"sensors.wrench_stamp_offset": 0.0})[0].successful
        assert probe.spin_until(lambda t=back: any(tau != (0.0, 0.0) for _, _, tau in commands.since(t)), 5.0)
        resumed = [tau for _, _, tau in commands.since(back) if tau != (0.0, 0.0)]
        probe.spin_for(0.2)
        # Bumpless from zero: the first torque within one period's rate limit of zero.
        assert max(abs(v) for v in resumed[0]) <= defaults(CONTROLLER_NODE)["effort_rate_limit"] * 1e-3 * 1.001
    # The controller's own account of each stop: the time since its last command, its cause.
    log = start_process.log(controller)
    stops = re.findall(r"no command for ([0-9.]+) s \(state_timeout [0-9.]+ s\): states unpaired", log)
    delays = [1e3 * float(v) for v in stops]
    assert len(delays) == 10, log[-3000:]
    print(f"watchdog: zero torque {_figures(delays)} ms after the last command (state_timeout {1e3 * TIMEOUT:g} ms)")
    assert 1e3 * TIMEOUT <= min(delays) and max(delays) <= 1e3 * TIMEOUT + 20.0  # the log's 3 decimals

    # A second publisher on the command topic: an ERROR that names its node.
    rogue = probe.node.create_publisher(Float64MultiArray, "/effort_controller/commands", 10)
    diagnostics = probe.record(DiagnosticArray, "/diagnostics")
    me = probe.node.get_name()

    def named() -> bool:
        return any(s.level == DiagnosticStatus.ERROR and me in s.message for m in diagnostics for s in m.status)

    assert probe.spin_until(named, 10.0), [s.message for m in diagnostics for s in m.status]
    probe.node.destroy_publisher(rogue)


def test_a_law_that_runs_away_is_stopped_by_the_guard(
    probe: Probe, ros_env: dict[str, str], start_process: Any
) -> None:
    # The published estimate without its delay beside one period of it: it diverges (the
    # realistic profile's own result). The guard stops it.
    diagnostics = probe.record(DiagnosticArray, "/diagnostics")
    paper = ["-p", "tde.estimator:=paper", "-p", "tde.delay_steps:=0", "-p", "tde.velocity_model:=sampled",
             "-p", "tde.mbar:=[2.485, 2.485]"]
    commands, _ = _start(start_process, ros_env, probe, *README_LINE, *paper, "-p", "reference.source:=hold")

    def error() -> DiagnosticStatus | None:  # the guard's (an ERROR before the driver's states is another)
        return next((s for m in diagnostics for s in m.status
                     if s.level == DiagnosticStatus.ERROR and s.message.startswith("stopped by")), None)

    assert probe.spin_until(lambda: error() is not None, 30.0), "the guard never tripped"
    status = error()
    assert status is not None and "stopped by safety." in status.message, status.message
    values = {kv.key: kv.value for kv in status.values}
    assert values["active"] == "False" and float(values["breach_value"]) > float(values["breach_threshold"])
    # The command answering the breach's own state is zero: the first zero after the last
    # torque comes one period after it, and every command after it is zero.
    last = max(i for i, c in enumerate(commands.got) if c[2] != (0.0, 0.0))
    stop = commands.got[last + 1][0]
    trip_ms = 1e3 * (stop - commands.got[last][0])
    print(f"\nguard: {status.message}; zero {trip_ms:.1f} ms after the last torque, "
          f"largest torque before {max(abs(v) for c in commands.got[: last + 1] for v in c[2]):.1f} N*m")
    assert trip_ms <= 20.0
    probe.spin_for(1.0)
    assert all(tau == (0.0, 0.0) for _, _, tau in commands.since(stop)), "torque after the stop"


def test_parameter_changes_in_contact_leave_the_reference_where_it_is(
    probe: Probe, ros_env: dict[str, str], start_process: Any
) -> None:
    # The task beside the driver: an approach from 0.2 m away, then the knots, pushing on the
    # wall from 6 s of task time. Mid-slide, `ros2 param set` of reference.max_speed,
    # reference.approach_time and one knot (what the parameter services get from the CLI): x_d
    # goes on its course, and every command stays within the rate limit of the one before.
    references = probe.record(JointTrajectory, "/imcic/reference")
    truth = probe.record(JointState, "/imcic/ground_truth")  # effort: the true F_e [x, y]
    commands, _ = _start(start_process, ros_env, probe, *README_LINE)

    def task_time() -> float:
        p = references[-1].points[0].time_from_start if references else None
        return -1.0 if p is None else p.sec + p.nanosec * 1e-9

    assert probe.spin_until(lambda: task_time() > 8.0, 60.0), task_time()
    knots = list(defaults(CONTROLLER_NODE)["trajectory.x"])
    knots[-1] = -0.05
    figures = []
    for change in ({"reference.max_speed": 0.3}, {"reference.approach_time": 1.0}, {"trajectory.x": knots}):
        before = len(references)
        assert probe.set_parameters("imcic_controller", change)[0].successful
        # 0.6 s: on a loaded machine a third of the driver's periods fall outside 0.5-2 ms.
        probe.spin_for(0.6)
        # How far x_d moves off its own course at the change: the change of its velocity between
        # two consecutive periods, times a period (the driver's stamps are its wall clock, about
        # 1 ms apart; where the probe missed a reference the pair is skipped).
        window = references[before - 50:]
        t = 1e-9 * np.array([stamp_ns(r) for r in window])
        xd = np.array([[r.points[0].positions[0], r.points[0].positions[1]] for r in window])
        dt = np.diff(t)
        v = np.diff(xd, axis=0) / np.maximum(dt, 1e-6)[:, None]
        near = (dt[:-1] > 0.5e-3) & (dt[:-1] < 2e-3) & (dt[1:] > 0.5e-3) & (dt[1:] < 2e-3)
        assert near.sum() > 100, "the probe missed most references"
        steps = np.hypot(*(np.diff(v, axis=0)[near] * 1e-3).T)
        # The true contact force (before the F/T sensor's noise and quantisation) over the 100 ms
        # after the change against the 50 ms before it.
        t_change = stamp_ns(references[before])
        tw = np.array([stamp_ns(w) for w in truth])
        fy = np.array([w.effort[1] for w in truth])
        f0 = float(fy[(tw < t_change) & (tw >= t_change - 50_000_000)].mean())
        after = fy[(tw >= t_change) & (tw < t_change + 100_000_000)]
        rel = float(np.abs(after - f0).max() / f0)
        # The realtime run's own fluctuation: the same figure over the 100 ms before, from the
        # 50 ms before those (the stick-slip of the slide and a loop on a shared machine move
        # the true force by 5-10 % without any change).
        c0 = float(fy[(tw < t_change - 100_000_000) & (tw >= t_change - 150_000_000)].mean())
        own = float(np.abs(fy[(tw >= t_change - 100_000_000) & (tw < t_change)] - c0).max() / c0)
        figures.append((next(iter(change)), 1e3 * float(steps.max()), rel, own))
        assert steps.max() < 1e-4, (change, steps.max())
        # The force is reported, not bounded, here: the realtime run's own fluctuation is as large
        # as the bound; test_safety.py bounds it (5 %) on the same task in-process, step for step.
        assert f0 > 5.0 and after.size > 50, "not in contact, or no state heard"
    print("\n" + "; ".join(f"{name}: x_d off its course by {mm:.5f} mm at most, force within {100 * rel:.1f} % "
                           f"(the 100 ms before: {100 * own:.1f} %)" for name, mm, rel, own in figures))
    # Every command within effort_rate_limit of the one before, over the time between the states
    # they answer (a command the probe missed makes that time longer, the bound with it).
    largest = max(abs(v) for _, _, tau in commands.got for v in tau)
    stamps = np.array([c[1] for c in commands.got], dtype=np.int64)  # ns: a float of 1.8e18 ns is 256 ns coarse
    taus = np.array([c[2] for c in commands.got])
    dt = np.diff(stamps) * 1e-9
    # A stop (the watchdog's zero after a pause of the machine) goes to zero at once, by design.
    keep = (dt > 0.0) & ~np.all(taus[1:] == 0.0, axis=1)
    step = np.abs(np.diff(taus, axis=0)).max(axis=1)[keep]
    rate = defaults(CONTROLLER_NODE)["effort_rate_limit"]
    print(f"largest command {largest:.2f} N*m; largest step {step.max():.3f} N*m, "
          f"{100 * float((step / (rate * dt[keep])).max()):.0f} % of the rate limit over its period")
    over = np.flatnonzero(step > rate * dt[keep] * 1.001 + 1e-9)
    pairs = np.flatnonzero(keep)[over]
    assert over.size == 0, [(commands.got[i][1:], commands.got[i + 1][1:]) for i in pairs[:5]]
