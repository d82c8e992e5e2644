"""Random and mutated CDR on every topic the nodes subscribe to, in-process: the
wire readers, and the controller's and the simulator's own callbacks fed the raw bytes as
their raw subscriptions would. No exception escapes, no NaN/inf torque leaves either node, and
the counters account for every message (taken or dropped, each counted once)."""

from __future__ import annotations

import math
import struct
from collections.abc import Iterator
from typing import Any

import pytest
from fuzzing import FAST, doubles, in_process, mutated
from geometry_msgs.msg import WrenchStamped
from hypothesis import given
from hypothesis import strategies as st
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from imcic_ros.core.parameters import CONTROLLER_NODE, SIM_NODE
from imcic_ros.interface import command_label
from imcic_ros.wire import WireError, read_joint_state, read_labelled_float64_array, read_wrench_stamped
from sim_node.command_gate import MAX_COMMAND

SEC = st.integers(-(2**31), 2**31 - 1)
NANOSEC = st.integers(0, 2**32 - 1)
TEXT = st.text(max_size=12)
NAMES = st.one_of(st.just(["joint1", "joint2"]), st.lists(st.sampled_from(["joint1", "joint2", "j", ""]), max_size=4))


def _joint_state(sec: int, nanosec: int, frame: str, names: list[str], pos: list[float], vel: list[float],
                 eff: list[float]) -> bytes:
    m = JointState()
    m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id = sec, nanosec, frame
    m.name, m.position, m.velocity, m.effort = names, pos, vel, eff
    return bytes(serialize_message(m))


def _wrench(sec: int, nanosec: int, frame: str, values: list[float]) -> bytes:
    m = WrenchStamped()
    m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id = sec, nanosec, frame
    f, t = m.wrench.force, m.wrench.torque
    f.x, f.y, f.z, t.x, t.y, t.z = values
    return bytes(serialize_message(m))


def _command(labels: list[str], data: list[float]) -> bytes:
    m = Float64MultiArray()
    m.layout.dim = [MultiArrayDimension(label=label, size=len(data), stride=len(data)) for label in labels]
    m.data = data
    return bytes(serialize_message(m))


joint_states = st.builds(
    _joint_state, SEC, NANOSEC, TEXT, NAMES, st.lists(doubles, max_size=4), st.lists(doubles, max_size=4),
    st.lists(doubles, max_size=4),
)
wrenches = st.builds(_wrench, SEC, NANOSEC, TEXT, st.lists(doubles, min_size=6, max_size=6))
commands = st.builds(_command, st.lists(TEXT, max_size=3), st.lists(doubles, max_size=4))


def _bits(values: tuple[float, ...]) -> bytes:
    return struct.pack(f"<{len(values)}d", *values)  # NaN-exact equality


def or_mutated(valid: st.SearchStrategy[bytes]) -> st.SearchStrategy[bytes]:
    """A valid payload, or a mutation of one."""
    return valid.flatmap(lambda raw: st.one_of(st.just(raw), mutated(raw)))


# ---- the wire readers ----------------------------------------------------------------------
@FAST
@given(or_mutated(joint_states))
def test_a_joint_state_payload_is_read_or_refused_with_a_wire_error(raw: bytes) -> None:
    try:
        s = read_joint_state(raw)
    except WireError:
        return
    assert len(s.position) <= len(raw) and len(s.name) <= len(raw)  # never made-up sizes


@FAST
@given(joint_states)
def test_a_valid_joint_state_reads_back_to_the_bit(raw: bytes) -> None:
    from rclpy.serialization import deserialize_message

    want = deserialize_message(raw, JointState)
    s = read_joint_state(raw)
    assert (s.sec, s.nanosec, list(s.name)) == (want.header.stamp.sec, want.header.stamp.nanosec, list(want.name))
    for got, exp in ((s.position, want.position), (s.velocity, want.velocity), (s.effort, want.effort)):
        assert _bits(got) == _bits(tuple(exp))


@FAST
@given(or_mutated(wrenches))
def test_a_wrench_payload_is_read_or_refused_with_a_wire_error(raw: bytes) -> None:
    try:
        read_wrench_stamped(raw)
    except WireError:
        pass


@FAST
@given(or_mutated(commands))
def test_a_command_payload_is_read_or_refused_with_a_wire_error(raw: bytes) -> None:
    try:
        labels, data = read_labelled_float64_array(raw)
    except WireError:
        return
    assert len(labels) <= len(raw) and 8 * len(data) <= len(raw)


# ---- the nodes' callbacks -------------------------------------------------------------------
class _Published:
    """Stands in for a publisher: keeps the data of every message published."""

    def __init__(self) -> None:
        self.data: list[tuple[float, ...]] = []

    def publish(self, msg: Any) -> None:
        # a message object, or its CDR bytes as the controller may publish them
        self.data.append(read_labelled_float64_array(msg)[1] if isinstance(msg, bytes) else tuple(msg.data))


