"""What the simulator draws on `/imcic/markers` (visualization_msgs/MarkerArray) for Foxglove's
3D panel or RViz: the links, the joints, the wall, the tip, the reference point and the F_e
arrow, in frame base_link, stamped with sim time. One array every MARKER_PERIOD_S of sim
time (50 Hz): enough to watch, and a few µs a control period on average.

Namespaces (`ns`) name the parts, so a plot can pick one out, e.g. the tip's x in Foxglove:
`/imcic/markers.markers[:]{ns=="tip"}.pose.position.x`.
"""

from __future__ import annotations

import math
from typing import Any

import rclpy
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import ColorRGBA
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import Marker, MarkerArray

from imcic_ros.interface import BASE_FRAME, FORCE_ARROW_M_PER_N, MARKERS, REFERENCE
from imcic_ros.nodes.qos import QOS
from imcic_ros.wire import MarkerArrayWriter

__all__ = ["MARKER_PERIOD_S", "ArmMarkers", "MarkerPublisher", "UrdfMarkers"]

MARKER_PERIOD_S = 0.02
WALL_SIZE_M = (1.5, 0.02, 0.3)  # x extent, thickness, height of the drawn wall


def _color(r: float, g: float, b: float, a: float = 1.0) -> ColorRGBA:
    return ColorRGBA(r=r, g=g, b=b, a=a)


def _marker(ns: str, kind: int, color: ColorRGBA, scale: tuple[float, float, float]) -> Marker:
    m = Marker()
    m.header.frame_id = BASE_FRAME
    m.ns, m.id, m.type, m.action = ns, 0, kind, Marker.ADD
    m.pose.orientation.w = 1.0
    m.scale.x, m.scale.y, m.scale.z = scale
    m.color = color
    m.frame_locked = True
    return m


class ArmMarkers:
    """A reusable MarkerArray of the arm and wall; `update` fills in one instant."""

    def __init__(self, link_lengths: tuple[float, float], wall_y: float) -> None:
        self.link_lengths = link_lengths
        self.links = _marker("links", Marker.LINE_STRIP, _color(0.12, 0.47, 0.71), (0.03, 0.0, 0.0))
        self.joints = _marker("joints", Marker.SPHERE_LIST, _color(0.9, 0.9, 0.9), (0.05, 0.05, 0.05))
        self.tip = _marker("tip", Marker.SPHERE, _color(0.12, 0.47, 0.71), (0.03, 0.03, 0.03))
        self.reference = _marker("reference", Marker.SPHERE, _color(0.17, 0.63, 0.17, 0.8), (0.025, 0.025, 0.025))
        self.force = _marker("force", Marker.ARROW, _color(0.84, 0.15, 0.16), (0.01, 0.02, 0.02))
        self.wall = _marker("wall", Marker.CUBE, _color(0.5, 0.5, 0.5, 0.5), WALL_SIZE_M)
        self.wall.pose.position.x = 0.1
        self.wall.pose.position.y = wall_y + WALL_SIZE_M[1] / 2.0
        self.array = MarkerArray(markers=[self.wall, self.links, self.joints, self.tip, self.reference, self.force])
        self.links.points = [Point(), Point(), Point()]  # base, elbow, tip
        self.joints.points = [Point(), Point()]  # base, elbow
        self.force.points = [Point(), Point()]  # tip, arrow head

        self._writer = MarkerArrayWriter(self.array.markers)

    def geometry(
        self, q: tuple[float, float], f_ext: tuple[float, float], reference: tuple[float, float] | None
    ) -> list[tuple[int, tuple[float, float, float], list[tuple[float, float, float]]]]:
        """Per marker of `array` at joint angles `q` (rad), contact force `f_ext` (N) and
        reference point x_d (m): (action, pose position, points)."""
        l1, l2 = self.link_lengths
        elbow = (l1 * math.cos(q[0]), l1 * math.sin(q[0]), 0.0)
        tip = (elbow[0] + l2 * math.cos(q[0] + q[1]), elbow[1] + l2 * math.sin(q[0] + q[1]), 0.0)
        base = (0.0, 0.0, 0.0)
        head = (tip[0] + FORCE_ARROW_M_PER_N * f_ext[0], tip[1] + FORCE_ARROW_M_PER_N * f_ext[1], 0.0)
        # A zero force draws no arrow (a zero-length arrow is drawn as a blob by some viewers).
        force = Marker.ADD if abs(f_ext[0]) + abs(f_ext[1]) > 0.0 else Marker.DELETE
        at = (0.0, 0.0, 0.0) if reference is None else (reference[0], reference[1], 0.0)
        wall = self.wall.pose.position
        return [
            (Marker.ADD, (wall.x, wall.y, wall.z), []),
            (Marker.ADD, base, [base, elbow, tip]),
            (Marker.ADD, base, [base, elbow]),
            (Marker.ADD, tip, []),
            (Marker.ADD if reference is not None else Marker.DELETE, at, []),
            (force, base, [tip, head]),
        ]

    def update(
        self, stamp: Time, q: tuple[float, float], f_ext: tuple[float, float], reference: tuple[float, float] | None
    ) -> MarkerArray:
        """The array at joint angles `q` (rad), contact force `f_ext` (N) and reference point
        x_d (m), as rclpy messages (`write` is the same as bytes)."""
        for m, (action, position, points) in zip(self.array.markers, self.geometry(q, f_ext, reference)):
            m.header.stamp = stamp
            m.action = action
            m.pose.position = Point(x=position[0], y=position[1], z=position[2])
            if points:
                m.points = [Point(x=p[0], y=p[1], z=p[2]) for p in points]
        return self.array

    def write(
        self,
        sec: int,
        nanosec: int,
        q: tuple[float, float],
        f_ext: tuple[float, float],
        reference: tuple[float, float] | None,
    ) -> bytes:
        """`update`'s array as its CDR bytes (imcic_ros.wire.MarkerArrayWriter)."""
        return self._writer.write(sec, nanosec, self.geometry(q, f_ext, reference))


