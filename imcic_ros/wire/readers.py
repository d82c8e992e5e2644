"""The loop's messages read straight from their serialized (CDR) bytes.

rosbags' deserializer is not used: it insists that the payload ends exactly where the message
does, and rclpy pads some payloads (a JointState without efforts ends in 4 stray bytes), which
it then rejects.

What is read: the plain CDR (XCDR1) that ROS 2 middlewares put on the wire, little- or
big-endian, with its 4-byte encapsulation header; alignment of each primitive to its own size,
counted from the end of that header. Anything else (XCDR2 encodings, a truncated or otherwise
malformed payload) raises `WireError` and changes nothing; `UnsupportedEncoding`, its subclass,
tells the caller to fall back to rclpy's own deserialization, which handles every encoding.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from typing import Any

from imcic_ros.wire.samples import JointStateSample, ReferenceSample, UnsupportedEncoding, WireError, WrenchSample

__all__ = [
    "JOINT_STATE_LAYOUTS",
    "REFERENCE_LAYOUTS",
    "WRENCH_LAYOUTS",
    "Layouts",
    "read_float64_array",
    "read_joint_state",
    "read_labelled_float64_array",
    "read_reference",
    "read_stamp_ns",
    "read_wrench_stamped",
]

_HEADER = 4  # encapsulation: 2 bytes kind, 2 bytes options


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


class Layouts:
    """Where the numbers are in payloads of one message type that repeat their variable parts.

    A simulator sends the same frame id and joint names, and as many values, at every step: its
    payloads differ only in their numbers. Once one payload is read field by field, its layout
    (the offsets of the stamp and of every double) holds for any later payload of the same
    length and encapsulation whose variable-length parts (strings, sequence lengths) are the
    same bytes: those alone decide every offset. Such a payload is read with one
    `struct.unpack_from` (~2 µs instead of ~25 µs for a JointState). Anything else is read
    field by field (and its layout learned, LIMIT layouts at most, the oldest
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

    def forget(self) -> None:
        """Forget every layout learned: the next payloads are read field by field."""
        self._known.clear()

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
    values' run into `blocks`, as `Layouts.learn` takes them."""
    values = []
    for _ in range(count):
        n = r.u32()
        parts.append((r.pos - 4, 4))
        values.append(r.doubles(n))
        blocks.append((r.pos - 8 * n, n))
    return values


#: The layouts learned of each message type read.
JOINT_STATE_LAYOUTS = Layouts()
WRENCH_LAYOUTS = Layouts()
REFERENCE_LAYOUTS = Layouts()


def read_joint_state(raw: bytes) -> JointStateSample:
    """The fields of a serialized sensor_msgs/msg/JointState."""
    known = JOINT_STATE_LAYOUTS.read(raw)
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
    JOINT_STATE_LAYOUTS.learn(r, parts, blocks, (name, len(values[0]), len(values[1])))
    return JointStateSample(sec, nanosec, name, *values)


def read_wrench_stamped(raw: bytes) -> WrenchSample:
    """Stamp, force, torque and frame of a serialized geometry_msgs/msg/WrenchStamped."""
    known = WRENCH_LAYOUTS.read(raw)
    if known is not None:
        v, frame = known
        return WrenchSample(v[0], v[1], (v[2], v[3], v[4]), (v[5], v[6], v[7]), frame)
    r = _Reader(raw)
    sec, nanosec = r.stamp()
    frame = r.string()  # header.frame_id
    frame_end = r.pos
    fx, fy, fz, tx, ty, tz = r.doubles(6)  # wrench.force, wrench.torque
    WRENCH_LAYOUTS.learn(r, [(_HEADER + 8, frame_end - _HEADER - 8)], [(r.pos - 48, 6)], frame)
    return WrenchSample(sec, nanosec, (fx, fy, fz), (tx, ty, tz), frame)


def read_reference(raw: bytes) -> ReferenceSample:
    """Stamp and first point of a serialized trajectory_msgs/msg/JointTrajectory (the
    controller's /imcic/reference); WireError for one without points."""
    known = REFERENCE_LAYOUTS.read(raw)
    if known is not None:
        v, (n_pos, n_vel, at) = known
        acc = 2 + n_pos + n_vel
        sec, nanosec = struct.unpack_from(("<" if raw[1] == 1 else ">") + "iI", raw, at)
        return ReferenceSample(v[0], v[1], v[2 : 2 + n_pos], v[2 + n_pos : acc], v[acc:], sec * 1_000_000_000 + nanosec)
    r = _Reader(raw)
    sec, nanosec = r.stamp()
    r.string()  # header.frame_id
    r.strings()  # joint_names
    if r.u32() == 0:
        raise WireError("a JointTrajectory without points")
    parts: list[tuple[int, int]] = [(_HEADER + 8, r.pos - _HEADER - 8)]  # frame id, names, point count
    blocks: list[tuple[int, int]] = []
    values = _double_sequences(r, 3, parts, blocks)  # the first point's positions, velocities, accelerations
    r._align(4)
    parts.append((r.pos, 4))  # the first point's effort count: it moves time_from_start
    r.doubles()  # the first point's efforts
    r._align(4)
    at = r.pos  # the first point's time_from_start
    task_sec, task_nanosec = r.stamp()
    REFERENCE_LAYOUTS.learn(r, parts, blocks, (len(values[0]), len(values[1]), at))
    positions, velocities, accelerations = values
    return ReferenceSample(sec, nanosec, positions, velocities, accelerations, task_sec * 1_000_000_000 + task_nanosec)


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
