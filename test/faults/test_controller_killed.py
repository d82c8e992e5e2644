"""The controller SIGKILLed mid-contact, in both modes: the simulator applies zero torque at the
latest `command_timeout` + one period after the last command (a product bound, wall clock).

The time is the simulator's own measurement (`zero_torque_after_s` in its stats: the wall time
in its loop from the arrival of the last command to the first zero-torque step), asserted with
a margin of 25 ms for a noisy 2-core VM (a bare Python loop pauses for 4-14 ms on one). The
probe checks from the outside, on every state the simulator published (the probe falls behind a
1 kHz run, so its receipt times say nothing; it kills on the newest state, read from a
keep-last-1 subscription, and catches up before the simulator is stopped): the last state with
torque was in contact, and every state after it carries zero torque.
"""

from __future__ import annotations

import json
import signal
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from ros_probe import RECORD_QOS, Probe, exe
from sensor_msgs.msg import JointState

from imcic_ros.core.arm import ArmModel
from imcic_ros.nodes.wire import read_joint_state

pytestmark = [pytest.mark.ros, pytest.mark.serial]  # wall-clock bounds: run alone

COMMAND_TIMEOUT_S = 0.1  # the simulator's default
PERIOD_S = 0.001
MARGIN_S = 0.025
WALL_Y = 0.45  # m, the default wall
#: Realtime holds a command one period (or more) late: the proposed law does not survive that
#: delay (docs/results.md, realistic profile); PB-IC at the gains tuned for it does.
#: Realtime ends by itself 1.5 s after the kill: its end-of-run flush waits (up to 5 s) until
#: the probe, which falls behind a 1 kHz run, has every state.
REALTIME_END_S = 6.5
NEWEST = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)  # what the kill is timed on
REALTIME_LAW = ["-p", "law:=pb_ic", "-p", "pb_ic.kp:=[4900.0, 4900.0]", "-p", "pb_ic.kv:=[98.0, 98.0]"]
#: Realtime runs both nodes under SCHED_FIFO, as a realtime deployment would (thread_priority;
#: without the permission the nodes warn and keep the normal scheduler). Under the normal
#: scheduler a machine loaded by other work starved the loop: 31 % late steps, and the
#: zero-torque step 339 ms after the last command instead of ~101 ms.
REALTIME_PRIORITY = ["-p", "thread_priority:=50"]


def _raw_record(probe: Probe, msg_type: type, topic: str, qos: QoSProfile = RECORD_QOS) -> list[bytes]:
    store: list[bytes] = []
    probe.node.create_subscription(msg_type, topic, store.append, qos, raw=True)
    return store


def _stamp_s(raw: bytes) -> float:
    s = read_joint_state(raw)
    return s.sec + s.nanosec * 1e-9


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_a_killed_controller_leaves_zero_torque_within_the_command_timeout_and_a_period(
    mode: str, probe: Probe, ros_env: dict[str, str], start_process: Any, tmp_path: Path
) -> None:
    states = _raw_record(probe, JointState, "/joint_states")  # raw: cheap
    newest = _raw_record(probe, JointState, "/joint_states", NEWEST)
    stats_file = tmp_path / "sim_stats.json"
    law = [] if mode == "lockstep" else ["--ros-args", *REALTIME_LAW, *REALTIME_PRIORITY]
    ctl = start_process([*exe("controller_node"), *law], env=ros_env, name="controller")
    sim = start_process(
        [
            *exe("sim_node"),
            "--ros-args",
            "-p", f"mode:={mode}",
            "-p", f"duration:={0.0 if mode == 'lockstep' else REALTIME_END_S}",
            "-p", f"command_timeout:={COMMAND_TIMEOUT_S}",
            "-p", f"stats_file:={stats_file}",
            *([] if mode == "lockstep" else REALTIME_PRIORITY),
        ],
        env=ros_env,
        name="sim",
    )
    # Pressed against the wall: first contact at about 3.9 s, the slide from 6 to 15 s.
    assert probe.spin_until(lambda: bool(newest) and _stamp_s(newest[-1]) >= 5.0, 120.0), "no contact"
    ctl.send_signal(signal.SIGKILL)
    ctl.wait(timeout=10)
    killed_at = _stamp_s(newest[-1])
    if mode == "lockstep":  # one step per command_timeout from now on: 1 s shows it
        probe.spin_for(1.0)
        caught_up = probe.spin_until(lambda: _stamp_s(states[-1]) >= _stamp_s(newest[-1]) - 0.002, 120.0)
        # SIGINT mid-publish is a stop like any other (run_node takes it), not a traceback
        assert start_process.stop(sim) == 0, "the simulator stops cleanly on SIGINT"
    else:
        assert probe.spin_until(lambda: sim.poll() is not None, 60.0) and sim.returncode == 0
        caught_up = _stamp_s(states[-1]) >= REALTIME_END_S - 0.002
    assert caught_up, f"the probe did not catch up with the simulator: {_stamp_s(states[-1])} s"
    stats = json.loads(stats_file.read_text())

    decoded = [read_joint_state(raw) for raw in states]
    pushed = [i for i, s in enumerate(decoded) if s.effort[:2] != (0.0, 0.0)]
    last = decoded[pushed[-1]]
    after = decoded[pushed[-1] + 1 :]
    gap = stats["zero_torque_after_s"]
    figures = (
        f"{mode}: zero torque {gap * 1e3:.1f} ms after the last command (wall clock, the simulator's loop); "
        f"bound {(COMMAND_TIMEOUT_S + PERIOD_S) * 1e3:.0f} ms + {MARGIN_S * 1e3:.0f} ms margin; killed at "
        f"{killed_at:.3f} s, last torque {last.effort[:2]} N·m at {last.sec + last.nanosec * 1e-9:.3f} s, "
        f"{len(after)} zero-torque states after it; {stats['command_losses']} loss(es) of commands"
    )
    print(figures)
    x, _ = ArmModel((0.35, 0.294), (11.17, 6.82)).tip_states(np.array([last.position]), np.array([last.velocity]))
    assert x[0, 1] > WALL_Y, f"the last torque was applied in contact: tip y = {x[0, 1]:.5f} m; {figures}"
    assert max(abs(e) for e in last.effort[:2]) > 1.0, figures
    assert len(after) >= 1, figures  # zero torque from then on, and nothing else
    assert stats["command_losses"] >= 1, figures  # on a loaded machine also late commands
    assert COMMAND_TIMEOUT_S <= gap <= COMMAND_TIMEOUT_S + PERIOD_S + MARGIN_S, figures
