"""`imcic paper --robot NAME`: the paper's experiment 1 on a URDF arm, in process.

The task is the robot's (core/robot/tasks.py: the planar task's knots against a table in front
of the arm), held by the tool's position; the runs are those of experiment 1 that the arm can
run today: the proposed law (the one law written for any number of task axes; DB-IC, PB-IC and
IM-IC need the planar arm's closed form) with the controller's model 10 % light, without and
with the unknown 6 kg payload, and with the payload again against joint friction with stiction
on every joint (the planar arm's shoulder values, c = 2.0 N·m, b = 0.614 N·m·s/rad, *assumed*:
the robots' URDFs give none). Sensors are ideal, as in the `paper` profile.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any, NamedTuple

from imcic_ros.core.robot.tasks import ROBOT_TASKS, default_urdf_dir, robot_task
from imcic_ros.sim.urdf.task_run import TaskMetrics, TaskRun, TaskRunSettings, run_task, task_metrics

__all__ = ["ROBOTS", "ROBOT_GAINS", "ROBOT_RUNS", "RobotResult", "robot_markdown", "run_robot", "write_robot_results"]

#: The robots `--robot` takes: every task but the planar arm's (that is `imcic paper` itself).
ROBOTS = tuple(name for name in ROBOT_TASKS if name != "planar")

#: The law's own gains per robot, as `imcic tune --robot NAME` chose them (imcic_ros/tuning.py
#: `tune_robot`; docs/results.md): g·M̄x as a fraction of the stable window's top along the
#: task, and the null-space posture's K_n (N·m/rad) and B_n (N·m·s/rad); `TaskRunSettings` fields.
ROBOT_GAINS: Mapping[str, Mapping[str, Any]] = MappingProxyType({
    "panda": MappingProxyType({"mbar_fraction": 0.95, "posture_stiffness": 10.0, "posture_damping": 2.0}),
    "ur5": MappingProxyType({"mbar_fraction": 0.95, "posture_stiffness": 10.0, "posture_damping": 2.0}),
})

#: The runs, by their label in the table (each with the robot's ROBOT_GAINS).
ROBOT_RUNS: tuple[tuple[str, TaskRunSettings], ...] = (
    ("no payload", TaskRunSettings()),
    ("6 kg payload", TaskRunSettings(payload_mass=6.0)),
    ("6 kg payload, joint friction", TaskRunSettings(payload_mass=6.0, joint_coulomb=2.0, joint_viscous=0.614)),
)


class RobotResult(NamedTuple):
    """One of ROBOT_RUNS on a robot: its label, the effective g·M̄x (kg), the paper's figures
    of the run and the run's samples."""

    label: str
    mbar: float
    metrics: TaskMetrics
    run: TaskRun


def run_robot(
    robot: str, urdf_dir: str | Path | None = None, progress: Callable[[int, int], None] | None = None
) -> list[RobotResult]:
    """Each of ROBOT_RUNS on `robot`."""
    task = robot_task(robot)
    where = default_urdf_dir() if urdf_dir is None else Path(urdf_dir)
    out = []
    for i, (label, settings) in enumerate(ROBOT_RUNS):
        run = run_task(task, where, replace(settings, **ROBOT_GAINS.get(robot, {})))
        out.append(RobotResult(label, run.mbar, task_metrics(run, task), run))
        if progress is not None:
            progress(i + 1, len(ROBOT_RUNS))
    return out


def _axes(values: Sequence[float]) -> str:
    return " / ".join(f"{v:.3g}" for v in values)


def robot_markdown(robot: str, results: Sequence[RobotResult]) -> str:
    """The table of `run_robot`'s results, in the planar tables' columns (σ per base axis)."""
    lines = [
        f"## Experiment 1 on the {robot}: the proposed law, 10 % model error, the table task",
        "",
        "| run | g·M̄x kg | max free deviation mm | impact force N | first contact s | contact lost in the slide s "
        "| σ free RMS x / y / z N | σ contact RMS x / y / z N | σ contact max x / y / z N |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for label, mbar, m, _ in results:
        first = "–" if m.first_contact_s is None else f"{m.first_contact_s:.3g}"
        lines.append(
            f"| {label} | {mbar:.3f} | {m.free_deviation_mm:.3g} | {m.impact_force_n:.3g} | {first} | "
            f"{m.contact_lost_s:.3g} | {_axes(m.sigma_rms_free)} | {_axes(m.sigma_rms_contact)} | "
            f"{_axes(m.sigma_max_contact)} |"
        )
    return "\n".join(lines)


def write_robot_results(out: Path, robot: str, results: Sequence[RobotResult], plots: bool = True) -> list[Path]:
    """OUT/robot.json ({"robot": NAME, "runs": [{"run", "mbar", metrics...}]}), OUT/robot.md
    and, with `plots`, the figures 7-9 (paper/robot_figures.py)."""
    out.mkdir(parents=True, exist_ok=True)
    runs = [{"run": r.label, "mbar": r.mbar, **asdict(r.metrics)} for r in results]
    js, md = out / "robot.json", out / "robot.md"
    js.write_text(json.dumps({"robot": robot, "runs": runs}, indent=2) + "\n")
    md.write_text(robot_markdown(robot, results) + "\n")
    written = [js, md]
    if plots:
        from imcic_ros.paper.robot_figures import robot_figures

        written += robot_figures(out, robot, robot_task(robot), [(r.label, r.run, r.metrics) for r in results])
    return written
