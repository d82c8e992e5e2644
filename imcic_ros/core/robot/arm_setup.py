"""The arm of a node's parameters: the URDF (`robot_description` or `robot_description_file`),
its chain (`base_frame`, `tool_frame`, `locked_joints`) and the values that hold one entry
per task axis or per joint on it.

Both nodes read their arm here, once at start-up; every error is a ParameterError that names
the parameter or the URDF's culprit (its XML error, a missing frame, a closed chain, a link
without inertia, an unknown locked joint), so that the node ends before it starts anything.

`locked_joints` is a list of strings "name:position" (rad, or m for a prismatic joint), the
form a launch file or `--ros-args -p` gives most easily, e.g.
`locked_joints:="['panda_finger_joint1:0.02', 'panda_finger_joint2:0.02']"`.

On a URDF arm the declarations written for the planar arm's two joints and two task axes
(`impedance.*`, `tde.mbar`, `effort_limit`, `joint_limits.*`, ...) take one value per task axis
or joint (`arm_specs`); a value left at its declared default, the same on every axis (the
impedance, tde.mbar, effort_limit), stands for that value on every one (`spread`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

from imcic_ros.core.paramspec import ParamSpec
from imcic_ros.core.robot.description import read_description
from imcic_ros.core.robot.tasks import ROBOT_TASKS, RobotTask
from imcic_ros.core.robot.urdf_arm import UrdfArm
from imcic_ros.errors import ParameterError

__all__ = [
    "UrdfSource",
    "arm_from_parameters",
    "arm_specs",
    "known_task",
    "locked_joints",
    "merge_arm",
    "spread",
    "urdf_source",
]


@dataclasses.dataclass(frozen=True)
class UrdfSource:
    """The URDF text and what to call it in an error (the file's path, or "robot_description")."""

    text: str
    name: str


def urdf_source(values: Mapping[str, Any]) -> UrdfSource | None:
    """The URDF of `robot_description` or `robot_description_file`, None for neither (the
    paper's planar arm). ParameterError for both, or a file that cannot be read."""
    text, path = str(values.get("robot_description", "")), str(values.get("robot_description_file", ""))
    if text.strip() and path.strip():
        raise ParameterError(
            "robot_description and robot_description_file are both set: give the URDF once (the text or the file)"
        )
    if text.strip():
        return UrdfSource(text, "robot_description")
    if not path.strip():
        return None
    try:
        with open(path, encoding="utf-8") as f:
            return UrdfSource(f.read(), path)
    except (OSError, UnicodeDecodeError) as err:
        raise ParameterError(f"robot_description_file: cannot read {path!r}: {err}") from err


def locked_joints(entries: Sequence[str]) -> dict[str, float]:
    """name → position of `locked_joints` entries "name:position"; ParameterError names a bad one."""
    out: dict[str, float] = {}
    for entry in entries:
        name, sep, value = str(entry).rpartition(":")
        try:
            position = float(value)
        except ValueError:
            position = math.nan
        if not sep or not name.strip() or not math.isfinite(position):
            raise ParameterError(
                f"locked_joints entry {entry!r} is not 'name:position' (a joint's name, a colon, a finite number "
                "in rad or m), e.g. 'panda_finger_joint1:0.02'"
            )
        if name.strip() in out:
            raise ParameterError(f"locked_joints names {name.strip()!r} twice")
        out[name.strip()] = position
    return out


def arm_from_parameters(
    values: Mapping[str, Any], source: UrdfSource, gravity: Sequence[float] = (0.0, 0.0, 0.0)
) -> UrdfArm:
    """The chain of `source` that the parameters name, with `gravity` (m/s², base frame).
    ParameterError names the culprit: the URDF's (`description.read_description`, `UrdfArm`),
    an empty `tool_frame`, or a task space that the chain cannot hold."""
    tree = read_description(source.text, source.name)
    tool = str(values["tool_frame"])
    if not tool:
        raise ParameterError(
            f"tool_frame is empty: name the URDF's frame of the controlled point and the F/T sensor "
            f"(one of its links: {', '.join(tree.links[-4:])}, ...)"
        )
    base = str(values["base_frame"]) or tree.root
    locked = locked_joints(values["locked_joints"])
    try:
        arm = UrdfArm(source.text, base_frame=base, tool_frame=tool, locked_joints=locked, gravity=gravity)
    except ParameterError as err:
        text = str(err).replace("the URDF text", source.name)
        text = text.replace("locked_joints={name: position}", "locked_joints ['name:position', ...]")
        raise ParameterError(text if source.name in text else f"{source.name}: {text}") from err
    from imcic_ros.core.task_space import TaskSpace  # the one list of task spaces

    TaskSpace(str(values["task.space"])).check_arm(arm.dof)
    return arm


def known_task(source: UrdfSource, arm: UrdfArm) -> RobotTask | None:
    """The paper's task (core/robot/tasks.py) of the robot the URDF names (its <robot name>),
    when the chain is that task's (its base and tool frames); None for another arm."""
    task = ROBOT_TASKS.get(read_description(source.text, source.name).robot)
    if task is None or task.robot == "planar":
        return None
    if (arm.base_frame, arm.tool_frame) != (task.base_frame, task.tool_frame):
        return None
    return task


def arm_specs(specs: Mapping[str, ParamSpec]) -> dict[str, ParamSpec]:
    """`specs` for a URDF arm: every array fixed at the planar arm's two values takes any
    number (the settings check the number against the arm's joints or task axes)."""
    return {
        name: dataclasses.replace(s, length=None) if s.kind == "double_array" and s.length == 2 else s
        for name, s in specs.items()
    }


def merge_arm(specs: Mapping[str, ParamSpec], base: Mapping[str, Any], changes: Mapping[str, Any],
              node: str) -> dict[str, Any]:
    """`base` with `changes` validated against `arm_specs(specs)`; unknown names are an error."""
    from imcic_ros.core.parameters import merge

    return merge(node, base, changes, arm_specs(specs))


def spread(values: Mapping[str, Any], specs: Mapping[str, ParamSpec], name: str, count: int, what: str) -> list[float]:
    """`values[name]` as `count` floats (one per task axis or joint, `what` says which): one
    value, or its declared default when that is the same on every entry, stands for all of
    them. ParameterError for another number of values."""
    v = [float(x) for x in values[name]]
    default = [float(x) for x in specs[name].default]
    if len(v) == 1 or (v == default and len(set(default)) == 1 and len(v) != count):
        return [v[0]] * count
    if len(v) != count:
        raise ParameterError(f"{name} has {len(v)} values: give one, or one per {what} ({count})")
    return v
