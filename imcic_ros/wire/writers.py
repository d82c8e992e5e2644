"""The loop's messages written as CDR bytes for `Publisher.publish(bytes)`.

rclpy's own conversion of a message object to C costs 20-30 µs per publish here, these 1-3 µs.
Little endian plain CDR, byte for byte what rclpy's publish puts on the wire (padding as zeros),
which rclpy and rosbags read back (test/test_wire.py); rclpy.serialization.serialize_message
pads the end of some payloads to 8 bytes, which rosbags' strict reader refuses.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from typing import Any

__all__ = [
    "ClockWriter",
    "JointStateWriter",
    "MarkerArrayWriter",
    "ReferenceWriter",
    "Vector3StampedWriter",
    "WrenchStampedWriter",
    "write_labelled_float64_array",
]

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

    def write(self, sec: int, nanosec: int, x: Any, dx: Any, ddx: Any, task_ns: int = 0) -> bytes:
        """The message; `task_ns` is the point's time_from_start."""
        task_sec, task_nanosec = divmod(task_ns, 1_000_000_000)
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


def write_labelled_float64_array(label: str, data: Sequence[float]) -> bytes:
    """std_msgs/Float64MultiArray of the values `data` (the planar arm's two, or one per joint)
    with one dimension labelled `label` (size and stride len(data), data_offset 0): the
    controller's command (interface.command_label)."""
    text = label.encode() + b"\0"
    n, k = len(text), len(data)
    pad = -(8 + n) % 4  # after the dim count and the label's length (4 + 4 bytes)
    after = 8 + n + pad + 12 + 4  # size, stride, data_offset, data length
    pad8 = -after % 8  # the doubles are 8-aligned
    return struct.pack(f"<4sII{n}s{pad}xIIII{pad8}x{k}d", _LE_CDR, 1, n, text, k, k, 0, k, *data)
