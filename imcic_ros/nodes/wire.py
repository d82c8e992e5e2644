"""The few messages of the 1 kHz loop read straight from their serialized (CDR) bytes.

Why: rclpy turns every received message into objects of the generated Python message classes,
nested ones included: on these machines 43 µs for a WrenchStamped, 30 µs for a JointState and
17 µs for a Float64MultiArray, more than the impedance law itself. Read from the raw bytes of a
`raw=True` subscription with `struct` the same fields take 1–6 µs. rosbags' deserializer is not
used: it insists that the payload ends exactly where the message does, and rclpy pads some
payloads (a JointState without efforts ends in 4 stray bytes), which it then rejects.

What is read: the plain CDR (XCDR1) that ROS 2 middlewares put on the wire, little- or
big-endian, with its 4-byte encapsulation header; alignment of each primitive to its own size,
counted from the end of that header. Anything else (XCDR2 encodings, a truncated or otherwise
malformed payload) raises `WireError` and changes nothing; `UnsupportedEncoding`, its subclass,
tells the caller to fall back to rclpy's own deserialization, which handles every encoding.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from typing import Any, NamedTuple

from imcic_ros.errors import ImcicError

__all__ = [
    "ClockWriter",
    "JointStateSample",
    "JointStateWriter",
    "MarkerArrayWriter",
    "ReferenceSample",
    "ReferenceWriter",
    "UnsupportedEncoding",
    "Vector3StampedWriter",
    "WireError",
    "WrenchSample",
    "WrenchStampedWriter",
    "read_float64_array",
    "read_joint_state",
    "read_labelled_float64_array",
    "read_reference",
    "read_stamp_ns",
    "read_wrench_stamped",
    "write_labelled_float64_array",
]

_HEADER = 4  # encapsulation: 2 bytes kind, 2 bytes options


class WireError(ImcicError, ValueError):
    """The bytes are not a well-formed message of the expected type."""


class UnsupportedEncoding(WireError):
    """A valid payload in an encoding this module does not read (decode it with rclpy)."""


class JointStateSample(NamedTuple):
    """sensor_msgs/JointState: stamp (sec, nanosec), names, positions (rad), velocities (rad/s)
    and efforts (N·m), each as read."""

    sec: int
    nanosec: int
    name: tuple[str, ...]
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...]

    @classmethod
    def of(cls, msg: Any) -> JointStateSample:
        """The same from a deserialized sensor_msgs/JointState (rclpy's or rosbags')."""
        stamp = msg.header.stamp
        return cls(
            int(stamp.sec),
            int(stamp.nanosec),
            tuple(str(n) for n in msg.name),
            tuple(float(v) for v in msg.position),
            tuple(float(v) for v in msg.velocity),
            tuple(float(v) for v in msg.effort),
        )


class WrenchSample(NamedTuple):
    """geometry_msgs/WrenchStamped: stamp (sec, nanosec) and force (x, y, z), N."""

    sec: int
    nanosec: int
    force: tuple[float, float, float]

    @classmethod
    def of(cls, msg: Any) -> WrenchSample:
        """The same from a deserialized geometry_msgs/WrenchStamped (rclpy's or rosbags')."""
        stamp, f = msg.header.stamp, msg.wrench.force
        return cls(int(stamp.sec), int(stamp.nanosec), (float(f.x), float(f.y), float(f.z)))


class ReferenceSample(NamedTuple):
    """trajectory_msgs/JointTrajectory as the controller's reference: stamp (sec, nanosec) and
    its first point's positions, velocities and accelerations (x_d, ẋ_d, ẍ_d), each as read."""

    sec: int
    nanosec: int
    positions: tuple[float, ...]
    velocities: tuple[float, ...]
    accelerations: tuple[float, ...]
    #: the last point's time_from_start, ns: the task time of the controller's reference
    task_ns: int | None = None

    @classmethod
    def of(cls, msg: Any) -> ReferenceSample:
        """The same from a deserialized trajectory_msgs/JointTrajectory (rclpy's or rosbags')."""
        if not len(msg.points):
            raise WireError("a JointTrajectory without points")
        stamp, p = msg.header.stamp, msg.points[0]
        return cls(
            int(stamp.sec),
            int(stamp.nanosec),
            tuple(float(v) for v in p.positions),
            tuple(float(v) for v in p.velocities),
            tuple(float(v) for v in p.accelerations),
            int(msg.points[-1].time_from_start.sec) * 1_000_000_000 + int(msg.points[-1].time_from_start.nanosec),
        )


