"""The controller stalled mid-contact (SIGSTOP 0.5 s, SIGCONT): the simulator applies zero
torque meanwhile, and the controller starts its law again from the applied torque."""

from __future__ import annotations

import signal
from typing import Any

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from rclpy.qos import QoSProfile, ReliabilityPolicy
from ros_probe import Probe, exe, stamp_ns
from sensor_msgs.msg import JointState

pytestmark = [pytest.mark.ros, pytest.mark.serial]  # wall-clock bounds: run alone

NEWEST = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)


def _t(msg: Any) -> float:
    return stamp_ns(msg) * 1e-9


def _applied(states: list[Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, applied effort, indices of the zero-torque steps after 6.5 s) of the states so far."""
    t = np.array([_t(m) for m in states])
    effort = np.array([m.effort for m in states])
    keep = np.concatenate([[True], np.diff(t) > 0])  # state 0 offered more than once
    t, effort = t[keep], effort[keep]
    return t, effort, np.flatnonzero(np.all(effort == 0.0, axis=1) & (t > 6.5))


def test_a_stalled_controller_starts_again_from_the_applied_torque(
    probe: Probe, ros_env: dict[str, str], start_process: Any
) -> None:
    states = probe.record(JointState, "/joint_states")
    probe.record(WrenchStamped, "/ft_sensor/wrench")
    # The probe falls behind a 1 kHz run (by seconds on a loaded machine): the stall is timed on
    # the newest state (keep-last-1), and the zero torque looked for once `states` has caught up.
    newest: list[Any] = []
    probe.node.create_subscription(JointState, "/joint_states", newest.append, NEWEST)
    ctl = start_process(exe("controller_node"), env=ros_env, name="controller")
    start_process(
        # hold_at_end: the simulator stays (holding, publishing nothing) after its 12 s, so that
        # the probe can catch up however far behind it is; its end-of-run flush waits 5 s only.
        [*exe("sim_node"), "--ros-args", "-p", "duration:=12.0", "-p", "wait_for_subscribers:=2",
         "-p", "hold_at_end:=true"],
        env=ros_env,
        name="sim",
    )
    # A stall at 7 s of sim time, sliding along the wall; again at 8.5 and 10 s if the simulator
    # stepped no zero torque meanwhile (a loaded machine can hold its loop up for most of a
    # stall). The bumpless restart is what this test is about; a hold-up is counted, not
    # hidden: at most two of three.
    for attempt, at in enumerate((7.0, 8.5, 10.0)):
        assert probe.spin_until(lambda at=at: bool(newest) and _t(newest[-1]) >= at, 120.0)
        ctl.send_signal(signal.SIGSTOP)
        probe.spin_for(0.5)
        ctl.send_signal(signal.SIGCONT)
        probe.spin_for(0.5)
        seen = _t(newest[-1])
        assert probe.spin_until(lambda seen=seen: bool(states) and _t(states[-1]) >= seen - 0.002, 120.0)
        if len(_applied(states)[2]):
            break
        print(f"stall {attempt + 1} at {at} s: the simulator stepped no zero torque (held up with the controller)")
    # (the probe may lag the simulator by a second under load: the run goes on long enough)
    assert probe.spin_until(lambda: _t(states[-1]) >= 11.9, 60.0)
    t, effort, zero = _applied(states)
    assert len(zero) >= 1, "the simulator applied zero torque while the controller was stopped"
    # The controller saw the steps it did not command and started again from the applied
    # torque (the size of the first command is checked deterministically in
    # test_controller.py), and it drove the run on to its end without saturating.
    assert "the law starts again, bumplessly, from the applied torque" in start_process.log(ctl)
    assert np.all(np.abs(effort[t > t[zero[-1]]]) < 300.0) and np.any(effort[t > t[zero[-1]]] != 0.0)
