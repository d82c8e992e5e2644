"""The controller stalled mid-contact (SIGSTOP 0.5 s, SIGCONT): the simulator applies zero
torque meanwhile, and the controller resumes without a torque jump larger than a bumpless law
switch makes."""

from __future__ import annotations

import signal
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from ros_probe import Probe, exe
from sensor_msgs.msg import JointState

pytestmark = pytest.mark.ros


@pytest.fixture
def probe(ros_node: Any) -> Iterator[Probe]:
    yield Probe(ros_node)


def _t(msg: Any) -> float:
    return float(msg.header.stamp.sec) + msg.header.stamp.nanosec * 1e-9


def test_a_stalled_controller_resumes_without_a_torque_jump(
    probe: Probe, ros_env: dict[str, str], start_process: Any
) -> None:
    states = probe.record(JointState, "/joint_states")
    probe.record(WrenchStamped, "/ft_sensor/wrench")
    ctl = start_process(exe("controller_node"), env=ros_env, name="controller")
    start_process(
        [*exe("sim_node"), "--ros-args", "-p", "duration:=8.0", "-p", "wait_for_subscribers:=2"],
        env=ros_env,
        name="sim",
    )
    assert probe.spin_until(lambda: bool(states) and _t(states[-1]) >= 7.0, 120.0)  # sliding along the wall
    ctl.send_signal(signal.SIGSTOP)
    probe.spin_for(0.5)
    ctl.send_signal(signal.SIGCONT)
    assert probe.spin_until(lambda: _t(states[-1]) >= 7.9, 60.0)
    t = np.array([_t(m) for m in states])
    effort = np.array([m.effort for m in states])
    keep = np.concatenate([[True], np.diff(t) > 0])  # state 0 offered more than once
    t, effort = t[keep], effort[keep]
    zero = np.flatnonzero(np.all(effort == 0.0, axis=1) & (t > 6.5))
    assert len(zero) >= 1, "the simulator applied zero torque while the controller was stopped"
    resumed = zero[-1] + 1  # the first step commanded again
    before = effort[(t > 6.5) & (t < t[zero[0]] - 0.01)]
    typical = np.max(np.abs(np.diff(before, axis=0)))
    # The first command after the stall continues the torque really applied (zero), as a
    # bumpless law switch continues the torque of the law before it (test_laws.py's criterion)...
    jump = np.max(np.abs(effort[resumed] - effort[resumed - 1]))
    assert jump < max(0.05, 5 * typical), f"torque jump {jump:.4f} N·m at the resume, {typical:.4f} before"
    # ...and the law then takes up the load in steps of a few N·m (2.2 measured), where
    # continuing its pre-stall state made it jump by 9 N·m in one step.
    after = np.max(np.abs(np.diff(effort[resumed : resumed + 20], axis=0)))
    assert after < 4.0, f"torque steps of up to {after:.3f} N·m after the resume"
