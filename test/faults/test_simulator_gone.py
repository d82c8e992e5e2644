"""The simulator killed: the controller says so and sends nothing; a new simulator is taken up."""

from __future__ import annotations

import signal
from typing import Any

import pytest
from ros_probe import Probe, exe
from std_msgs.msg import Float64MultiArray

pytestmark = [pytest.mark.ros, pytest.mark.serial]  # wall-clock bounds: run alone

REALTIME = ["--ros-args", "-p", "mode:=realtime", "-p", "duration:=0.0"]


def test_a_killed_simulator_is_reported_and_a_new_one_is_taken_up(
    probe: Probe, ros_env: dict[str, str], start_process: Any
) -> None:
    commands = probe.record(Float64MultiArray, "/effort_controller/commands")
    ctl = start_process(exe("controller_node"), env=ros_env, name="controller")
    sim = start_process([*exe("sim_node"), *REALTIME], env=ros_env, name="sim")
    assert probe.spin_until(lambda: len(commands) > 200, 60.0)
    sim.send_signal(signal.SIGKILL)
    sim.wait(timeout=10)
    assert probe.spin_until(lambda: "no state for" in start_process.log(ctl), 10.0)
    probe.spin_for(0.5)
    after_kill = len(commands)
    probe.spin_for(1.0)
    assert len(commands) == after_kill, "no command without states"
    # A restarted simulator begins at t = 0: the controller starts its law again and commands.
    start_process([*exe("sim_node"), *REALTIME], env=ros_env, name="sim2")
    assert probe.spin_until(lambda: len(commands) > after_kill + 200, 60.0)
    log = start_process.log(ctl)
    assert "states again" in log and "time went back" in log
