"""The parameter timeline of a recorded run, and its segments.

The parameters come from /parameter_events: the recorder's snapshot of each node's parameters
(new_parameters) and every change since (changed_parameters). A run splits into segments at
each change of a controller parameter or of the payload; each is analysed with the law,
impedance and payload in force (`analysis.analyze`), absolute times kept, its task windows from
the recorded `trajectory.*` and `wall.y`, and its contact threshold from the recorded
force-sensor noise and resolution unless one is given.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from imcic_ros.analysis import Report, contact_threshold_from, task_windows_from
from imcic_ros.core.arm import ArmModel
from imcic_ros.core.impedance import Impedance
from imcic_ros.core.parameters import CONTROLLER_NODE, SIM_NODE, defaults, specs, validate
from imcic_ros.core.profiles import ROS_PARAMETERS, profile_of
from imcic_ros.core.sim_time import NS_PER_S as NS
from imcic_ros.interface import qualified

__all__ = [
    "arm_of",
    "controller_changes",
    "controller_values",
    "impedance_of",
    "parameter_timeline",
    "run_name",
    "segment_report",
    "segment_settings",
    "segment_spans",
    "sim_values",
]


_CONTROLLER, _SIM = f"/{CONTROLLER_NODE}", f"/{SIM_NODE}"
#: Changes of these do not change the behaviour under study: they start no new segment. A tare
#: (ft.offset) corrects the sensor's bias, and the analysis subtracts it sample by sample
#: (`controller_inputs.base_forces`).
_NO_SEGMENT = {
    "use_sim_time",
    "state_timeout",
    "stats_file",
    "command_timeout",
    "ft.offset",
    "ft.tare_samples",
    "ft.tare_max_force",
}


def _value(v: Any) -> Any:
    """A decoded rcl_interfaces/ParameterValue as plain Python."""
    kind = int(v.type)
    fields = {
        1: "bool_value",
        2: "integer_value",
        3: "double_value",
        4: "string_value",
        6: "bool_array_value",
        7: "integer_array_value",
        8: "double_array_value",
        9: "string_array_value",
    }
    if kind not in fields:
        return None
    out = getattr(v, fields[kind])
    return out.tolist() if isinstance(out, np.ndarray) else (list(out) if isinstance(out, list) else out)


def parameter_timeline(
    events: list[tuple[int, Any]], ns: str, note: str | None, origin_ns: int = 0
) -> tuple[dict[str, dict[str, Any]], list[tuple[float, str, dict[str, Any]]], list[str]]:
    """(parameters at the start, changes (t s, node, values), notes) of the run's nodes from the
    bag's /parameter_events (t_log ns, message); `note` is the recovery's, if any. The changes
    are timed from `origin_ns` (ns of stamp): the task origin of a run whose samples are on
    task time (`controller_inputs.TaskClock`), 0 for the stamps' own time."""
    parameters: dict[str, dict[str, Any]] = {_CONTROLLER: {}, _SIM: {}}
    changes: list[tuple[float, str, dict[str, Any]]] = []
    # /parameter_events is global: only the run's own nodes count, kept under their root names.
    own = {qualified(ns, CONTROLLER_NODE): _CONTROLLER, qualified(ns, SIM_NODE): _SIM}
    for t_log, ev in sorted(events, key=lambda e: e[0]):  # in the order they were recorded
        node = own.get(ev.node)
        if node is None:
            continue
        new = {p.name: _value(p.value) for p in ev.new_parameters}
        changed = {p.name: _value(p.value) for p in ev.changed_parameters}
        # Declarations (a node announces its parameters in several events) and the recorder's
        # snapshot both arrive as new_parameters: together they are the starting values. So does
        # rclpy's own `use_sim_time`, which a node sets on itself as it starts (a recorder that
        # is up before it hears that as a change): a starting value, not a change of the run.
        new.update({k: v for k, v in changed.items() if k in ROS_PARAMETERS})
        changed = {k: v for k, v in changed.items() if k not in ROS_PARAMETERS}
        parameters[node].update(new)
        if changed:
            # The controller stamps its events with sim time (use_sim_time): exact. The
            # simulator's own clock is the wall clock, so its changes are dated by the
            # recorder's (sim-time) log time, which lags under load.
            t_change = _ns(ev.stamp) if node == _CONTROLLER and _ns(ev.stamp) > 0 else t_log
            changes.append(((t_change - origin_ns) / NS, node, changed))
    changes.sort(key=lambda c: c[0])
    notes = [note] if note else []
    for node, name in ((_CONTROLLER, CONTROLLER_NODE), (_SIM, SIM_NODE)):
        if not parameters[node]:
            notes.append(f"no parameters of {qualified(ns, name)} in the bag: its defaults are assumed")
            parameters[node] = defaults(name)
    return parameters, changes, notes