class _Reader:
    """A cursor over one CDR payload."""

    __slots__ = ("buf", "end", "pos", "prefix")

    def __init__(self, buf: bytes) -> None:
        if len(buf) < _HEADER or buf[0] != 0:
            raise WireError(f"not a CDR payload ({len(buf)} bytes)")
        if buf[1] not in (0, 1):
            raise UnsupportedEncoding(f"encapsulation {buf[:2].hex()} is not plain CDR")
        self.buf, self.pos, self.end = buf, _HEADER, len(buf)
        self.prefix = "<" if buf[1] == 1 else ">"

    def _align(self, size: int) -> None:
        self.pos += -(self.pos - _HEADER) % size

    def _take(self, fmt: str, size: int, align: int) -> tuple[Any, ...]:
        self._align(align)
        start = self.pos
        self.pos += size
        if self.pos > self.end:
            raise WireError(f"payload ends at byte {self.end}, a field needs bytes {start}..{self.pos}")
        return struct.unpack_from(self.prefix + fmt, self.buf, start)

    def u32(self) -> int:
        (v,) = self._take("I", 4, 4)
        return int(v)

    def stamp(self) -> tuple[int, int]:
        sec, nanosec = self._take("iI", 8, 4)
        return int(sec), int(nanosec)

    def string(self) -> str:
        n = self.u32()
        if n == 0 or self.pos + n > self.end or self.buf[self.pos + n - 1] != 0:
            raise WireError(f"malformed string of length {n} at byte {self.pos}")
        s = self.buf[self.pos : self.pos + n - 1]
        self.pos += n
        try:
            return s.decode()
        except UnicodeDecodeError as err:
            raise WireError(f"string at byte {self.pos - n} is not UTF-8") from err

    def strings(self) -> tuple[str, ...]:
        n = self.u32()
        if n > self.end:  # each string needs at least 5 bytes: never more than the payload
            raise WireError(f"a sequence of {n} strings in {self.end} bytes")
        return tuple(self.string() for _ in range(n))

    def doubles(self, count: int | None = None) -> tuple[float, ...]:
        n = self.u32() if count is None else count
        if n == 0:
            return ()
        if 8 * n > self.end:
            raise WireError(f"a sequence of {n} doubles in {self.end} bytes")
        return self._take(f"{n}d", 8 * n, 8)


class _Layouts:
    """Where the numbers are in payloads of one message type that repeat their variable parts.

    A simulator sends the same frame id and joint names, and as many values, at every step: its
    payloads differ only in their numbers. Once one payload is read field by field, its layout
    (the offsets of the stamp and of every double) holds for any later payload of the same
    length and encapsulation whose variable-length parts (strings, sequence lengths) are the
    same bytes: those alone decide every offset. Such a payload is read with one
    `struct.unpack_from` (~2 µs instead of ~25 µs for a JointState). Anything else is read
    field by field as before (and its layout learned, LIMIT layouts at most, the oldest
    forgotten), so what is read never depends on the cache (test/test_wire.py)."""

    LIMIT = 8

    def __init__(self) -> None:
        self._known: dict[tuple[int, bytes], tuple[tuple[tuple[int, bytes], ...], struct.Struct, Any]] = {}

    def read(self, raw: bytes) -> tuple[tuple[Any, ...], Any] | None:
        """(the stamp and the doubles in order, the layout's extra) or None if no layout fits."""
        known = self._known.get((len(raw), bytes(raw[:2])))
        if known is None:
            return None
        checks, packer, extra = known
        for offset, expected in checks:
            if raw[offset : offset + len(expected)] != expected:
                return None
        return packer.unpack_from(raw, _HEADER), extra

    def learn(
        self, r: _Reader, parts: Sequence[tuple[int, int]], blocks: Sequence[tuple[int, int]], extra: Any
    ) -> None:
        """Remember the layout of the payload `r` has just read: `parts` (offset, length) are its
        variable-length parts, `blocks` (offset, count) its runs of doubles, after the stamp."""
        raw = r.buf
        fmt, pos = r.prefix + "iI", _HEADER + 8
        for offset, count in blocks:
            if count:
                fmt += f"{offset - pos}x{count}d"
                pos = offset + 8 * count
        checks = tuple((offset, bytes(raw[offset : offset + length])) for offset, length in parts)
        while self._known and len(self._known) >= self.LIMIT:
            del self._known[next(iter(self._known))]
        self._known[(len(raw), bytes(raw[:2]))] = (checks, struct.Struct(fmt), extra)


