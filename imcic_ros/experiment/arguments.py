"""Parameters on a node's command line (`--ros-args -p name:=value`) and in ROS parameter files."""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from imcic_ros.core.parameters import defaults
from imcic_ros.errors import ParameterError

__all__ = ["file_parameters", "format_value", "known_parameters", "node_parameter_file", "ros_arguments"]


def _double(value: Any) -> str:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"expected a number, got {value!r}")
    f = float(value)
    if not math.isfinite(f):
        raise ParameterError(f"a parameter value must be finite, got {value!r}")
    text = repr(f)
    mantissa, e, exponent = text.partition("e")
    if "." not in mantissa:
        mantissa += ".0"
    return mantissa + e + exponent


def _string(value: str) -> str:
    return "'" + value.replace("'", "''") + "'"  # YAML single-quoted: always a string


def format_value(value: Any) -> str:
    """`value` as the text of `-p name:=VALUE` that ROS parses back with the same type: a float
    always with a decimal point (2.0, 1.0e-05), a string quoted, a list as `[a, b]`."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return _double(value)
    if isinstance(value, str):
        return _string(value)
    if isinstance(value, (list, tuple)):
        items = list(value)
        if not items:
            raise ParameterError("an empty list has no ROS parameter type")
        if all(isinstance(v, bool) for v in items):
            return "[" + ", ".join(format_value(v) for v in items) + "]"
        if all(isinstance(v, int) and not isinstance(v, bool) for v in items):
            return "[" + ", ".join(str(v) for v in items) + "]"
        if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in items):
            return "[" + ", ".join(_double(v) for v in items) + "]"
        if all(isinstance(v, str) for v in items):
            return "[" + ", ".join(_string(v) for v in items) + "]"
        raise ParameterError(f"a ROS parameter list holds one type only, got {items!r}")
    raise ParameterError(f"{value!r} ({type(value).__name__}) is not a ROS parameter value")


def ros_arguments(params: Mapping[str, Any], params_file: Path | None = None) -> list[str]:
    """`--ros-args [--params-file F] -p name:=value ...`; the -p values come after the file
    because ROS lets the later source win."""
    args = ["--ros-args"]
    if params_file is not None:
        args += ["--params-file", str(params_file)]
    for name, value in params.items():
        args += ["-p", f"{name}:={format_value(value)}"]
    return args


def node_parameter_file(values: Mapping[str, Mapping[str, Any]]) -> str:
    """A ROS parameter file giving each node (by name, in any namespace: `/**/NAME`) its
    values, in the text `format_value` gives a `-p`: one process of several nodes gets each
    its own."""
    lines = []
    for node, params in values.items():
        if not params:
            continue  # an empty section is not a valid parameter file
        lines += [f"/**/{node}:", "  ros__parameters:"]
        lines += [f"    {name}: {format_value(value)}" for name, value in params.items()]
    return "\n".join(lines) + "\n"


def _flatten(section: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in section.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(_flatten(value, name + "."))
        else:
            out[name] = value
    return out


def file_parameters(path: Path, node: str) -> dict[str, Any]:
    """The parameters that `path` gives `node` (wildcard sections first, then its own)."""
    try:
        doc = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as err:
        raise ParameterError(f"cannot read the parameter file {path}: {err}") from err
    if doc is None:
        return {}
    if not isinstance(doc, Mapping):
        raise ParameterError(f"{path}: expected `node_name: ros__parameters: ...` sections")
    out: dict[str, Any] = {}
    for key in ("/**", "**", node, f"/{node}"):
        section = doc.get(key)
        if isinstance(section, Mapping) and isinstance(section.get("ros__parameters"), Mapping):
            out.update(_flatten(section["ros__parameters"]))
    return out


def known_parameters(node: str, values: Mapping[str, Any]) -> dict[str, Any]:
    names = defaults(node)
    return {k: v for k, v in values.items() if k in names}
