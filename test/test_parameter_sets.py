"""Parameter sets off the control path (nodes/parameter_sets.py, the slow part of each check
in nodes/parameter_checks.py's worker process), through processes: the controller beside the
simulator's driver profile, its step marks on (IMCIC_STEP_TRACE), and ten impedance changes
through its set_parameters service while it holds, each a new value whose stability check
takes ~5 ms. The commands are not held back for the check: the longest gap between two
commands while a set is answered stays within a few periods of a window with no set (it was
20-40 ms longer when the check ran in one executor callback)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from ros_probe import Probe, exe
from std_msgs.msg import Float64MultiArray

from imcic_ros.nodes.trace import ENV, load

pytestmark = [pytest.mark.ros, pytest.mark.serial]  # a 1 kHz wall-clock loop; latencies in ms

DRIVER = Path(__file__).resolve().parents[1] / "config" / "driver.yaml"
PERIOD_NS = 1_000_000


def test_a_parameter_set_does_not_hold_the_commands_for_its_check(
    probe: Probe, ros_env: dict[str, str], start_process: Any, tmp_path: Path
) -> None:
    heard: list[int] = []
    sub = probe.node.create_subscription(Float64MultiArray, "/effort_controller/commands",
                                         lambda m: heard.append(1), 10)
    env = {**ros_env, ENV: str(tmp_path)}
    ctl = start_process([*exe("controller_node"), "--ros-args", "--params-file", str(DRIVER),
                         "-p", "reference.source:=hold"], env=env, name="controller")
    assert probe.spin_until(lambda: sub.get_publisher_count() >= 1, 60.0)
    start_process([*exe("sim_node"), "--ros-args", "--params-file", str(DRIVER)], env=ros_env, name="sim")
    assert probe.spin_until(lambda: len(heard) > 1000, 60.0), "no commands"
    # One client for all the sets, made and matched before them, as a tool that stays (rqt, a
    # script's node) has: a new client per set, as `ros2 param set` makes, costs the controller's
    # DDS participant a discovery at each, which is not the set.
    client = probe.node.create_client(SetParameters, "/imcic_controller/set_parameters")
    assert probe.spin_until(client.service_is_ready, 20.0)
    windows = []  # (sent, answered) of each set, monotonic ns
    for k in range(10):
        # New values on both axes each time: two stability analyses that no cache holds (about
        # 2.5 ms each here), on the controller's one executor thread unless they are moved off it.
        stiffness = [400.0 + 37.0 * (k + 1), 400.0 + 41.0 * (k + 1)]
        sent = time.monotonic_ns()
        future = client.call_async(SetParameters.Request(parameters=[
            Parameter("impedance.stiffness", value=stiffness).to_parameter_msg()]))
        assert probe.spin_until(future.done, 20.0), "the set was not answered"
        result = future.result().results[0]
        answered = time.monotonic_ns()
        assert result.successful, result.reason
        windows.append((sent, answered))
        # As long again with no set, after a pause: the windows that the sets' are compared with.
        probe.spin_for(0.05 + 2e-9 * (answered - sent))
    assert start_process.stop(ctl) == 0
    # When each command went out (the controller's marks, CLOCK_MONOTONIC) and the gaps between
    # them: a set checked on the control thread holds every command back meanwhile (a gap as long
    # as the check), and the states that arrive then are dropped (the newest only is kept), so it
    # is the gaps between commands, not the answered states' latencies, that show it.
    marks = load(tmp_path / "imcic_controller.npz")
    out = marks["command_out"]
    sent_at = np.array(sorted(out.values()))
    gaps, gap_start, gap_end = np.diff(sent_at), sent_at[:-1], sent_at[1:]

    def worst_gap(a: int, b: int) -> float:
        overlapping = (gap_end >= a) & (gap_start <= b)
        return float(gaps[overlapping].max()) if overlapping.any() else np.inf

    quiet = [(b + 50_000_000, 2 * b - a + 50_000_000) for a, b in windows]  # as long, after each set
    during = np.array([worst_gap(a, b) for a, b in windows]) * 1e-6
    outside = np.array([worst_gap(a, b) for a, b in quiet]) * 1e-6
    took = [1e-6 * (b - a) for a, b in windows]
    print(f"\nparameter sets answered in {min(took):.1f} / {np.median(took):.1f} / {max(took):.1f} ms "
          "(min / median / max of 10); the longest gap between two commands while a set is answered "
          f"{during.min():.2f} / {np.median(during):.2f} / {during.max():.2f} ms, in as long a window "
          f"with no set {outside.min():.2f} / {np.median(outside):.2f} / {outside.max():.2f} ms")
    # Each slice of the sets' way on the control thread (parameter_sets.py), by phase: taking the
    # request, waiting for the worker, the check, the apply.
    begin, end, cpu = marks["set_slice_begin"], marks["set_slice_end"], marks["set_slice_cpu"]
    for phase, what in enumerate(("take", "wait", "check", "apply")):
        keys = [k for k in begin if k % 10 == phase]
        wall = np.array([end[k] - begin[k] for k in keys]) * 1e-6
        used = np.array([cpu[k] for k in keys]) * 1e-6
        assert len(keys) >= (10 if phase != 1 else 0), (phase, len(keys))
        if len(keys):
            print(f"slice {what}: {len(keys)}, wall {np.median(wall):.3f} / {wall.max():.3f} ms, CPU "
                  f"{np.median(used):.3f} / {used.max():.3f} ms (median / max)")
    # The machine pauses for several ms with no set at all, in either kind of window. Checked in
    # one executor callback, each of these sets left a gap as long as its check: 21-39 ms here.
    # In slices between the steps, with its slow part in the worker, the longest gap while a set
    # is answered is 0.5-1.4 ms longer than the quiet windows' (median of 10, over runs here):
    # the worker computes on the other of this machine's two CPUs, beside the simulator.
    assert np.median(during) <= np.median(outside) + 3.0, (during, outside)
    assert np.percentile(during, 90) <= np.percentile(outside, 90) + 6.0, (during, outside)