def _double_sequences(
    r: _Reader, count: int, parts: list[tuple[int, int]], blocks: list[tuple[int, int]]
) -> list[tuple[float, ...]]:
    """`count` sequences of doubles read in turn; each one's length goes into `parts` and its
    values' run into `blocks`, as `_Layouts.learn` takes them."""
    values = []
    for _ in range(count):
        n = r.u32()
        parts.append((r.pos - 4, 4))
        values.append(r.doubles(n))
        blocks.append((r.pos - 8 * n, n))
    return values


_JOINT_STATES = _Layouts()
_WRENCHES = _Layouts()
_REFERENCES = _Layouts()


def read_joint_state(raw: bytes) -> JointStateSample:
    """The fields of a serialized sensor_msgs/msg/JointState."""
    known = _JOINT_STATES.read(raw)
    if known is not None:
        v, (name, n_pos, n_vel) = known
        vel_end = 2 + n_pos + n_vel
        return JointStateSample(v[0], v[1], name, v[2 : 2 + n_pos], v[2 + n_pos : vel_end], v[vel_end:])
    r = _Reader(raw)
    sec, nanosec = r.stamp()
    r.string()  # header.frame_id
    name = r.strings()
    parts: list[tuple[int, int]] = [(_HEADER + 8, r.pos - _HEADER - 8)]  # frame id and names
    blocks: list[tuple[int, int]] = []
    values = _double_sequences(r, 3, parts, blocks)  # position, velocity, effort
    _JOINT_STATES.learn(r, parts, blocks, (name, len(values[0]), len(values[1])))
    return JointStateSample(sec, nanosec, name, *values)


def read_wrench_stamped(raw: bytes) -> WrenchSample:
    """Stamp and force of a serialized geometry_msgs/msg/WrenchStamped."""
    known = _WRENCHES.read(raw)
    if known is not None:
        v, _ = known
        return WrenchSample(v[0], v[1], (v[2], v[3], v[4]))
    r = _Reader(raw)
    sec, nanosec = r.stamp()
    r.string()  # header.frame_id
    frame_end = r.pos
    fx, fy, fz, _tx, _ty, _tz = r.doubles(6)  # wrench.force, wrench.torque
    _WRENCHES.learn(r, [(_HEADER + 8, frame_end - _HEADER - 8)], [(r.pos - 48, 6)], None)
    return WrenchSample(sec, nanosec, (fx, fy, fz))


def read_reference(raw: bytes) -> ReferenceSample:
    """Stamp and first point of a serialized trajectory_msgs/msg/JointTrajectory (the
    controller's /imcic/reference); WireError for one without points."""
    known = _REFERENCES.read(raw)
    if known is not None:
        v, (n_pos, n_vel) = known
        acc = 2 + n_pos + n_vel
        return ReferenceSample(v[0], v[1], v[2 : 2 + n_pos], v[2 + n_pos : acc], v[acc:], _last_duration_ns(raw))
    r = _Reader(raw)
    sec, nanosec = r.stamp()
    r.string()  # header.frame_id
    r.strings()  # joint_names
    if r.u32() == 0:
        raise WireError("a JointTrajectory without points")
    parts: list[tuple[int, int]] = [(_HEADER + 8, r.pos - _HEADER - 8)]  # frame id, names, point count
    blocks: list[tuple[int, int]] = []
    values = _double_sequences(r, 3, parts, blocks)  # the first point's positions, velocities, accelerations
    _REFERENCES.learn(r, parts, blocks, (len(values[0]), len(values[1])))
    positions, velocities, accelerations = values
    return ReferenceSample(sec, nanosec, positions, velocities, accelerations, _last_duration_ns(raw))


def _last_duration_ns(raw: bytes) -> int:
    """A JointTrajectory's last point's time_from_start, ns: its last 8 bytes (int32 sec,
    uint32 nanosec, 4-aligned), before the padding that the encapsulation options count."""
    end = len(raw) - (raw[3] & 3)
    sec, nanosec = struct.unpack_from("<iI" if raw[1] & 1 else ">iI", raw, end - 8)
    return sec * 1_000_000_000 + nanosec


def read_stamp_ns(raw: bytes) -> int:
    """The Time a serialized message starts with, in ns: a rosgraph_msgs/msg/Clock's time, or
    the header.stamp of a stamped message (JointTrajectory, JointState, ...)."""
    sec, nanosec = _Reader(raw).stamp()
    return sec * 1_000_000_000 + nanosec


def read_float64_array(raw: bytes) -> tuple[float, ...]:
    """The data of a serialized std_msgs/msg/Float64MultiArray (its layout is skipped)."""
    return read_labelled_float64_array(raw)[1]