@pytest.fixture
def controller(ros_node: Any) -> Iterator[Any]:
    overrides = [Parameter("use_sim_time", value=True)]
    with in_process(CONTROLLER_NODE, ros_node.context, parameter_overrides=overrides) as node:
        node.cmd_pub = _Published()
        yield node


@pytest.fixture
def sim(ros_node: Any) -> Iterator[Any]:
    with in_process(SIM_NODE, ros_node.context) as node:
        node.publish_state()  # state 0: a command answering it is the controller's
        yield node


#: Plausible states and wrenches of the arm (what the simulator sends), stamped k ms.
def _plausible(k: int, q: tuple[float, float], f: tuple[float, float]) -> tuple[bytes, bytes]:
    sec, nanosec = divmod(k * 1_000_000, 1_000_000_000)
    return (
        _joint_state(sec, nanosec, "", ["joint1", "joint2"], list(q), [0.0, 0.0], [0.0, 0.0]),
        _wrench(sec, nanosec, "base_link", [f[0], f[1], 0.0, 0.0, 0.0, 0.0]),
    )


plausible = st.builds(
    _plausible,
    st.integers(0, 20_000),
    st.tuples(st.floats(-3.0, 3.0), st.floats(0.2, 2.8)),
    st.tuples(st.floats(-200.0, 200.0), st.floats(-200.0, 200.0)),
)
inputs = st.lists(
    st.one_of(
        plausible.map(lambda p: [("state", p[0]), ("wrench", p[1])]),
        plausible.flatmap(lambda p: mutated(p[0]).map(lambda raw: [("state", raw), ("wrench", p[1])])),
        plausible.flatmap(lambda p: mutated(p[1]).map(lambda raw: [("state", p[0]), ("wrench", raw)])),
        or_mutated(joint_states).map(lambda raw: [("state", raw)]),
        or_mutated(wrenches).map(lambda raw: [("wrench", raw)]),
    ),
    min_size=1,
    max_size=12,
).map(lambda groups: [m for g in groups for m in g])


@FAST
@given(inputs)
def test_the_controller_takes_or_drops_every_message_and_commands_only_finite_saturated_torques(
    controller: Any, messages: list[tuple[str, bytes]]
) -> None:
    c = controller.counters
    before = dict(c)
    sent = len(controller.cmd_pub.data)
    for kind, raw in messages:
        (controller._on_joint_state if kind == "state" else controller._on_wrench)(raw)
    n_states = sum(kind == "state" for kind, _ in messages)
    assert (c["states"] + c["dropped_states"]) - (before["states"] + before["dropped_states"]) == n_states
    assert (c["wrenches"] + c["dropped_wrenches"]) - (before["wrenches"] + before["dropped_wrenches"]) == (
        len(messages) - n_states
    )
    limits = controller.core.settings.limits.effort  # N·m, per joint
    for tau in controller.cmd_pub.data[sent:]:
        assert len(tau) == 2 and all(math.isfinite(v) and abs(v) <= lim for v, lim in zip(tau, limits)), tau


def _labelled(stamp_ns: int, source: str) -> st.SearchStrategy[bytes]:
    sec, nanosec = divmod(stamp_ns, 1_000_000_000)
    return st.builds(
        _command,
        st.sampled_from([[command_label(source, sec, nanosec)], [command_label(source, sec + 1, nanosec)], []]),
        st.one_of(st.lists(st.floats(-300.0, 300.0), min_size=2, max_size=2), st.lists(doubles, max_size=3)),
    )


@FAST
@given(
    st.lists(
        st.one_of(
            or_mutated(_labelled(0, "/imcic_controller")),
            _labelled(0, "/rogue"),
            or_mutated(commands),
        ),
        min_size=1,
        max_size=12,
    )
)
def test_the_simulator_counts_every_command_once_and_holds_only_finite_torques(
    sim: Any, messages: list[bytes]
) -> None:
    keys = ("commands", "rejected_commands", "foreign_commands", "stale_commands")
    before = sum(sim.stats.counts[k] for k in keys)
    for raw in messages:
        sim._on_command(raw)
    assert sum(sim.stats.counts[k] for k in keys) - before == len(messages)
    assert sim.command is None or (len(sim.command) == 2 and all(abs(v) <= MAX_COMMAND for v in sim.command))


def test_a_huge_torque_with_a_valid_label_is_refused_not_applied(sim: Any) -> None:
    # A torque beyond the controller's limit is a fault, however valid its label: applied, it
    # would make the simulated world NaN for good.
    before = sim.stats.counts["rejected_commands"]
    sim._on_command(_command([command_label("/imcic_controller", 0, 0)], [-4.35e69, 134.66]))
    assert sim.stats.counts["rejected_commands"] == before + 1 and sim.command is None
    sim._on_command(_command([command_label("/imcic_controller", 0, 0)], [-MAX_COMMAND, 134.66]))
    assert sim.command == (-MAX_COMMAND, 134.66)
