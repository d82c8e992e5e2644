"""One set of nodes for many runs: the simulator's ~/reset puts the arm back at its initial
state at t = 0, and the controller, seeing time go back, starts its law again."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from ros_probe import Probe, exe, stamp_ns
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from imcic_ros.sim.simulation import simulate

pytestmark = pytest.mark.ros


def test_reset_restarts_the_run_and_the_second_run_equals_a_fresh_one(
    probe: Probe, ros_env: dict[str, str], start_process: Any
) -> None:
    states = probe.record(JointState, "/joint_states")
    probe.record(WrenchStamped, "/ft_sensor/wrench")
    ctl = start_process(exe("controller_node"), env=ros_env, name="controller")
    sim = start_process(
        [*exe("sim_node"), "--ros-args", "-p", "duration:=0.0", "-p", "command_timeout:=10.0", "-p",
         "wait_for_subscribers:=2"],
        env=ros_env,
        name="sim",
    )
    assert probe.spin_until(lambda: bool(states) and stamp_ns(states[-1]) >= 1_000_000_000, 120.0)
    client = probe.node.create_client(Trigger, "/imcic_sim/reset")
    assert client.wait_for_service(timeout_sec=30.0)
    future = client.call_async(Trigger.Request())
    assert probe.spin_until(future.done, 30.0)
    assert future.result().success, future.result().message

    # Where the stamps went back, searched once per new message (the predicate runs after
    # every callback: a scan of the whole list each time fell behind the 1 kHz stream).
    seen = {"next": 1, "back": -1}

    def back() -> list[Any]:
        while seen["back"] < 0 and seen["next"] < len(states):
            i = seen["next"]
            if stamp_ns(states[i]) < stamp_ns(states[i - 1]):
                seen["back"] = i
            seen["next"] = i + 1
        return states[seen["back"] :] if seen["back"] >= 0 else []

    assert probe.spin_until(lambda: bool(back()) and stamp_ns(back()[-1]) >= 500_000_000, 120.0)
    second = back()
    # State 0 may be offered more than once (until the controller answers it): one per stamp.
    by_stamp: dict[int, Any] = {}
    for m in second:
        by_stamp.setdefault(stamp_ns(m), m)
    stamps = sorted(by_stamp)[:500]
    assert stamps == [k * 1_000_000 for k in range(500)]
    offline = simulate({}, {}, duration=0.5)
    q = np.array([by_stamp[s].position for s in stamps])
    dq = np.array([by_stamp[s].velocity for s in stamps])
    np.testing.assert_array_equal(q, offline.q)
    np.testing.assert_array_equal(dq, offline.dq)
    assert "time went back" in start_process.log(ctl)
    assert "reset at t = " in start_process.log(sim)