def read_labelled_float64_array(raw: bytes) -> tuple[tuple[str, ...], tuple[float, ...]]:
    """(the labels of layout.dim, the data) of a serialized std_msgs/msg/Float64MultiArray."""
    r = _Reader(raw)
    labels = []
    for _ in range(r.u32()):  # layout.dim: label, size, stride
        labels.append(r.string())
        r.u32()
        r.u32()
    r.u32()  # layout.data_offset
    return tuple(labels), r.doubles()


# ---- writing ----------------------------------------------------------------------------
# The same loop's messages written as CDR bytes for `Publisher.publish(bytes)`: rclpy's own
# conversion of a message object to C costs 20-30 µs per publish here, these 1-3 µs. Little
# endian plain CDR, byte for byte what rclpy's publish puts on the wire (padding as zeros), which
# rclpy and rosbags read back (test/test_wire.py); rclpy.serialization.serialize_message pads
# the end of some payloads to 8 bytes, which rosbags' strict reader refuses.

_LE_CDR = b"\x00\x01\x00\x00"


class _Layout:
    """A message layout fixed but for some primitive fields, compiled into one struct.Struct:
    constant parts (frame ids, joint names, sequence lengths) are packed from a template, the
    variable ones filled in at each `pack`."""

    def __init__(self) -> None:
        self.fmt = ["<4s"]
        self.args: list[Any] = [_LE_CDR]
        self.slots: list[int] = []
        self.pos = 0  # bytes after the encapsulation header: alignment counts from there

    def _align(self, size: int) -> None:
        pad = -self.pos % size
        if pad:
            self.fmt.append(f"{pad}x")
            self.pos += pad

    def const(self, code: str, value: Any, size: int) -> _Layout:
        self._align(size)
        self.fmt.append(code)
        self.args.append(value)
        self.pos += size
        return self

    def string(self, text: str) -> _Layout:
        data = text.encode() + b"\0"
        self.const("I", len(data), 4)
        self.fmt.append(f"{len(data)}s")
        self.args.append(data)
        self.pos += len(data)
        return self

    def var(self, code: str, size: int, count: int = 1) -> _Layout:
        self._align(size)
        for _ in range(count):
            self.fmt.append(code)
            self.slots.append(len(self.args))
            self.args.append(0)
            self.pos += size
        return self

    def header(self, frame_id: str) -> _Layout:
        return self.var("i", 4).var("I", 4).string(frame_id)

    def doubles(self, count: int) -> _Layout:
        """A float64[] of `count` values: its length, then the values."""
        return self.const("I", count, 4).var("d", 8, count)

    def compile(self) -> _Packer:
        return _Packer(struct.Struct("".join(self.fmt)), self.args, self.slots)


class _Packer:
    __slots__ = ("args", "slots", "struct")

    def __init__(self, compiled: struct.Struct, args: list[Any], slots: list[int]) -> None:
        self.struct, self.args, self.slots = compiled, list(args), slots

    def pack(self, *values: Any) -> bytes:
        args = self.args
        for i, v in zip(self.slots, values):
            args[i] = v
        return self.struct.pack(*args)


class JointStateWriter:
    """sensor_msgs/JointState with fixed joint names, frame id and two values per array."""

    def __init__(self, names: tuple[str, ...], frame_id: str = "") -> None:
        n = len(names)
        layout = _Layout().header(frame_id).const("I", n, 4)
        for name in names:
            layout.string(name)
        self._packer = layout.doubles(n).doubles(n).doubles(n).compile()

    def write(self, sec: int, nanosec: int, position: Any, velocity: Any, effort: Any) -> bytes:
        return self._packer.pack(sec, nanosec, *position, *velocity, *effort)


class WrenchStampedWriter:
    """geometry_msgs/WrenchStamped: force and torque (x, y, z) in `frame_id`."""

    def __init__(self, frame_id: str) -> None:
        self._packer = _Layout().header(frame_id).var("d", 8, 6).compile()

    def write(self, sec: int, nanosec: int, force: Any, torque: Any = (0.0, 0.0, 0.0)) -> bytes:
        return self._packer.pack(sec, nanosec, *force, *torque)


class Vector3StampedWriter:
    """geometry_msgs/Vector3Stamped in `frame_id`."""

    def __init__(self, frame_id: str) -> None:
        self._packer = _Layout().header(frame_id).var("d", 8, 3).compile()

    def write(self, sec: int, nanosec: int, vector: Any) -> bytes:
        return self._packer.pack(sec, nanosec, *vector)


class ClockWriter:
    """rosgraph_msgs/Clock."""

    def __init__(self) -> None:
        self._packer = _Layout().var("i", 4).var("I", 4).compile()

    def write(self, sec: int, nanosec: int) -> bytes:
        return self._packer.pack(sec, nanosec)


