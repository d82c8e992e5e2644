"""Whole runs of the controller beside the simulator standing in for an arm's driver: the
approach from where the arm is, on the wall clock, and a biased F/T sensor that `~/tare`
corrects, through processes and, for the figures, through the recorded bag's analysis."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from ros_probe import Probe, exe, stamp_ns
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from imcic_ros.analysis import analyze, contact_threshold_from, task_windows_from
from imcic_ros.core.arm import ArmModel
from imcic_ros.core.moves import rest_to_rest_time
from imcic_ros.core.parameters import CONTROLLER_NODE, SIM_NODE, defaults
from imcic_ros.sim.simulation import simulate

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[1]
DRIVER = ROOT / "config" / "driver.yaml"
PROFILE = yaml.safe_load(DRIVER.read_text())
SIM = defaults(SIM_NODE)
CTL = defaults(CONTROLLER_NODE)
ARM = ArmModel(tuple(SIM["arm.link_lengths"]), tuple(SIM["arm.link_masses"]), 0.0, 0.0)
FIRST_KNOT = np.array([CTL["trajectory.x"][0], CTL["trajectory.y"][0]])


def _tip(msg: JointState, names: tuple[str, str]) -> np.ndarray:
    i, j = msg.name.index(names[0]), msg.name.index(names[1])
    return np.asarray(ARM.forward_kinematics(np.array([msg.position[i], msg.position[j]])))


@pytest.mark.serial  # a 1 kHz wall-clock loop
def test_started_away_from_the_first_knot_the_arm_is_brought_to_it_gently_then_runs_the_task(
    probe: Probe, ros_env: dict[str, str], start_process: Any
) -> None:
    ctl_params = PROFILE["imcic_controller"]["ros__parameters"]
    names = tuple(ctl_params["joints"])
    start = np.asarray(PROFILE["imcic_sim"]["ros__parameters"]["initial_position"])
    assert np.hypot(*(start - FIRST_KNOT)) == pytest.approx(0.2, abs=1e-9), "the profile starts 0.2 m away"
    # reference.approach_time, or longer where reference.max_speed asks (0.2 m at 0.1 m/s: 3.75 s).
    approach = rest_to_rest_time(0.2, float(ctl_params.get("reference.approach_time", CTL["reference.approach_time"])),
                                 float(ctl_params.get("reference.max_speed", CTL["reference.max_speed"])))
    states = probe.record(JointState, "/joint_states")
    commands: list[tuple[int, tuple[float, ...]]] = []

    def take(m: Float64MultiArray) -> None:
        sec, _, nsec = m.layout.dim[0].label.rsplit(" ", 1)[-1].partition(".")
        commands.append((int(sec) * 1_000_000_000 + int(nsec), tuple(m.data)))

    sub = probe.node.create_subscription(Float64MultiArray, "/effort_controller/commands", take, 100_000)
    # The first command the probe gets must be the controller's first. Discovery matches each
    # side on its own, and a reader drops what comes before it knows the writer: the controller
    # takes no state until both readers of its commands (the simulator's and the probe's) are
    # matched on its side, and the states come only once the probe knows the controller.
    ctl_args = ["--ros-args", "--params-file", str(DRIVER), "-p", "wait_for_subscribers:=2"]
    start_process([*exe("controller_node"), *ctl_args], env=ros_env, name="controller")
    assert probe.spin_until(lambda: sub.get_publisher_count() >= 1, 60.0), "the controller's commands never appeared"
    start_process([*exe("sim_node"), "--ros-args", "--params-file", str(DRIVER)], env=ros_env, name="sim")
    assert probe.spin_until(lambda: bool(commands) and commands[-1][0] - commands[0][0] > (approach + 2.5) * 1e9, 120.0)
    t0 = commands[0][0]
    first = commands[0][1]
    during = [c for t, c in commands if t - t0 <= approach * 1e9]
    assert max(abs(v) for v in first) < 1.0, first
    assert max(abs(v) for c in during for v in c) <= 30.0, max(abs(v) for c in during for v in c)
    by_stamp = {stamp_ns(m): m for m in states}
    arrived = [t for t in sorted(by_stamp) if t - t0 >= (approach + 0.5) * 1e9]
    assert arrived, "no state after the approach"
    tip = _tip(by_stamp[arrived[0]], names)  # type: ignore[arg-type]
    assert np.hypot(*(tip - FIRST_KNOT)) < 0.005, tip
    later = _tip(states[-1], names)  # type: ignore[arg-type]
    assert np.hypot(*(later - FIRST_KNOT)) > 0.005, "the task did not follow the approach"


def _analyze(bag: Path) -> list[dict[str, Any]]:
    out = subprocess.run([str(Path(sys.prefix) / "bin" / "imcic"), "analyze", str(bag), "--json"],
                         capture_output=True, text=True, timeout=300, check=False)
    assert out.returncode == 0, out.stderr
    return list(json.loads(out.stdout)["runs"])


def _biased_run(probe: Probe, ros_env: dict[str, str], start_process: Any, tmp_path: Path, bias: float) -> Any:
    """Lockstep: hold at the first knot with a bias of `bias` N along y on the F/T sensor, tare,
    then the task. Returns (drift before, drift after the tare (m), offset, the task's report)."""
    # The newest state only: a probe that took in all 2,000 a second would slow the run down.
    states: list[JointState] = []

    def newest(m: JointState) -> None:
        states[:] = [m]

    sub = probe.node.create_subscription(JointState, "/joint_states", newest, 1)
    bag = tmp_path / f"bias{bias:g}"
    params = tmp_path / f"bias{bias:g}.yaml"
    params.write_text(yaml.safe_dump({
        "imcic_sim": {"ros__parameters": {
            "duration": 0.0, "wait_for_subscribers": 2, "sensors.force_bias": [0.0, bias],
        }},
        "imcic_controller": {"ros__parameters": {"reference.source": "hold", "wait_for_subscribers": 4}},
        "imcic_recorder": {"ros__parameters": {"output": str(bag)}},
    }))
    args = ["--ros-args", "--params-file", str(params)]
    rec = start_process([*exe("recorder_node"), *args], env=ros_env, name=f"recorder{bias:g}")
    ctl = start_process([*exe("controller_node"), *args], env=ros_env, name=f"controller{bias:g}")
    sim = start_process([*exe("sim_node"), *args], env=ros_env, name=f"sim{bias:g}")

    def sim_time() -> float:
        return stamp_ns(states[-1]) * 1e-9 if states else 0.0

    def drift() -> float:
        return float(np.hypot(*(_tip(states[-1], ("joint1", "joint2")) - FIRST_KNOT)))

    assert probe.spin_until(lambda: sim_time() > 8.0, 180.0)  # 3.6 time constants Bd/Kd
    before = drift()
    answer = probe.call(Trigger, "/imcic_controller/tare", Trigger.Request())
    assert answer.success, answer
    offset = probe.get_parameters(CONTROLLER_NODE, ["ft.offset"])[0]
    tared = sim_time()
    assert probe.spin_until(lambda: sim_time() > tared + 8.0, 180.0)
    after = drift()
    assert probe.set_parameters(CONTROLLER_NODE, {"reference.source": "task"})[0].successful
    switched = sim_time()
    assert probe.spin_until(lambda: sim_time() > switched + CTL["trajectory.times"][-1] + 1.0, 300.0)
    for proc in (ctl, sim, rec):
        start_process.stop(proc)
    probe.node.destroy_subscription(sub)
    task = _analyze(bag)[-1]
    return before, after, list(offset), task


def _in_process_task() -> dict[str, Any]:
    """The task with no bias, from rest at its first knot, in process: the nodes in lockstep are
    this run bit for bit (test_nodes.py), so it is the node run without a bias, for less time."""
    run = simulate({}, {}, duration=CTL["trajectory.times"][-1] + 1.0)
    imp = run.controller.settings.law_config.impedance
    windows = task_windows_from(run.controller.values, run.sim_values)
    report = analyze(run.samples, imp, contact_threshold=contact_threshold_from(run.sim_values), windows=windows)
    return dict(report.to_json())


@pytest.mark.timeout(900)
def test_a_tare_takes_the_sensor_bias_and_the_task_runs_as_without_it(
    probe: Probe, ros_env: dict[str, str], start_process: Any, tmp_path: Path
) -> None:
    """A 5 N bias drifts a 400 N/m hold by 12.5 mm; a tare at rest brings the force the law
    reads under 0.1 N, the drift under 1 mm, and the task's σ and impact force within 5 % of
    the run without a bias."""
    k = CTL["impedance.stiffness"][1]
    before, after, offset, biased = _biased_run(probe, ros_env, start_process, tmp_path, 5.0)
    assert before == pytest.approx(5.0 / k, rel=0.06), before  # 97 % of the way after 3.6 time constants
    assert after < 1e-3, after
    assert abs(offset[1] - 5.0) < 0.1 and abs(offset[0]) < 0.1, offset
    plain = _in_process_task()
    assert biased["impact_force_n"] == pytest.approx(plain["impact_force_n"], rel=0.05)
    for phase in ("contact", "rest", "slide"):
        got, want = biased["sigma"][phase]["rms"], plain["sigma"][phase]["rms"]
        assert np.allclose(got, want, rtol=0.05, atol=0.01), (phase, got, want)
