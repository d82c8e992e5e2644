"""What a sweep runs: configurations from a grid file, `--set` axes and a profile.

A grid file is YAML in the parameter-file shape, each value a list of the values to try (an
array parameter: a list of lists); the node may be named `imcic_sim` / `imcic_controller` or
`sim` / `controller`, and `ros__parameters:` may stand between the node and its parameters:

    imcic_controller:
      law: [imc_tde, pb_ic]
    imcic_sim:
      payload_mass: [0.0, 3.0, 6.0]
    together:                        # optional: axes whose parameters change in step
      - imcic_sim:
          sensors.encoder_resolution: [0, 1048576]
          sensors.velocity: [ideal, difference]

Its cross product is the sweep (2 × 3 × 2 = 12 runs above): every parameter of the node
sections is one axis, every entry of `together` one axis whose lists have one length. A design
that is no grid is a YAML list instead, one mapping of single values per run:

    - {imcic_controller: {law: pb_ic}, imcic_sim: {payload_mass: 6.0}}
    - {imcic_controller: {law: imc_tde, tde.mbar: [1.5, 1.5]}}

Every run starts from a named profile (core/profiles.py) and the runner's duration. A name that
neither node has is refused before anything runs; a value out of range, or a set that the
controller refuses (an unstable TDE gain), becomes a run whose row holds the error.
"""

from __future__ import annotations

import hashlib
import itertools
import json
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from imcic_ros.core.parameters import CONTROLLER_NODE, SIM_NODE, merge, specs
from imcic_ros.core.profiles import experiment_profile
from imcic_ros.core.profiles import profile as get_profile
from imcic_ros.errors import ParameterError, SweepError

__all__ = [
    "NODES",
    "Axis",
    "Configuration",
    "axis_from_assignment",
    "configurations",
    "read_grid",
    "series_names",
    "swept_names",
]

#: The short names of the nodes in columns and `--set`, and their node names.
NODES: Mapping[str, str] = {"controller": CONTROLLER_NODE, "sim": SIM_NODE}
_ALIASES = {**{short: short for short in NODES}, **{node: short for short, node in NODES.items()}}


def _node(name: Any, where: str) -> str:
    try:
        return _ALIASES[str(name)]
    except KeyError:
        known = ", ".join(sorted(_ALIASES))
        raise SweepError(f"{where}: unknown node {name!r}; one of {known}") from None


def _check_name(node: str, name: str, where: str) -> None:
    table = specs(NODES[node])
    if name not in table:
        raise SweepError(f"{where}: {NODES[node]} has no parameter {name!r}; known: {', '.join(sorted(table))}")


@dataclass(frozen=True)
class Axis:
    """One dimension of the grid: parameters (node, name) that take their i-th values together."""

    names: tuple[tuple[str, str], ...]
    values: tuple[tuple[Any, ...], ...]  # values[i] = one value per name

    def __post_init__(self) -> None:
        if not self.values:
            raise SweepError(f"the axis {self.label} has no values")

    @property
    def label(self) -> str:
        return " + ".join(f"{node}.{name}" for node, name in self.names)


def _section(node_doc: Any, node: str, where: str) -> Mapping[str, Any]:
    if not isinstance(node_doc, Mapping):
        raise SweepError(f"{where}: expected a mapping of parameter names, got {node_doc!r}")
    inner = node_doc.get("ros__parameters", node_doc)
    if not isinstance(inner, Mapping):
        raise SweepError(f"{where}: ros__parameters must be a mapping, got {inner!r}")
    for name in inner:
        _check_name(node, str(name), where)
    return inner


def _values(value: Any, where: str) -> list[Any]:
    if not isinstance(value, list) or not value:
        raise SweepError(f"{where}: expected a non-empty list of the values to try, got {value!r}")
    return value


def _axes_of(doc: Mapping[str, Any], where: str) -> list[Axis]:
    axes: list[Axis] = []
    for key, section in doc.items():
        if key == "together":
            if not isinstance(section, list):
                raise SweepError(f"{where}: `together` must be a list of axes, got {section!r}")
            for i, group in enumerate(section):
                names: list[tuple[str, str]] = []
                columns: list[list[Any]] = []
                if not isinstance(group, Mapping):
                    raise SweepError(f"{where}: together[{i}] must map nodes to parameters, got {group!r}")
                for node_key, node_doc in group.items():
                    node = _node(node_key, f"{where}: together[{i}]")
                    for name, value in _section(node_doc, node, f"{where}: together[{i}]").items():
                        names.append((node, str(name)))
                        columns.append(_values(value, f"{where}: together[{i}].{node}.{name}"))
                if len({len(c) for c in columns}) > 1:
                    lens = ", ".join(f"{n}.{p}: {len(c)}" for (n, p), c in zip(names, columns))
                    raise SweepError(f"{where}: together[{i}] needs lists of one length, got {lens}")
                axes.append(Axis(tuple(names), tuple(zip(*columns))))
            continue
        node = _node(key, where)
        for name, value in _section(section, node, f"{where}: {key}").items():
            axes.append(Axis(((node, str(name)),), tuple((v,) for v in _values(value, f"{where}: {key}.{name}"))))
    return axes


