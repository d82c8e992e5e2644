"""The topic and parameter fuzzing of test_fuzz_topics.py / test_fuzz_parameters.py, a few
examples against real node processes: raw CDR from the probe's publishers, parameter
sets through the nodes' parameter services. The processes survive everything, their torques
stay finite, the simulator counts every command it received, and they exit cleanly at the end."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import pytest
from fuzzing import PROCESS, mutated
from geometry_msgs.msg import WrenchStamped
from hypothesis import given
from hypothesis import strategies as st
from ros_probe import RECORD_QOS, Probe, exe
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from test_fuzz_parameters import parameter_sets
from test_fuzz_topics import _command, commands, or_mutated, plausible

from imcic_ros.core.parameters import CONTROLLER_NODE, SIM_NODE, specs, validate
from imcic_ros.interface import command_label
from imcic_ros.nodes.wire import read_joint_state, read_labelled_float64_array

pytestmark = pytest.mark.ros

EFFORT_LIMIT = 300.0  # N·m, the controller's default


def _raw(probe: Probe, msg_type: type, topic: str) -> list[bytes]:
    store: list[bytes] = []
    probe.node.create_subscription(msg_type, topic, store.append, RECORD_QOS, raw=True)
    return store


@pytest.fixture
def controller(probe: Probe, ros_env: dict[str, str], start_process: Any) -> Any:
    proc = start_process(exe("controller_node"), env=ros_env, name="controller")
    pubs = {kind: probe.publisher(t, topic) for kind, t, topic in (
        ("state", JointState, "/joint_states"), ("wrench", WrenchStamped, "/ft_sensor/wrench"))}
    cmds = _raw(probe, Float64MultiArray, "/effort_controller/commands")
    for pub in pubs.values():
        probe.wait_for_subscribers(pub, 1, 60.0)
    return proc, pubs, cmds


@PROCESS
@given(st.lists(plausible.flatmap(lambda p: st.tuples(or_mutated(st.just(p[0])), or_mutated(st.just(p[1])))),
                min_size=1, max_size=20))
def test_the_controller_process_survives_random_inputs_and_commands_only_finite_saturated_torques(
    probe: Probe, controller: Any, start_process: Any, pairs: list[tuple[bytes, bytes]]
) -> None:
    proc, pubs, cmds = controller
    for state, wrench in pairs:
        pubs["state"].publish(state or b"\x00")  # (no empty payload: see the simulator's test)
        pubs["wrench"].publish(wrench or b"\x00")
        probe.spin_for(0.002)
    probe.spin_for(0.2)  # (the controller reads keep-last-1: its reader does not acknowledge all)
    assert proc.poll() is None, f"the controller died: {start_process.log(proc)[-2000:]}"
    for raw in cmds:
        tau = read_labelled_float64_array(raw)[1]
        assert len(tau) == 2 and all(math.isfinite(v) and abs(v) <= EFFORT_LIMIT for v in tau), tau


def test_the_controller_process_counts_what_it_took_and_dropped_and_exits_cleanly(
    probe: Probe, controller: Any, start_process: Any
) -> None:
    # The run above, once more in one piece: a fixed set of bad and good inputs, then its stats.
    proc, pubs, _ = controller
    bad = [b"\x00\x01\x00\x00", b"\xff" * 40, b"\x00\x01\x00\x00" + b"\x07" * 30]
    for raw in bad:
        pubs["state"].publish(raw)
        pubs["wrench"].publish(raw)
        probe.spin_for(0.05)
    probe.spin_for(0.5)
    assert start_process.stop(proc) == 0
    log = start_process.log(proc)
    counts = dict((k, int(v)) for k, v in re.findall(r"(\w+)=(\d+)", log.rsplit("stats ", 1)[1].splitlines()[0]))
    assert counts["dropped_states"] + counts["states"] <= len(bad) and counts["dropped_states"] >= 1, counts
    assert counts["dropped_wrenches"] + counts["wrenches"] <= len(bad) and counts["dropped_wrenches"] >= 1, counts


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_the_simulator_process_counts_every_command_it_received_and_keeps_finite_states(
    mode: str, probe: Probe, ros_env: dict[str, str], start_process: Any, tmp_path: Path
) -> None:
    states = _raw(probe, JointState, "/joint_states")
    _raw(probe, WrenchStamped, "/ft_sensor/wrench")
    stats_file = tmp_path / "stats.json"
    sim = start_process(
        [*exe("sim_node"), "--ros-args", "-p", f"mode:={mode}", "-p", "duration:=0.0",
         "-p", f"stats_file:={stats_file}"],
        env=ros_env,
        name="sim",
    )
    pub = probe.publisher(Float64MultiArray, "/effort_controller/commands")
    probe.wait_for_subscribers(pub, 1, 60.0)
    assert probe.spin_until(lambda: bool(states), 60.0)
    sent = 0

    @PROCESS
    @given(st.lists(st.one_of(or_mutated(commands), st.just(b"answer")), min_size=1, max_size=30), st.data())
    def publish_commands(batch: list[bytes], data: st.DataObject) -> None:
        nonlocal sent
        for raw in batch:
            if raw == b"answer":  # the controller's answer to the newest state, possibly mutated
                s = read_joint_state(states[-1])
                valid = _command([command_label("/imcic_controller", s.sec, s.nanosec)],
                                 data.draw(st.lists(st.floats(-300.0, 300.0), min_size=2, max_size=2)))
                raw = data.draw(st.one_of(st.just(valid), mutated(valid)))
            # Never an empty payload: Fast DDS delivers nothing more of a writer after one
            # (measured: 1 of 100 commands counted after an empty one), so the count would stop;
            # the in-process fuzzing feeds empty ones to the callbacks.
            pub.publish(raw or b"\x00")
            sent += 1
            probe.spin_for(0.002)

    publish_commands()
    # A last, valid command of a torque no fuzzed one has, until a state shows it applied: one
    # writer's messages arrive in order, so by then the simulator has handled every one before.
    mark = (12.345, -6.789)
    for _ in range(50):
        s = read_joint_state(states[-1])
        pub.publish(_command([command_label("/imcic_controller", s.sec, s.nanosec)], list(mark)))
        sent += 1
        if probe.spin_until(lambda: any(read_joint_state(r).effort[:2] == mark for r in states[-50:]), 0.5):
            break
    else:
        raise AssertionError("the simulator never applied the last command")
    assert sim.poll() is None, f"the simulator died: {start_process.log(sim)[-2000:]}"
    assert start_process.stop(sim) == 0
    stats = json.loads(stats_file.read_text())
    counted = sum(stats[k] for k in ("commands", "rejected_commands", "foreign_commands", "stale_commands"))
    assert counted == sent, stats
    for raw in states:
        s = read_joint_state(raw)
        assert all(math.isfinite(v) for v in (*s.position, *s.velocity, *s.effort)), s


@pytest.mark.parametrize("node", [CONTROLLER_NODE, SIM_NODE])
def test_random_parameter_sets_through_the_services_of_running_nodes(
    node: str, probe: Probe, ros_env: dict[str, str], start_process: Any
) -> None:
    args = [] if node == CONTROLLER_NODE else ["--ros-args", "-p", "wait_for_subscribers:=5"]  # never starts
    proc = start_process([*exe("controller_node" if node == CONTROLLER_NODE else "sim_node"), *args],
                         env=ros_env, name=node)
    names = sorted(specs(node))
    table = specs(node)

    @PROCESS
    @given(parameter_sets(node))
    def set_once(items: list[tuple[str, Any]]) -> None:
        try:
            values = dict(items)  # the service takes one value per name
        except TypeError:
            return
        before = probe.get_parameters(node, names)
        (result,) = probe.set_parameters(node, values, atomic=True)
        after = probe.get_parameters(node, names)
        if not result.successful:
            assert _snapshot_values(after) == _snapshot_values(before), (items, result.reason)
        else:
            for name, value in zip(names, after):
                validate(table[name], value)

    set_once()
    assert proc.poll() is None, f"{node} died: {start_process.log(proc)[-2000:]}"
    assert start_process.stop(proc) == 0


def _snapshot_values(values: list[Any]) -> list[str]:
    return [repr(list(v) if isinstance(v, (list, tuple)) or hasattr(v, "tolist") else v) for v in values]