def _ns(stamp: Any) -> int:
    return int(stamp.sec) * NS + int(stamp.nanosec)


def controller_values(parameters: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """The controller's parameters at the start: the recorded ones over the defaults."""
    return {**defaults(CONTROLLER_NODE), **parameters[_CONTROLLER]}


def sim_values(parameters: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """The simulator's parameters at the start: the recorded ones over the defaults."""
    return {**defaults(SIM_NODE), **parameters[_SIM]}


def controller_changes(changes: Sequence[tuple[float, str, dict[str, Any]]]) -> list[tuple[float, dict[str, Any]]]:
    """(t s, changed values) of the controller's changes, in time order."""
    return [(t, changed) for t, node, changed in changes if node == _CONTROLLER]


def arm_of(parameters: dict[str, dict[str, Any]]) -> ArmModel:
    """The kinematics recorded in the simulator's parameters."""
    sim = sim_values(parameters)
    return ArmModel(tuple(sim["arm.link_lengths"]), tuple(sim["arm.link_masses"]))


def segment_spans(
    parameters: dict[str, dict[str, Any]],
    changes: list[tuple[float, str, dict[str, Any]]],
    t0: float,
    t_end: float,
) -> list[tuple[float, float, dict[str, Any], dict[str, Any]]]:
    """(start, end, controller parameters, sim parameters) between behaviour changes of a run
    whose samples span [t0, t_end)."""
    ctl, sim = controller_values(parameters), sim_values(parameters)
    out = []
    start = t0
    for t, node, changed in changes:
        if t >= t_end:
            break  # after the last sample (the run's end, or the next run of a session)
        relevant = {k: v for k, v in changed.items() if k not in _NO_SEGMENT}
        if node == _SIM:
            relevant = {k: v for k, v in relevant.items() if k == "payload_mass"}
        if not relevant or t <= t0:
            (ctl if node == _CONTROLLER else sim).update(changed)
            continue
        out.append((start, t, dict(ctl), dict(sim)))
        (ctl if node == _CONTROLLER else sim).update(changed)
        start = t
    out.append((start, t_end, dict(ctl), dict(sim)))
    return out


def segment_settings(ctl: dict[str, Any], sim: dict[str, Any], contact_threshold: float | None) -> dict[str, Any]:
    """The keywords of `analyze` for a segment run with `ctl` and `sim`."""
    return {
        "contact_threshold": contact_threshold_from(sim) if contact_threshold is None else contact_threshold,
        "windows": task_windows_from(ctl, sim),
        # One number in a bag recorded before the limit was per joint, a list after: read as
        # the parameter reads either.
        "effort_limit": validate(specs(CONTROLLER_NODE)["effort_limit"], ctl["effort_limit"]),
    }


def impedance_of(ctl: dict[str, Any]) -> Impedance:
    return Impedance(ctl["impedance.mass"], ctl["impedance.damping"], ctl["impedance.stiffness"])


def run_name(folder: Path) -> str:
    """A recorded run's name: its bag folder's, or the run's folder's when the bag is RUN/bag
    (where `imcic run` and `imcic paper` put it)."""
    return folder.parent.name if folder.name == "bag" else folder.name


def segment_report(
    report: Report,
    folder: Path,
    parts: int,
    i: int,
    span: tuple[float, float],
    ctl: dict[str, Any],
    sim: dict[str, Any],
    notes: list[str],
    task_origin_ns: int = 0,
) -> Report:
    """`report` of segment `i` of `parts` with the run's metadata; `span`: (start, last sample) s;
    `task_origin_ns`: the stamp of task time 0 when the samples' time is the task time (0: the
    stamps' own time, and no `task_origin_s`)."""
    name = run_name(folder)
    return replace(
        report,
        bag=str(folder),
        name=name if parts == 1 else f"{name}#{i}",
        segment=i,
        t_start=span[0],
        t_end=span[1],
        task_origin_s=task_origin_ns / NS if task_origin_ns else None,
        group="bag",
        law=str(ctl["law"]),
        payload_mass=float(sim["payload_mass"]),
        label=str(ctl["law"]),
        profile=profile_of(sim),
        notes=tuple(notes),
    )