def axis_from_assignment(text: str) -> Axis:
    """`NODE:NAME=[v1, v2, ...]` (YAML values; a single value is a one-value axis) → an Axis."""
    node_key, sep, rest = text.partition(":")
    name, eq, value_text = rest.partition("=")
    if not (sep and eq and name):
        raise SweepError(f"expected NODE:NAME=[VALUES], e.g. sim:payload_mass=[0, 6], got {text!r}")
    node = _node(node_key, f"--set {text}")
    _check_name(node, name, f"--set {text}")
    try:
        value = yaml.safe_load(value_text)
    except yaml.YAMLError as err:
        raise SweepError(f"--set {text}: the values are not YAML: {err}") from None
    spec = specs(NODES[node])[name]
    # One value of an array parameter ([1.0, 2.0]) is not a list of two values to try.
    single = not isinstance(value, list) or (
        spec.kind.endswith("_array") and not any(isinstance(v, list) for v in value)
    )
    return Axis(((node, name),), ((value,),) if single else tuple((v,) for v in value))


@dataclass(frozen=True)
class Configuration:
    """One run: a profile, parameter overrides per node on top of it, and the duration (s)."""

    profile: str
    controller: Mapping[str, Any] = field(default_factory=dict)
    sim: Mapping[str, Any] = field(default_factory=dict)
    duration: float | None = None  # None: the simulator's `duration`

    def values(self) -> tuple[dict[str, Any], dict[str, Any]]:
        """Every parameter of (controller, simulator), validated: the defaults, the profile's
        overrides, then this configuration's; ParameterError if a value is refused."""
        p = get_profile(self.profile)
        ctl = merge(CONTROLLER_NODE, p.values(CONTROLLER_NODE), self.controller)
        sim = merge(SIM_NODE, p.values(SIM_NODE), self.sim)
        if self.duration is not None:
            sim = merge(SIM_NODE, sim, {"duration": self.duration})
        return ctl, sim

    def key(self, salt: str) -> str:
        """The cache key: a hash of every parameter of both nodes (or, for a set refused on
        validation, of the profile and the overrides) and `salt` (the package's version and sources)."""
        try:
            ctl, sim = self.values()
            doc: dict[str, Any] = {"controller": ctl, "sim": sim}
        except ParameterError:
            doc = {"profile": self.profile, "overrides": [self.controller, self.sim], "duration": self.duration}
        text = json.dumps({"salt": salt, **doc}, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:32]


def read_grid(path: Path) -> tuple[list[Axis], list[dict[str, dict[str, Any]]]]:
    """(axes, runs) of a grid file: a mapping → its axes and no runs; a list → no axes and one
    run per item ({"controller": {...}, "sim": {...}})."""
    try:
        doc = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as err:
        raise SweepError(f"cannot read the grid file {path}: {err}") from None
    where = str(path)
    if isinstance(doc, Mapping):
        return _axes_of(doc, where), []
    if isinstance(doc, list):
        runs = []
        for i, item in enumerate(doc):
            if not isinstance(item, Mapping):
                raise SweepError(f"{where}: run {i} must map nodes to parameters, got {item!r}")
            run: dict[str, dict[str, Any]] = {"controller": {}, "sim": {}}
            for key, section in item.items():
                node = _node(key, f"{where}: run {i}")
                run[node].update(_section(section, node, f"{where}: run {i}"))
            runs.append(run)
        return [], runs
    raise SweepError(f"{where}: expected a mapping of nodes (a grid) or a list of runs, got {type(doc).__name__}")


def configurations(
    axes: Sequence[Axis],
    runs: Iterable[Mapping[str, Mapping[str, Any]]] = (),
    profile: str = "paper",
    duration: float | None = None,
) -> list[Configuration]:
    """The runs of a list design (each crossed with `axes`), or the cross product of `axes`
    alone; the first axis varies slowest. A parameter on two axes is an error."""
    experiment_profile(profile)
    seen: set[tuple[str, str]] = set()
    for axis in axes:
        for n in axis.names:
            if n in seen:
                raise SweepError(f"{n[0]}.{n[1]} is on two axes of the sweep")
            seen.add(n)
    bases = list(runs) or [{"controller": {}, "sim": {}}]
    out = []
    for base in bases:
        for combo in itertools.product(*(axis.values for axis in axes)):
            over: dict[str, dict[str, Any]] = {
                "controller": dict(base.get("controller", {})),
                "sim": dict(base.get("sim", {})),
            }
            for axis, values in zip(axes, combo):
                for (node, name), value in zip(axis.names, values):
                    over[node][name] = value
            out.append(Configuration(profile, over["controller"], over["sim"], duration))
    return out


def swept_names(
    axes: Sequence[Axis], runs: Sequence[Mapping[str, Mapping[str, Any]]], heads: bool = False
) -> list[tuple[str, str]]:
    """(node, name) of every parameter that the design varies, in axis order; with `heads`,
    only the first parameter of each axis (the one that names the axis in the plots)."""
    names = [n for axis in axes for n in (axis.names[:1] if heads else axis.names)]
    for run in runs:
        for node in NODES:
            for name in run.get(node, {}):
                if (node, name) not in names:
                    names.append((node, name))
    return names


def series_names(axes: Sequence[Axis], runs: Sequence[Mapping[str, Mapping[str, Any]]]) -> list[tuple[str, str]]:
    """(node, name) of the parameters that tell the plots' lines apart: `law` and every other
    text parameter of the controller that the design varies on an axis of controller parameters
    only (e.g. `tde.estimator`; not `tde.velocity_model` moved in step with the sensors)."""
    out = [("controller", "law")]
    text = {n for n, s in specs(CONTROLLER_NODE).items() if s.kind == "string"}
    for axis in axes:
        if all(node == "controller" for node, _ in axis.names):
            out += [n for n in axis.names if n[1] in text and n not in out]
    for run in runs:
        out += [
            ("controller", name)
            for name in run.get("controller", {})
            if name in text and ("controller", name) not in out
        ]
    return out
