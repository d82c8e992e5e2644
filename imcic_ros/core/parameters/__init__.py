"""One declaration per parameter: name, type, default, unit, range, description.

The ROS nodes build their ParameterDescriptors from these, `validate` (`paramspec.py`)
enforces them, `config/scenario.yaml` is generated from them (`imcic params --write`), and the
in-process runner reads the same values, so nothing repeats a default or a bound. One module
per node holds its table (`controller`, `simulator`, `recorder`), the simulator's sensor and
actuator chain one of its own (`sensors`); the process-scheduling parameters both the
controller and the simulator list are declared in `scheduling`. A law's
own gains are declared on its class (`ControlLaw.parameters`) and join the controller's, in
registry order. Defaults are docs/scenario.md's; those the paper does not give are marked
*assumed*. This module looks a node's table up by the node's name.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from imcic_ros.core.parameters.controller import CONTROLLER_PARAMS, controller_params
from imcic_ros.core.parameters.recorder import RECORDER_PARAMS
from imcic_ros.core.parameters.simulator import SIM_PARAMS
from imcic_ros.core.paramspec import ParamSpec, validate
from imcic_ros.errors import ParameterError
from imcic_ros.interface import CONTROLLER_NODE, RECORDER_NODE, SIM_NODE

__all__ = [
    "CONTROLLER_NODE",
    "CONTROLLER_PARAMS",
    "RECORDER_NODE",
    "RECORDER_PARAMS",
    "SIM_NODE",
    "SIM_PARAMS",
    "ParamSpec",
    "controller_params",
    "defaults",
    "merge",
    "runtime_names",
    "spec_table",
    "specs",
    "validate",
]

_BY_NODE: dict[str, tuple[ParamSpec, ...]] = {
    CONTROLLER_NODE: CONTROLLER_PARAMS,
    SIM_NODE: SIM_PARAMS,
    RECORDER_NODE: RECORDER_PARAMS,
}


def runtime_names(node: str) -> frozenset[str]:
    """The parameters of `node` that may change while it runs: those not `read_only`. This is
    the one runtime rule: both nodes enforce it, `ros2 param describe` shows it, the
    in-process runner and `run_experiment` check scheduled changes against it."""
    return frozenset(s.name for s in _BY_NODE[node] if not s.read_only)


def specs(node: str) -> dict[str, ParamSpec]:
    """name → spec for `node` (CONTROLLER_NODE, SIM_NODE or RECORDER_NODE)."""
    try:
        return {s.name: s for s in _BY_NODE[node]}
    except KeyError:
        raise ParameterError(f"unknown node {node!r}; known: {', '.join(_BY_NODE)}") from None


def defaults(node: str) -> dict[str, Any]:
    """name → default value for `node`."""
    return {s.name: (list(s.default) if isinstance(s.default, list) else s.default) for s in _BY_NODE[node]}


def merge(
    node: str, base: Mapping[str, Any], changes: Mapping[str, Any], table: Mapping[str, ParamSpec] | None = None
) -> dict[str, Any]:
    """`base` with `changes` applied, every change validated (against `table`, default the
    node's declarations); unknown names are an error."""
    table = specs(node) if table is None else table
    out = dict(base)
    for name, value in changes.items():
        if name not in table:
            raise ParameterError(f"{node} has no parameter {name!r}; known: {', '.join(sorted(table))}")
        out[name] = validate(table[name], value)
    return out


def spec_table(node: str) -> str:
    """A Markdown table of `node`'s parameters, for the docs."""
    rows = ["| parameter | default | unit | allowed | description |", "| --- | --- | --- | --- | --- |"]
    for s in _BY_NODE[node]:
        rows.append(f"| `{s.name}` | `{s.default}` | {s.unit} | {s.range_text()} | {s.description} |")
    return "\n".join(rows)
