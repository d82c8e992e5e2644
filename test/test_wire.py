"""imcic_ros.nodes.wire against rclpy's own serialization: the same fields from the same bytes, and a
clear WireError (never another exception, never made-up values) for anything malformed."""

from __future__ import annotations

import itertools
import random
import struct

import pytest
from geometry_msgs.msg import WrenchStamped
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from imcic_ros.nodes.ros_adapter import read_message
from imcic_ros.nodes.wire import (
    JointStateSample,
    UnsupportedEncoding,
    WireError,
    read_float64_array,
    read_joint_state,
    read_wrench_stamped,
)


def _joint_state(frame: str, names: list[str], n_pos: int, n_vel: int, n_eff: int, sec: int = 12) -> JointState:
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, 345_000_000
    msg.header.frame_id = frame
    msg.name = names
    msg.position = [0.1 * (i + 1) for i in range(n_pos)]
    msg.velocity = [-0.7 * (i + 1) for i in range(n_vel)]
    msg.effort = [3.0 * (i + 1) for i in range(n_eff)]
    return msg


JOINT_CASES = [
    _joint_state(frame, names, n_pos, n_vel, n_eff)
    for frame, names, (n_pos, n_vel, n_eff) in itertools.product(
        ["", "a", "base", "base_link", "ünïcode"],
        [[], ["joint1", "joint2"], ["j", "joint_number_two", "abc"]],
        [(2, 2, 2), (2, 2, 0), (0, 0, 0), (3, 1, 0), (1, 0, 5)],
    )
]


@pytest.mark.parametrize("msg", JOINT_CASES, ids=lambda m: f"{m.header.frame_id!r}-{len(m.name)}-{len(m.effort)}")
def test_joint_state_fields_equal_what_rclpy_serialized(msg: JointState) -> None:
    s = read_joint_state(serialize_message(msg))
    assert (s.sec, s.nanosec) == (msg.header.stamp.sec, msg.header.stamp.nanosec)
    assert list(s.name) == list(msg.name)
    assert list(s.position) == list(msg.position)
    assert list(s.velocity) == list(msg.velocity)
    assert list(s.effort) == list(msg.effort)


def test_a_negative_stamp_and_non_finite_values_are_read_as_they_are() -> None:
    msg = _joint_state("", ["joint1", "joint2"], 2, 2, 0, sec=-3)
    msg.position = [float("nan"), float("inf")]
    s = read_joint_state(serialize_message(msg))
    assert s.sec == -3 and str(s.position) == "(nan, inf)"


@pytest.mark.parametrize("frame", ["", "x", "base_link", "tool0_frame"])
def test_wrench_force_and_stamp_equal_what_rclpy_serialized(frame: str) -> None:
    msg = WrenchStamped()
    msg.header.frame_id = frame
    msg.header.stamp.sec, msg.header.stamp.nanosec = 7, 999_999_999
    msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z = 1.5, -150.25, 3e-9
    msg.wrench.torque.x = 42.0
    s = read_wrench_stamped(serialize_message(msg))
    assert (s.sec, s.nanosec, s.force) == (7, 999_999_999, (1.5, -150.25, 3e-9))


@pytest.mark.parametrize("n", [0, 1, 2, 5])
@pytest.mark.parametrize("dims", [0, 2])
def test_float64_array_data_equals_what_rclpy_serialized(n: int, dims: int) -> None:
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=f"d{i}" * (i + 1), size=i + 2, stride=3) for i in range(dims)]
    msg.layout.data_offset = 5
    msg.data = [1.25 * (i - 2) for i in range(n)]
    assert list(read_float64_array(serialize_message(msg))) == list(msg.data)


def test_big_endian_plain_cdr_is_read_too() -> None:
    # Float64MultiArray, CDR_BE: no dims, data_offset 0, 2 doubles aligned to 8 after the header.
    raw = bytes([0, 0, 0, 0]) + struct.pack(">III", 0, 0, 2) + bytes(4) + struct.pack(">2d", 2.5, -1.0)
    assert read_float64_array(raw) == (2.5, -1.0)


def test_other_encodings_ask_for_the_rclpy_fallback() -> None:
    raw = bytearray(serialize_message(JOINT_CASES[5]))
    raw[1] = 0x07  # XCDR2 little-endian
    with pytest.raises(UnsupportedEncoding):
        read_joint_state(bytes(raw))


@pytest.mark.parametrize(
    "reader, raw",
    [
        (read_joint_state, serialize_message(_joint_state("base_link", ["joint1", "joint2"], 2, 2, 2))),
        (read_wrench_stamped, serialize_message(WrenchStamped())),
        (read_float64_array, serialize_message(Float64MultiArray(data=[1.0, 2.0]))),
    ],
    ids=["joint_state", "wrench", "float64_array"],
)
def test_truncated_or_corrupted_payloads_raise_wire_error_or_decode_unchanged(reader, raw: bytes) -> None:  # type: ignore[no-untyped-def]
    whole = reader(raw)
    for cut in range(len(raw)):
        try:
            got = reader(raw[:cut])
        except WireError:
            continue
        assert got == whole  # only bytes after the message (padding) were cut
    rng = random.Random(7)
    for _ in range(2000):
        bad = bytearray(raw)
        for _ in range(rng.randint(1, 4)):
            bad[rng.randrange(len(bad))] = rng.randrange(256)
        try:
            reader(bytes(bad))
        except WireError:
            pass  # anything else propagates and fails the test


def _unsupported(raw: bytes) -> JointStateSample:
    raise UnsupportedEncoding("as if XCDR2")


def test_read_message_falls_back_to_rclpy_for_other_encodings_and_reports_garbage() -> None:
    msg = JOINT_CASES[7]
    raw = serialize_message(msg)
    direct = read_message(raw, read_joint_state, JointState, JointStateSample.of)
    assert direct == read_message(raw, _unsupported, JointState, JointStateSample.of) == read_joint_state(raw)
    with pytest.raises(WireError, match="rclpy could not deserialize"):
        read_message(b"\x00\x07\x00\x00" + bytes(3), _unsupported, JointState, JointStateSample.of)
