"""A node's parameters on the ROS side: the ParameterDescriptor of each declaration
(`core.parameters.ParamSpec`), declaring them, and their values as plain Python."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType

from imcic_ros.core.parameters import ParamSpec

__all__ = ["declare", "descriptor", "to_python"]

_TYPES = {
    "double": ParameterType.PARAMETER_DOUBLE,
    "double_array": ParameterType.PARAMETER_DOUBLE_ARRAY,
    "string": ParameterType.PARAMETER_STRING,
    "string_array": ParameterType.PARAMETER_STRING_ARRAY,
    "integer": ParameterType.PARAMETER_INTEGER,
    "bool": ParameterType.PARAMETER_BOOL,
}


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """The ParameterDescriptor of `spec`: type, description with unit and range, bounds and
    `read_only`, the one runtime rule (`ros2 param describe` shows it, rclpy enforces it)."""
    d = ParameterDescriptor(
        name=spec.name,
        type=_TYPES[spec.kind],
        description=f"{spec.description} [{spec.unit}]" if spec.unit != "-" else spec.description,
        additional_constraints=f"allowed: {spec.range_text()}",
        read_only=spec.read_only,
        # One number or one per joint, or an empty list (no element type): the value's ROS type
        # is the one it is given in.
        dynamic_typing=spec.scalar_ok or spec.allow_empty,
    )
    if spec.kind == "double" and spec.minimum is not None and spec.maximum is not None:
        d.floating_point_range = [FloatingPointRange(from_value=spec.minimum, to_value=spec.maximum, step=0.0)]
    if spec.kind == "integer" and spec.minimum is not None and spec.maximum is not None:
        d.integer_range = [IntegerRange(from_value=int(spec.minimum), to_value=int(spec.maximum), step=1)]
    return d


def declare(node: Any, specs: Iterable[ParamSpec]) -> None:
    """Declare every spec on `node` with its default and descriptor."""
    node.declare_parameters("", [(s.name, s.default, descriptor(s)) for s in specs])


def to_python(value: Any) -> Any:
    """A ROS parameter value as plain Python (array.array → list)."""
    if isinstance(value, (str, bytes, bool, int, float)) or value is None:
        return value
    return list(value)
