"""What a URDF's <ros2_control> block gives the controller: the joints a driver takes efforts
for, and its six-axis force/torque sensor.

launch/real_arm.launch.py reads these to set up the controllers that imcic_controller talks to
(the effort controller's `joints`, the F/T broadcaster's `sensor_name` and `frame_id`) from the
same file that robot_state_publisher and the controller manager read, so that one URDF is the
only place an arm's joints are named. ROS-free: the block is XML.

The chain is the URDF's movable joints (revolute, continuous, prismatic) from `base_frame` to
`tool_frame`; the effort joints must be exactly those (a joint of the chain without an effort
command interface could not be driven by the law, an extra one would not be commanded). The
sensor is the block's <sensor> with the six state interfaces force.x ... torque.z; it measures in
the tool frame, which its `frame_id` <param> names where the block gives one.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from imcic_ros.core.robot.description import UrdfDescription, read_description
from imcic_ros.errors import ParameterError

__all__ = ["FT_INTERFACES", "MOVABLE", "ArmHardware", "chain_joints", "read_hardware", "with_hardware"]

#: The state interfaces of a six-axis F/T sensor, as force_torque_sensor_broadcaster reads them.
FT_INTERFACES = tuple(f"{kind}.{axis}" for kind in ("force", "torque") for axis in "xyz")
#: URDF joint types that move (the others are fixed, or not serial: floating, planar).
MOVABLE = ("revolute", "continuous", "prismatic")


@dataclass(frozen=True)
class ArmHardware:
    """An arm's driver as its URDF describes it: `joints` (the chain's movable joints from base
    to tool, each with an effort command interface), the F/T `sensor`'s name and the frame its
    wrench is published in (`sensor_frame`), and the chain's ends."""

    joints: tuple[str, ...]
    sensor: str
    sensor_frame: str
    base_frame: str
    tool_frame: str


def chain_joints(description: UrdfDescription, base_frame: str, tool_frame: str, source: str) -> tuple[str, ...]:
    """The movable joints from link `base_frame` to link `tool_frame`, base first. Raises
    ParameterError for a frame that is not a link of the file, or a tool that does not hang
    from the base."""
    for what, link in (("base_frame", base_frame), ("tool_frame", tool_frame)):
        if link not in description.links:
            raise ParameterError(
                f"{source} has no link {link!r} ({what}); its links are {', '.join(description.links)}"
            )
    by_child = {j.child: j for j in description.joints}
    path = []
    link = tool_frame
    while link != base_frame:
        joint = by_child.get(link)
        if joint is None:
            raise ParameterError(
                f"{source}: tool_frame {tool_frame!r} does not hang from base_frame {base_frame!r} (the chain "
                f"up from it ends at the root {link!r})"
            )
        path.append(joint)
        link = joint.parent
    return tuple(j.name for j in reversed(path) if j.type in MOVABLE)


def _one(found: list[Any], none: str, several: str, why: str) -> Any:
    """The one item of `found`; else ParameterError: `none` or `several` (formatted with the
    count), then `why`."""
    if len(found) != 1:
        raise ParameterError(f"{none if not found else several.format(len(found))}{why}")
    return found[0]


def _block(root: ET.Element, source: str) -> ET.Element:
    return _one(
        root.findall("ros2_control"),
        f"{source} has no <ros2_control> block",
        f"{source} has {{}} <ros2_control> blocks",
        ": real_arm.launch.py needs one, naming the driver's plugin, an effort command interface per joint of "
        "the chain and a <sensor> with force.x ... torque.z",
    )


def _sensor(block: ET.Element, source: str) -> tuple[str, str]:
    """(name, frame_id or "") of the block's six-axis F/T sensor."""
    found = []
    for sensor in block.findall("sensor"):
        states = {s.get("name") for s in sensor.findall("state_interface")}
        if set(FT_INTERFACES) <= states:
            frame = next((p.text or "" for p in sensor.findall("param") if p.get("name") == "frame_id"), "")
            found.append((sensor.get("name", ""), frame.strip()))
    names = ", ".join(n for n, _ in found)
    return _one(
        found,
        f"{source}'s <ros2_control> block has no <sensor>",
        f"{source}'s <ros2_control> block has {{}} <sensor>s ({names})",
        f" with the state interfaces {', '.join(FT_INTERFACES)}; the controller reads exactly one six-axis "
        "force/torque sensor",
    )


def read_hardware(urdf: str, source: str, base_frame: str = "", tool_frame: str = "") -> ArmHardware:
    """The driver that the URDF text `urdf` describes; `source` begins every error's message.
    `base_frame` "" is the URDF's root link; `tool_frame` "" is the F/T sensor's `frame_id`
    <param>. Raises ParameterError (saying what to change) for a file that does not read
    (`description.read_description`), a missing or doubled <ros2_control> block or F/T sensor,
    no tool frame, and effort joints that are not the chain's movable joints."""
    description = read_description(urdf, source)
    block = _block(ET.fromstring(urdf), source)
    sensor, sensor_frame = _sensor(block, source)
    base = base_frame or description.root
    tool = tool_frame or sensor_frame
    if not tool:
        raise ParameterError(
            f"{source}: no tool_frame given and the F/T sensor {sensor!r} has no frame_id <param>; give "
            "tool_frame (the link the sensor measures in, the controlled point)"
        )
    if sensor_frame and sensor_frame != tool:
        raise ParameterError(
            f"{source}: the F/T sensor {sensor!r} measures in {sensor_frame!r} (its frame_id <param>) but tool_frame "
            f"is {tool!r}; the controller reads the wrench in tool_frame: give tool_frame {sensor_frame!r} or move "
            "the sensor's frame"
        )
    chain = chain_joints(description, base, tool, source)
    if not chain:
        raise ParameterError(f"{source}: no movable joint between {base!r} and {tool!r}")
    effort = [
        j.get("name", "")
        for j in block.findall("joint")
        if any(c.get("name") == "effort" for c in j.findall("command_interface"))
    ]
    missing = [j for j in chain if j not in effort]
    extra = [j for j in effort if j not in chain]
    if missing or extra:
        said = []
        if missing:
            said.append(f"the chain's {', '.join(missing)} without an effort command interface")
        if extra:
            said.append(f"effort command interfaces on {', '.join(extra)}, off the chain")
        raise ParameterError(
            f"{source}: the <ros2_control> block has {' and '.join(said)}; the controller commands an effort for "
            f"each movable joint from {base!r} to {tool!r} ({', '.join(chain)}) and no other"
        )
    return ArmHardware(chain, sensor, tool, base, tool)


def with_hardware(controllers: Mapping[str, Any], hardware: ArmHardware, effort_controller: str) -> dict[str, Any]:
    """A copy of a controller manager's parameter file (`controllers`, as YAML loads it) whose
    `effort_controller` takes `hardware.joints` and whose force_torque_sensor_broadcaster reads
    `hardware.sensor` in `hardware.sensor_frame`; every other setting is the file's."""
    out: dict[str, Any] = {k: dict(v) if isinstance(v, Mapping) else v for k, v in controllers.items()}
    for name, values in (
        (effort_controller, {"joints": list(hardware.joints)}),
        ("force_torque_sensor_broadcaster", {"sensor_name": hardware.sensor, "frame_id": hardware.sensor_frame}),
    ):
        section = dict(out.get(name) or {})
        section["ros__parameters"] = {**dict(section.get("ros__parameters") or {}), **values}
        out[name] = section
    return out
