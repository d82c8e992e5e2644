"""imcic_ros.wire against rclpy's own serialization: the same fields from the same bytes, and a
clear WireError (never another exception, never made-up values) for anything malformed."""

from __future__ import annotations

import itertools
import random
import struct

import pytest
from geometry_msgs.msg import WrenchStamped
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from imcic_ros.nodes.intake import read_message
from imcic_ros.wire import (
    JointStateSample,
    ReferenceSample,
    ReferenceWriter,
    UnsupportedEncoding,
    WireError,
    WrenchSample,
    read_float64_array,
    read_joint_state,
    read_reference,
    read_wrench_stamped,
    readers,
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
def test_wrench_force_torque_frame_and_stamp_equal_what_rclpy_serialized(frame: str) -> None:
    msg = WrenchStamped()
    msg.header.frame_id = frame
    msg.header.stamp.sec, msg.header.stamp.nanosec = 7, 999_999_999
    msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z = 1.5, -150.25, 3e-9
    msg.wrench.torque.x, msg.wrench.torque.z = 42.0, -0.5
    for _ in range(2):  # read field by field, then by the layout learned
        s = read_wrench_stamped(serialize_message(msg))
        assert (s.sec, s.nanosec, s.force) == (7, 999_999_999, (1.5, -150.25, 3e-9))
        assert (s.torque, s.frame_id) == ((42.0, 0.0, -0.5), frame)
        assert s == WrenchSample.of(msg)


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


def _trajectory(frame: str, names: list[str], sizes: tuple[int, int, int], points: int = 1) -> JointTrajectory:
    msg = JointTrajectory()
    msg.header.stamp.sec, msg.header.stamp.nanosec = 7, 999_000_000
    msg.header.frame_id = frame
    msg.joint_names = names
    for k in range(points):
        n_pos, n_vel, n_acc = sizes
        msg.points.append(
            JointTrajectoryPoint(
                positions=[0.5 + k + 0.1 * i for i in range(n_pos)],
                velocities=[-0.2 - k - 0.1 * i for i in range(n_vel)],
                accelerations=[3.0 + k + i for i in range(n_acc)],
                effort=[9.0] * k,
            )
        )
    return msg


TRAJECTORY_CASES = [
    _trajectory(frame, names, sizes, points)
    for frame, names, sizes, points in itertools.product(
        ["", "base_link"], [[], ["x", "y"]], [(2, 2, 2), (2, 0, 2), (0, 0, 0), (3, 1, 2)], [1, 2]
    )
]


@pytest.mark.parametrize(
    "msg", TRAJECTORY_CASES, ids=lambda m: f"{m.header.frame_id!r}-{len(m.joint_names)}-{len(m.points)}"
)
def test_reference_stamp_and_first_point_equal_what_rclpy_serialized(msg: JointTrajectory) -> None:
    got = read_reference(serialize_message(msg))
    assert got == ReferenceSample.of(msg)
    p = msg.points[0]
    assert (got.sec, got.nanosec) == (7, 999_000_000)
    assert (list(got.positions), list(got.velocities), list(got.accelerations)) == (
        list(p.positions),
        list(p.velocities),
        list(p.accelerations),
    )


def test_a_reference_without_points_is_a_wire_error() -> None:
    with pytest.raises(WireError, match="without points"):
        read_reference(serialize_message(_trajectory("base_link", ["x", "y"], (2, 2, 2), points=0)))


@pytest.mark.parametrize(
    "reader, raw",
    [
        (read_reference, serialize_message(_trajectory("base_link", ["x", "y"], (2, 2, 2)))),
        (read_joint_state, serialize_message(_joint_state("base_link", ["joint1", "joint2"], 2, 2, 2))),
        (read_wrench_stamped, serialize_message(WrenchStamped())),
        (read_float64_array, serialize_message(Float64MultiArray(data=[1.0, 2.0]))),
    ],
    ids=["reference", "joint_state", "wrench", "float64_array"],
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


def _field_by_field(reader, raw: bytes) -> str:  # type: ignore[no-untyped-def]
    """repr of what `reader` makes of `raw` with no layout learned (or of the error's type):
    repr, so that NaNs compare equal."""
    for layouts in (readers.JOINT_STATE_LAYOUTS, readers.WRENCH_LAYOUTS, readers.REFERENCE_LAYOUTS):
        layouts.forget()
    try:
        return repr(reader(raw))
    except WireError as err:
        return repr(type(err))


def _wrench(frame: str) -> WrenchStamped:
    msg = WrenchStamped()
    msg.header.frame_id = frame
    msg.header.stamp.sec, msg.header.stamp.nanosec = 4, 5
    msg.wrench.force.x, msg.wrench.force.y = 0.25, -8.0
    return msg


@pytest.mark.parametrize(
    "reader, msg",
    [(read_joint_state, m) for m in JOINT_CASES]
    + [(read_wrench_stamped, _wrench(f)) for f in ("", "base_link", "ab")]
    + [(read_reference, m) for m in TRAJECTORY_CASES],
    ids=lambda v: getattr(v, "__name__", "") or type(v).__name__,
)
def test_a_learned_layout_reads_exactly_what_field_by_field_reading_reads(reader, msg) -> None:  # type: ignore[no-untyped-def]
    raw = serialize_message(msg)
    layouts = {read_joint_state: readers.JOINT_STATE_LAYOUTS, read_wrench_stamped: readers.WRENCH_LAYOUTS}.get(
        reader, readers.REFERENCE_LAYOUTS
    )
    want = _field_by_field(reader, raw)  # learns the layout of raw
    assert layouts.read(raw) is not None  # ... which the next read uses
    assert repr(reader(raw)) == want
    # Any payload after it, whatever its bytes (numbers, lengths, strings, padding, the
    # encapsulation), reads as it reads field by field: from the layout where it fits, and
    # field by field (or as a WireError) where it does not.
    rng = random.Random(len(raw))
    for _ in range(300):
        bad = bytearray(raw)
        for _ in range(rng.randint(1, 3)):
            bad[rng.randrange(len(bad))] = rng.choice([0, 1, 255, rng.randrange(256)])
        expected = _field_by_field(reader, bytes(bad))
        reader(raw)  # the original's layout learned again
        try:
            got = repr(reader(bytes(bad)))
        except WireError as err:
            got = repr(type(err))
        assert got == expected, bytes(bad).hex()


def _unsupported(raw: bytes) -> JointStateSample:
    raise UnsupportedEncoding("as if XCDR2")


def test_read_message_falls_back_to_rclpy_for_other_encodings_and_reports_garbage() -> None:
    msg = JOINT_CASES[7]
    raw = serialize_message(msg)
    direct = read_message(raw, read_joint_state, JointState, JointStateSample.of)
    assert direct == read_message(raw, _unsupported, JointState, JointStateSample.of) == read_joint_state(raw)
    with pytest.raises(WireError, match="rclpy could not deserialize"):
        read_message(b"\x00\x07\x00\x00" + bytes(3), _unsupported, JointState, JointStateSample.of)


# ---- writing ----------------------------------------------------------------------------
def _written_cases() -> list[tuple[bytes, object]]:
    """(our CDR bytes, the message rclpy would have built) for random values and stamps."""
    from builtin_interfaces.msg import Time
    from geometry_msgs.msg import Vector3Stamped
    from rosgraph_msgs.msg import Clock
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from imcic_ros.wire import (
        ClockWriter,
        JointStateWriter,
        ReferenceWriter,
        Vector3StampedWriter,
        WrenchStampedWriter,
        write_labelled_float64_array,
    )
    from sim_node.markers import ArmMarkers

    rng = random.Random(7)
    cases: list[tuple[bytes, object]] = []
    for _ in range(50):
        sec, ns = rng.randrange(0, 2**31), rng.randrange(0, 10**9)
        v = [rng.uniform(-1e6, 1e6) for _ in range(6)]
        names = ("joint1", "joint2")[: rng.randrange(1, 3)] if rng.random() < 0.5 else ("joint1", "joint2")
        n = len(names)
        js = JointState(name=list(names), position=v[:n], velocity=v[2 : 2 + n], effort=v[4 : 4 + n])
        js.header.stamp.sec, js.header.stamp.nanosec = sec, ns
        cases.append((JointStateWriter(names).write(sec, ns, v[:n], v[2 : 2 + n], v[4 : 4 + n]), js))
        frame = rng.choice(["base_link", "", "a_frame_id_of_odd_length"])
        w = WrenchStamped()
        w.header.stamp.sec, w.header.stamp.nanosec, w.header.frame_id = sec, ns, frame
        w.wrench.force.x, w.wrench.force.y, w.wrench.force.z = v[:3]
        w.wrench.torque.x, w.wrench.torque.y, w.wrench.torque.z = v[3:]
        cases.append((WrenchStampedWriter(frame).write(sec, ns, v[:3], v[3:]), w))
        e = Vector3Stamped()
        e.header.stamp.sec, e.header.stamp.nanosec, e.header.frame_id = sec, ns, frame
        e.vector.x, e.vector.y, e.vector.z = v[:3]
        cases.append((Vector3StampedWriter(frame).write(sec, ns, v[:3]), e))
        c = Clock()
        c.clock.sec, c.clock.nanosec = sec, ns
        cases.append((ClockWriter().write(sec, ns), c))
        point = JointTrajectoryPoint(positions=v[:2], velocities=v[2:4], accelerations=v[4:6])
        t = JointTrajectory(joint_names=["x", "y"], points=[point])
        t.header.stamp.sec, t.header.stamp.nanosec, t.header.frame_id = sec, ns, frame
        cases.append((ReferenceWriter(("x", "y"), frame).write(sec, ns, v[:2], v[2:4], v[4:6]), t))
        label = "/arm" * rng.randrange(0, 4) + f"/imcic_controller {sec}.{ns:09d}"
        f = Float64MultiArray(layout=MultiArrayLayout(dim=[MultiArrayDimension(label=label, size=2, stride=2)]))
        f.data = v[:2]
        cases.append((write_labelled_float64_array(label, (v[0], v[1])), f))
        # The simulator's markers (sim_node.markers): a fresh array per case, `update` fills it in.
        arm = ArmMarkers((rng.uniform(0.1, 1.0), rng.uniform(0.1, 1.0)), rng.uniform(-1.0, 1.0))
        q = (rng.uniform(-4.0, 4.0), rng.uniform(-4.0, 4.0))
        force = (0.0, 0.0) if rng.random() < 0.3 else (rng.uniform(-500, 500), rng.uniform(-500, 500))
        ref = None if rng.random() < 0.3 else (rng.uniform(-1, 1), rng.uniform(-1, 1))
        raw = arm.write(sec, ns, q, force, ref)
        stamp = Time(sec=sec, nanosec=ns)
        cases.append((raw, arm.update(stamp, q, force, ref)))
    return cases


def test_written_messages_decode_to_the_same_message_in_rclpy_and_in_rosbags() -> None:
    from rclpy.serialization import deserialize_message

    from imcic_ros.bags.writer import typestore

    store = typestore()
    for raw, msg in _written_cases():
        cls = type(msg)
        # rclpy's own bytes of the message as the reference: a float32 field (the markers'
        # colours) holds a Python float until it is serialised.
        assert deserialize_message(raw, cls) == deserialize_message(serialize_message(msg), cls), cls.__name__
        # rosbags insists that the payload ends where the message does: what rclpy's publish
        # puts on the wire (serialize_message may add up to 4 bytes of padding at the end).
        store.deserialize_cdr(raw, f"{cls.__module__.split('.')[0]}/msg/{cls.__name__}")
        assert 0 <= len(serialize_message(msg)) - len(raw) < 8


def test_written_state_and_command_read_back_with_the_readers() -> None:
    from imcic_ros.wire import JointStateWriter, read_labelled_float64_array, write_labelled_float64_array

    raw = JointStateWriter(("joint1", "joint2")).write(3, 4, (0.1, 0.2), (0.3, 0.4), (0.5, 0.6))
    assert read_joint_state(raw) == JointStateSample(3, 4, ("joint1", "joint2"), (0.1, 0.2), (0.3, 0.4), (0.5, 0.6))
    assert read_labelled_float64_array(write_labelled_float64_array("/c 1.000000002", (1.5, -2.5))) == (
        ("/c 1.000000002",),
        (1.5, -2.5),
    )


@pytest.mark.parametrize("task_ns", [0, 1_500_000_000, -2_250_000_000])
def test_the_reference_carries_the_task_time_in_its_time_from_start(task_ns: int) -> None:
    from rclpy.serialization import deserialize_message

    raw = ReferenceWriter(("x", "y"), "base_link").write(7, 999_000_000, (0.3, 0.25), (0.1, 0.0), (0.0, 2.0), task_ns)
    msg = deserialize_message(raw, JointTrajectory)
    duration = msg.points[0].time_from_start
    assert duration.sec * 1_000_000_000 + duration.nanosec == task_ns
    for _ in range(2):  # field by field, then through the learned layout
        assert read_reference(raw).task_ns == task_ns == ReferenceSample.of(msg).task_ns
