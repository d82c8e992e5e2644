"""The checks of runs through the nodes, in one place: a `Session`'s start-up values
(`start_values`) and each of its runs (`checked_run`); `run_experiment` is a one-run session
and checks both before anything starts. Each raises ParameterError with what to change."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from imcic_ros.core.parameters import CONTROLLER_NODE, SIM_NODE, defaults, merge, runtime_names, specs
from imcic_ros.errors import ParameterError
from imcic_ros.experiment.arguments import file_parameters, known_parameters
from imcic_ros.experiment.changes import Change, check_changes

__all__ = ["RESERVED", "CheckedRun", "StartValues", "checked_run", "start_values"]

#: The parameters that the runner sets itself, per node.
RESERVED = {"sim": ("stats_file", "wait_for_subscribers", "hold_at_end"), "controller": ("wait_for_subscribers",)}


def names_urdf(*values: Mapping[str, Any]) -> bool:
    """Whether the values (later ones over earlier ones) name a URDF arm: `robot_description` or
    `robot_description_file` set."""
    named = {k: v for d in values for k, v in d.items()}
    return any(str(named.get(name, "")).strip() for name in ("robot_description", "robot_description_file"))


def _merge(node: str, base: Mapping[str, Any], changes: Mapping[str, Any], urdf: bool) -> dict[str, Any]:
    """`merge`, with a URDF arm's arrays of any length (`arm_specs`: one value per joint or task
    axis, which its node checks against the arm) when `urdf`."""
    if not urdf:
        return merge(node, base, changes)
    from imcic_ros.core.robot.arm_setup import merge_arm  # pinocchio: only for a URDF arm

    return merge_arm(specs(node), base, changes, node)


@dataclass(frozen=True)
class StartValues:
    """A session's start-up values: the parameter file, the overrides given (checked and
    normalised: 6 for a double is 6.0 on a command line), every parameter's value."""

    params_file: Path | None
    sim: dict[str, Any]
    controller: dict[str, Any]
    sim_values: dict[str, Any]
    controller_values: dict[str, Any]
    duration: float  # s of sim time, > 0


def start_values(controller: Mapping[str, Any], sim: Mapping[str, Any], params_file: Path | None) -> StartValues:
    """The start-up values of `controller` and `sim` over `params_file` (which must exist) over
    the defaults: none of the runner's own parameters, a duration > 0."""
    if params_file is not None:
        params_file = Path(params_file).absolute()
        if not params_file.is_file():
            raise ParameterError(f"parameter file {params_file} does not exist")
    file_sim = known_parameters(SIM_NODE, file_parameters(params_file, SIM_NODE)) if params_file else {}
    file_ctl = known_parameters(CONTROLLER_NODE, file_parameters(params_file, CONTROLLER_NODE)) if params_file else {}
    # Before the values' ranges: a duration of 0 or below is the runner's refusal, not a range's.
    duration = sim.get("duration", file_sim.get("duration", defaults(SIM_NODE)["duration"]))
    if isinstance(duration, (int, float)) and not isinstance(duration, bool) and duration <= 0:
        raise ParameterError(f"duration = {duration!r} s: a run needs a duration > 0 (0 runs until stopped)")
    urdf_sim, urdf_ctl = names_urdf(file_sim, sim), names_urdf(file_ctl, controller)
    given = {"sim": _merge(SIM_NODE, {}, sim, urdf_sim),
             "controller": _merge(CONTROLLER_NODE, {}, controller, urdf_ctl)}
    for node, names in RESERVED.items():
        for name in (n for n in names if n in given[node]):
            raise ParameterError(f"{node} parameter {name} is set by the runner itself (run_experiment, Session)")
    sim_values = _merge(SIM_NODE, _merge(SIM_NODE, defaults(SIM_NODE), file_sim, urdf_sim), given["sim"], urdf_sim)
    ctl_defaults = _merge(CONTROLLER_NODE, defaults(CONTROLLER_NODE), file_ctl, urdf_ctl)
    ctl_values = _merge(CONTROLLER_NODE, ctl_defaults, given["controller"], urdf_ctl)
    if urdf_sim != urdf_ctl:
        which = "the simulator" if urdf_sim else "the controller"
        raise ParameterError(f"only {which} names a URDF (robot_description or robot_description_file): "
                             "give both nodes the same arm")
    duration = float(sim_values["duration"])
    return StartValues(params_file, given["sim"], given["controller"], sim_values, ctl_values, duration)


@dataclass(frozen=True)
class CheckedRun:
    """One run's arguments as `checked_run` found them good: what `Session.run_checked` does."""

    out: Path
    bag: Path | None  # out/bag, None without recording
    controller: dict[str, Any]  # every parameter's value in the run
    sim: dict[str, Any]
    schedule: list[Change]
    progress: bool
    timeout: float  # wall s


def checked_run(
    start: StartValues,
    record: bool,
    follow_clock: bool,
    out: Path,
    controller: Mapping[str, Any],
    sim: Mapping[str, Any],
    changes: Sequence[Change],
    progress: bool,
    timeout: float | None,
) -> CheckedRun:
    """A run of a session with these start-up values: a bag that does not exist yet, values in
    range and the read-only ones as at start-up, changes the run can make (timed ones and a
    progress bar only if the runner follows the clock), a timeout > 0 (60 + 10 × duration)."""
    out = Path(out).absolute()
    bag = out / "bag" if record else None
    if bag is not None and bag.exists():
        raise ParameterError(f"{bag} exists already: give each run a new out folder")
    urdf = names_urdf(start.controller_values)
    ctl_values = _merge(CONTROLLER_NODE, start.controller_values, controller, urdf)
    sim_values = _merge(SIM_NODE, start.sim_values, sim, urdf)
    sim_runtime, ctl_runtime = runtime_names(SIM_NODE), runtime_names(CONTROLLER_NODE)
    fixed = sorted(k for k in sim_values if k not in sim_runtime and sim_values[k] != start.sim_values[k])
    fixed += sorted(k for k in ctl_values if k not in ctl_runtime and ctl_values[k] != start.controller_values[k])
    if fixed:
        raise ParameterError(
            f"{', '.join(fixed)} cannot change between the runs of a session (read-only): start another session"
        )
    schedule = check_changes(changes, start.duration, urdf)
    if not follow_clock and (schedule or progress):
        raise ParameterError("timed changes and a progress bar need the sim time: a session with follow_clock")
    if timeout is None:
        timeout = 60.0 + 10.0 * start.duration
    if not timeout > 0:
        raise ParameterError(f"timeout must be > 0 s, got {timeout!r}")
    return CheckedRun(out, bag, ctl_values, sim_values, schedule, progress, timeout)