class ReferenceWriter:
    """trajectory_msgs/JointTrajectory of one point: positions, velocities, accelerations of
    the named joints (no efforts), in `frame_id`; its time_from_start is the task time (ns)."""

    def __init__(self, joint_names: tuple[str, ...], frame_id: str) -> None:
        n = len(joint_names)
        layout = _Layout().header(frame_id).const("I", n, 4)
        for name in joint_names:
            layout.string(name)
        layout.const("I", 1, 4).doubles(n).doubles(n).doubles(n).const("I", 0, 4)  # one point; no effort
        self._packer = layout.var("i", 4).var("I", 4).compile()  # time_from_start

    def write(self, sec: int, nanosec: int, x: Any, dx: Any, ddx: Any, task_ns: int | None = None) -> bytes:
        """The message; `task_ns` (default: the stamp itself) is the point's time_from_start."""
        task_sec, task_nanosec = divmod(sec * 1_000_000_000 + nanosec if task_ns is None else task_ns, 1_000_000_000)
        return self._packer.pack(sec, nanosec, *x, *dx, *ddx, task_sec, task_nanosec)


class MarkerArrayWriter:
    """visualization_msgs/MarkerArray whose markers keep everything of `template` (a sequence
    of rclpy Marker objects: frame, ns, id, type, orientation, scale, colour, lifetime, the
    number of points) but what `write` gives: the stamp, and per marker its action, its pose's
    position and its points. rclpy's conversion of the simulator's six markers costs ~400 µs,
    in the simulator's 1 kHz loop and holding the GIL that the command's callback waits for;
    this is a few µs. Markers with per-point colours, UV coordinates or data are not kept."""

    def __init__(self, template: Sequence[Any]) -> None:
        layout = _Layout().const("I", len(template), 4)
        self.points = []
        for m in template:
            if m.colors or m.uv_coordinates or m.texture.data or m.mesh_file.data:
                raise ValueError(f"marker {m.ns!r}: colours, UV coordinates or data are not supported")
            layout.header(m.header.frame_id).string(m.ns).const("i", m.id, 4).const("i", m.type, 4)
            layout.var("i", 4).var("d", 8, 3)  # action, pose.position
            o, sc, c = m.pose.orientation, m.scale, m.color
            for v in (o.x, o.y, o.z, o.w, sc.x, sc.y, sc.z):
                layout.const("d", v, 8)
            for v in (c.r, c.g, c.b, c.a):
                layout.const("f", v, 4)
            layout.const("i", m.lifetime.sec, 4).const("I", m.lifetime.nanosec, 4).const("?", m.frame_locked, 1)
            n = len(m.points)
            self.points.append(n)
            layout.const("I", n, 4)
            if n:
                layout.var("d", 8, 3 * n)
            layout.const("I", 0, 4).string(m.texture_resource)  # colors[], texture_resource
            t = m.texture  # sensor_msgs/CompressedImage: header, format, data[]
            layout.const("i", t.header.stamp.sec, 4).const("I", t.header.stamp.nanosec, 4).string(t.header.frame_id)
            layout.string(t.format).const("I", 0, 4)
            layout.const("I", 0, 4).string(m.text).string(m.mesh_resource)  # uv_coordinates[], text, mesh
            layout.string(m.mesh_file.filename).const("I", 0, 4).const("?", m.mesh_use_embedded_materials, 1)
        self._packer = layout.compile()

    def write(self, sec: int, nanosec: int, markers: Sequence[tuple[int, Any, Any]]) -> bytes:
        """`markers`: per marker of the template, (action, (x, y, z) of its pose, its points as
        (x, y, z) each, as many as the template's)."""
        values: list[Any] = []
        for (action, position, points), n in zip(markers, self.points):
            if len(points) != n:
                raise ValueError(f"{len(points)} points where the template has {n}")
            values += (sec, nanosec, action, *position)
            for point in points:
                values += point
        return self._packer.pack(*values)


def write_labelled_float64_array(label: str, data: tuple[float, float]) -> bytes:
    """std_msgs/Float64MultiArray of two values with one dimension labelled `label` (size 2,
    stride 2, data_offset 0): the controller's command (interface.command_label)."""
    text = label.encode() + b"\0"
    n = len(text)
    pad = -(8 + n) % 4  # after the dim count and the label's length (4 + 4 bytes)
    after = 8 + n + pad + 12 + 4  # size, stride, data_offset, data length
    pad8 = -after % 8  # the doubles are 8-aligned
    return struct.pack(f"<4sII{n}s{pad}xIIII{pad8}x2d", _LE_CDR, 1, n, text, 2, 2, 0, len(data), data[0], data[1])
