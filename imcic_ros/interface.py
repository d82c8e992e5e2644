"""The public face of imcic_ros on the ROS graph (docs/interface.md), in one place: node names,
topic names, their message types, joint names, frames and QoS. Plain constants (no ROS
import), so that the ROS-free core, the nodes, the recorder and the bag reader all use the
same names.

Topic names are relative: a node started with `--ros-args -r __ns:=/arm2` publishes
/arm2/joint_states, and a whole experiment moves under a namespace. The clock is the one
exception ROS makes: rclpy's time source always listens on the absolute /clock, so under a
namespace every node also needs `-r /clock:=/arm2/clock` (`clock_remap` gives it, and
`namespace_arguments` both), and the simulator publishes the relative `clock`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from imcic_ros.errors import ParameterError

__all__ = [
    "BASE_FRAME",
    "CLOCK",
    "COMMANDS",
    "CONTROLLER_NODE",
    "FORCE_ARROW_M_PER_N",
    "GROUND_TRUTH",
    "IMPEDANCE_ERROR",
    "IMPEDANCE_ERROR_ROTATIONAL",
    "JOINT_NAMES",
    "JOINT_STATES",
    "LATEST_QOS",
    "MARKERS",
    "MESSAGE_TYPES",
    "NAMESPACE_RULE",
    "PARAMETER_EVENTS",
    "RECORDED_TOPICS",
    "RECORDER_NODE",
    "REFERENCE",
    "ROSOUT",
    "SENSOR_QOS",
    "SIM_NODE",
    "TOOL_FRAME",
    "WRENCH",
    "TopicQos",
    "clock_remap",
    "command_label",
    "namespace_arguments",
    "namespace_of",
    "parse_command_label",
    "qualified",
    "validated_namespace",
]

CONTROLLER_NODE = "imcic_controller"
SIM_NODE = "imcic_sim"
RECORDER_NODE = "imcic_recorder"

JOINT_STATES = "joint_states"
WRENCH = "ft_sensor/wrench"
COMMANDS = "effort_controller/commands"
CLOCK = "clock"
REFERENCE = "imcic/reference"
IMPEDANCE_ERROR = "imcic/impedance_error"
#: σ on a pose's rotational axes rx, ry, rz (N·m); published only with `task.space` pose.
IMPEDANCE_ERROR_ROTATIONAL = "imcic/impedance_error/rotational"
GROUND_TRUTH = "imcic/ground_truth"
MARKERS = "imcic/markers"

#: topic → ROS message type, for every topic of docs/interface.md.
MESSAGE_TYPES: dict[str, str] = {
    JOINT_STATES: "sensor_msgs/msg/JointState",
    WRENCH: "geometry_msgs/msg/WrenchStamped",
    COMMANDS: "std_msgs/msg/Float64MultiArray",
    CLOCK: "rosgraph_msgs/msg/Clock",
    REFERENCE: "trajectory_msgs/msg/JointTrajectory",
    IMPEDANCE_ERROR: "geometry_msgs/msg/Vector3Stamped",
    IMPEDANCE_ERROR_ROTATIONAL: "geometry_msgs/msg/Vector3Stamped",
    GROUND_TRUTH: "sensor_msgs/msg/JointState",
    MARKERS: "visualization_msgs/msg/MarkerArray",
}

#: The graph's own parameter events and log: absolute, one per ROS domain whatever the
#: namespace (a node's events name it fully, e.g. /arm2/imcic_controller).
PARAMETER_EVENTS = "/parameter_events"
ROSOUT = "/rosout"

#: What a run's bag holds by default: every topic above, relative (the recorder resolves them
#: in its own namespace), and the graph's parameter events and log (absolute: they are global).
RECORDED_TOPICS: dict[str, str] = {
    **MESSAGE_TYPES,
    PARAMETER_EVENTS: "rcl_interfaces/msg/ParameterEvent",
    ROSOUT: "rcl_interfaces/msg/Log",
}

JOINT_NAMES = ("joint1", "joint2")
#: How long the F_e arrow is drawn, m per N, in the markers and in `imcic animate`.
FORCE_ARROW_M_PER_N = 0.002
BASE_FRAME = "base_link"
#: The frame of a wrench measured at the tool (the simulator's `sensors.wrench_frame: tool`): the
#: tool link of urdf/imcic_arm.urdf, where ros2_control's F/T sensor publishes too.
TOOL_FRAME = "tool_link"


@dataclass(frozen=True)
class TopicQos:
    """A QoS profile as plain data: history depth and reliability (KEEP_LAST, volatile)."""

    depth: int
    reliable: bool = True


#: What every publisher of the loop offers: reliable, 10,000 deep (a reader that falls behind
#: by up to ten seconds of states catches up instead of losing them; a recorder on a machine
#: loaded by other jobs can fall more than 1,000 messages behind).
SENSOR_QOS = TopicQos(10_000)
#: What the controller reads with: the newest state only (a controller that falls behind
#: skips to it instead of working through stale states).
LATEST_QOS = TopicQos(1)


def qualified(namespace: str, name: str) -> str:
    """The absolute name of the relative `name` in `namespace` ("" or "/" for the root)."""
    ns = "/" + namespace.strip("/") if namespace.strip("/") else ""
    return f"{ns}/{name.lstrip('/')}"


def clock_remap(namespace: str) -> list[str]:
    """The ROS arguments that point a node's time source at the namespace's clock."""
    if not namespace.strip("/"):
        return []
    return ["-r", f"/clock:={qualified(namespace, CLOCK)}"]


_NAMESPACE_TOKEN = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
#: What a namespace may be, in the words of the errors.
NAMESPACE_RULE = (
    "'' or '/' (the root), or /NAME[/NAME...] where each NAME is letters, digits and underscores "
    "and does not start with a digit, e.g. /arm2"
)


def validated_namespace(namespace: str) -> str:
    """`namespace` in the form ROS resolves names with: "" for the root, else "/a/b" (a
    missing leading "/" is added). Raises ParameterError for anything `-r __ns:=` refuses."""
    if not isinstance(namespace, str):
        raise ParameterError(f"namespace must be a string, {NAMESPACE_RULE}; got {namespace!r}")
    if namespace in ("", "/"):
        return ""
    body = namespace[1:] if namespace.startswith("/") else namespace
    bad = [token for token in body.split("/") if not _NAMESPACE_TOKEN.fullmatch(token)]
    if bad:
        what = "an empty name (a doubled or trailing '/')" if "" in bad else f"the name {bad[0]!r}"
        raise ParameterError(f"namespace {namespace!r} has {what}: a namespace is {NAMESPACE_RULE}")
    return "/" + body


def namespace_arguments(namespace: str) -> list[str]:
    """The ROS arguments (after --ros-args) that move a node into `namespace`, its clock
    included: `-r __ns:=/arm2 -r /clock:=/arm2/clock`; none for the root."""
    ns = validated_namespace(namespace)
    return ["-r", f"__ns:={ns}", *clock_remap(ns)] if ns else []


def namespace_of(topic: str, name: str) -> str | None:
    """The namespace in which the absolute `topic` is the relative `name` ("" for the root),
    or None if it is not: ("/arm2/joint_states", "joint_states") → "/arm2"."""
    suffix = "/" + name.lstrip("/")
    if topic == suffix:
        return ""
    if topic.endswith(suffix) and topic.startswith("/") and len(topic) > len(suffix) + 1:
        return topic[: -len(suffix)]
    return None


def command_label(source: str, sec: int, nanosec: int) -> str:
    """The label the controller writes into its command's layout (`layout.dim[0].label`): the
    node it comes from and the stamp of the state it answers, e.g. "/imcic_controller 12.345000000".
    The simulator applies only commands labelled by its controller (docs/interface.md, "Whose
    commands move the arm", says what this does and does not protect against)."""
    return f"{source} {sec}.{nanosec:09d}"


def parse_command_label(label: str) -> tuple[str, int] | None:
    """(source node, answered stamp in ns) of a `command_label`, or None for any other text."""
    source, _, stamp = label.rpartition(" ")
    sec, dot, nanosec = stamp.partition(".")
    if not (source and dot and sec.isdigit() and nanosec.isdigit() and len(nanosec) == 9):
        return None
    return source, int(sec) * 1_000_000_000 + int(nanosec)