#: The drawn wall plate of a URDF arm: its side (m) and its thickness along the normal (m).
PLATE_SIZE_M, PLATE_THICKNESS_M = 1.0, 0.01


def _z_to(normal: Any) -> tuple[float, float, float, float]:
    """The quaternion (x, y, z, w) that turns the z axis onto the unit vector `normal`."""
    n = [float(v) for v in normal]
    c = max(-1.0, min(1.0, n[2]))
    axis = (-n[1], n[0], 0.0)  # z × n
    norm = math.hypot(axis[0], axis[1])
    if norm < 1e-12:
        return (0.0, 0.0, 0.0, 1.0) if c > 0.0 else (1.0, 0.0, 0.0, 0.0)
    half = math.acos(c) / 2.0
    k = math.sin(half) / norm
    return (axis[0] * k, axis[1] * k, 0.0, math.cos(half))


class UrdfMarkers:
    """The MarkerArray of a URDF arm (`imcic_ros.core.robot.UrdfArm`) in its base frame, the
    planar arm's parts: the links joining the joints' origins from the forward kinematics
    (`UrdfArm.joint_origins`: base, each joint, the tool), the joints, the tool, the reference
    point, the F_e arrow at the tool and the wall, a plate on the plane `wall` (a
    `sim.urdf.contact.WallPlane`; None: no wall drawn)."""

    def __init__(self, arm: Any, wall: Any) -> None:
        self.arm = arm
        frame = arm.base_frame
        n = arm.dof
        self.links = _marker("links", Marker.LINE_STRIP, _color(0.12, 0.47, 0.71), (0.02, 0.0, 0.0))
        self.joints = _marker("joints", Marker.SPHERE_LIST, _color(0.9, 0.9, 0.9), (0.04, 0.04, 0.04))
        self.tip = _marker("tip", Marker.SPHERE, _color(0.12, 0.47, 0.71), (0.03, 0.03, 0.03))
        self.reference = _marker("reference", Marker.SPHERE, _color(0.17, 0.63, 0.17, 0.8), (0.025, 0.025, 0.025))
        self.force = _marker("force", Marker.ARROW, _color(0.84, 0.15, 0.16), (0.01, 0.02, 0.02))
        self.wall = _marker("wall", Marker.CUBE, _color(0.5, 0.5, 0.5, 0.5),
                            (PLATE_SIZE_M, PLATE_SIZE_M, PLATE_THICKNESS_M))
        self._wall_at = (0.0, 0.0, 0.0)
        if wall is not None:
            o = self.wall.pose.orientation
            o.x, o.y, o.z, o.w = _z_to(wall.normal)
            # The plate's top face is the plane: its centre half a thickness inside the wall.
            self._wall_at = tuple(p - 0.5 * PLATE_THICKNESS_M * v for p, v in zip(wall.point, wall.normal))
        self._wall_action = Marker.ADD if wall is not None else Marker.DELETE
        self.array = MarkerArray(markers=[self.wall, self.links, self.joints, self.tip, self.reference, self.force])
        for m in self.array.markers:
            m.header.frame_id = frame
        self.links.points = [Point() for _ in range(n + 2)]  # base, each joint, the tool
        self.joints.points = [Point() for _ in range(n + 1)]  # base, each joint
        self.force.points = [Point(), Point()]  # tool, arrow head
        self._writer = MarkerArrayWriter(self.array.markers)

    def geometry(
        self, q: Any, f_ext: Any, reference: tuple[float, ...] | None
    ) -> list[tuple[int, tuple[float, float, float], list[tuple[float, float, float]]]]:
        """Per marker of `array` at joint positions `q` (n,), contact force `f_ext` (3,) N in the
        base frame and reference point x_d (2 or 3 values, m; z the tool's for 2): (action, pose
        position, points)."""
        chain = [(float(p[0]), float(p[1]), float(p[2])) for p in self.arm.joint_origins(q).tolist()]
        tool, base = chain[-1], chain[0]
        f = [float(v) for v in f_ext[:3]]
        head = tuple(tool[i] + FORCE_ARROW_M_PER_N * f[i] for i in range(3))
        force = Marker.ADD if any(f) else Marker.DELETE
        at = (0.0, 0.0, 0.0)
        if reference is not None:
            at = (reference[0], reference[1], reference[2] if len(reference) > 2 else tool[2])
        return [
            (self._wall_action, self._wall_at, []),
            (Marker.ADD, base, chain),
            (Marker.ADD, base, chain[:-1]),
            (Marker.ADD, tool, []),
            (Marker.ADD if reference is not None else Marker.DELETE, at, []),
            (force, base, [tool, head]),  # type: ignore[list-item]
        ]

    def write(self, sec: int, nanosec: int, q: Any, f_ext: Any, reference: tuple[float, ...] | None) -> bytes:
        """The array at this instant as its CDR bytes (imcic_ros.wire.MarkerArrayWriter)."""
        return self._writer.write(sec, nanosec, self.geometry(q, f_ext, reference))


