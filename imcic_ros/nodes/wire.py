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
from typing import Any, NamedTuple

from imcic_ros.errors import ImcicError

__all__ = [
    "JointStateSample",
    "UnsupportedEncoding",
    "WireError",
    "WrenchSample",
    "read_float64_array",
    "read_joint_state",
    "read_labelled_float64_array",
    "read_wrench_stamped",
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


def read_joint_state(raw: bytes) -> JointStateSample:
    """The fields of a serialized sensor_msgs/msg/JointState."""
    r = _Reader(raw)
    sec, nanosec = r.stamp()
    r.string()  # header.frame_id
    name = r.strings()
    position = r.doubles()
    velocity = r.doubles()
    effort = r.doubles()
    return JointStateSample(sec, nanosec, name, position, velocity, effort)


def read_wrench_stamped(raw: bytes) -> WrenchSample:
    """Stamp and force of a serialized geometry_msgs/msg/WrenchStamped."""
    r = _Reader(raw)
    sec, nanosec = r.stamp()
    r.string()  # header.frame_id
    fx, fy, fz, _tx, _ty, _tz = r.doubles(6)  # wrench.force, wrench.torque
    return WrenchSample(sec, nanosec, (fx, fy, fz))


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
