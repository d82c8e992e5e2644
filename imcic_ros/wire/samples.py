"""What the readers of `imcic_ros.wire` give: the fields of the loop's messages as NamedTuples
(each also made from a deserialized message, rclpy's or rosbags', for the fallback to their
deserializers), and the errors of a payload that cannot be read.
"""

from __future__ import annotations

from typing import Any, NamedTuple

from imcic_ros.errors import ImcicError

__all__ = ["JointStateSample", "ReferenceSample", "UnsupportedEncoding", "WireError", "WrenchSample"]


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
    """geometry_msgs/WrenchStamped: stamp (sec, nanosec), force (x, y, z), N, torque (x, y, z),
    N·m, and the header's frame_id."""

    sec: int
    nanosec: int
    force: tuple[float, float, float]
    torque: tuple[float, float, float] = (0.0, 0.0, 0.0)
    frame_id: str = ""

    @classmethod
    def of(cls, msg: Any) -> WrenchSample:
        """The same from a deserialized geometry_msgs/WrenchStamped (rclpy's or rosbags')."""
        stamp, f, m = msg.header.stamp, msg.wrench.force, msg.wrench.torque
        return cls(int(stamp.sec), int(stamp.nanosec), (float(f.x), float(f.y), float(f.z)),
                   (float(m.x), float(m.y), float(m.z)), str(msg.header.frame_id))


class ReferenceSample(NamedTuple):
    """trajectory_msgs/JointTrajectory as the controller's reference: stamp (sec, nanosec) and
    its first point's positions, velocities and accelerations (x_d, ẋ_d, ẍ_d), each as read."""

    sec: int
    nanosec: int
    positions: tuple[float, ...]
    velocities: tuple[float, ...]
    accelerations: tuple[float, ...]
    #: the first point's time_from_start, ns: the task time of the controller's reference
    task_ns: int = 0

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
            int(p.time_from_start.sec) * 1_000_000_000 + int(p.time_from_start.nanosec),
        )