class MarkerPublisher:
    """The simulator's /imcic/markers: an ArmMarkers array every MARKER_PERIOD_S of sim time.
    Its reference point is the controller's: taken (not spun: no callback at 1 kHz) from a
    best-effort, depth-1 subscription of a helper node that no executor runs, once per array."""

    def __init__(self, node: Node, markers: ArmMarkers | UrdfMarkers, period: float) -> None:
        self.publisher = node.create_publisher(MarkerArray, MARKERS, QOS)
        self._markers = markers
        self._urdf = isinstance(markers, UrdfMarkers)
        self._every = max(1, round(MARKER_PERIOD_S / period))
        self._viz = rclpy.create_node(
            f"{node.get_name()}_viz",
            namespace=node.get_namespace(),
            context=node.context,
            use_global_arguments=False,
            start_parameter_services=False,
            enable_rosout=False,
        )
        latest = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST)
        self._reference_sub = self._viz.create_subscription(JointTrajectory, REFERENCE, lambda msg: None, latest)
        self._reference: tuple[float, ...] | None = None

    def due(self, step: int) -> bool:
        """Is `step` one of every MARKER_PERIOD_S?"""
        return step % self._every == 0

    def at_step(self, step: int, sec: int, nanosec: int, q: Any, f_ext: Any) -> None:
        """Publish the array of this step if it is one of every MARKER_PERIOD_S."""
        if step % self._every:
            return
        sub = self._reference_sub
        while True:  # the newest reference the controller published (depth 1: at most one)
            with sub.handle:
                taken = sub.handle.take_message(sub.msg_type, sub.raw)
            if taken is None:
                break
            points = taken[0].points
            if points and len(points[0].positions) >= 2:
                self._reference = tuple(float(v) for v in points[0].positions[: 3 if self._urdf else 2])
        markers, ref = self._markers, self._reference
        if isinstance(markers, UrdfMarkers):  # the arm's joints and the force in 3-D
            self.publisher.publish(markers.write(sec, nanosec, q, f_ext, ref))
            return
        pose, force = (float(q[0]), float(q[1])), (float(f_ext[0]), float(f_ext[1]))
        self.publisher.publish(markers.write(sec, nanosec, pose, force, None if ref is None else (ref[0], ref[1])))

    def destroy(self) -> None:
        self._viz.destroy_node()
