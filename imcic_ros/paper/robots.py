"""`imcic paper --robot NAME`: the paper's experiment 1 on a URDF arm, in process.

The task is the robot's (core/robot/tasks.py: the planar task's knots against a table in front
of the arm), held by the tool's position; the runs are those of experiment 1 for each of the
four laws (DB-IC, PB-IC and IM-IC through the controller's model of the arm, core/laws/
model_based.py; the proposed law on the task axes) with the controller's model 10 % light,
without and with the unknown 6 kg payload, and with the payload again against joint friction
with stiction on every joint (the planar arm's shoulder values, c = 2.0 N·m, b = 0.614 N·m·s/rad,
*assumed*: the robots' URDFs give none). Sensors are ideal, as in the `paper` profile.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from contextlib import nullcontext
from dataclasses import asdict, replace
from functools import partial
from pathlib import Path
from types import MappingProxyType
from typing import Any, NamedTuple

from imcic_ros.core.laws import LAWS, law_class
from imcic_ros.core.robot.tasks import ROBOT_TASKS, default_urdf_dir, robot_task
from imcic_ros.sim.urdf.task_run import TaskMetrics, TaskRun, TaskRunSettings, run_task, task_metrics

__all__ = [
    "ROBOTS",
    "ROBOT_GAINS",
    "ROBOT_LAWS",
    "ROBOT_RUNS",
    "RobotResult",
    "robot_markdown",
    "run_robot",
    "write_robot_results",
]

#: The robots `--robot` takes: every task but the planar arm's (that is `imcic paper` itself).
ROBOTS = tuple(name for name in ROBOT_TASKS if name != "planar")

#: The law's own gains per robot, as `imcic tune --robot NAME` chose them (imcic_ros/tuning.py
#: `tune_robot`; docs/results.md): g·M̄x as a fraction of the stable window's top along the
#: task, and the null-space posture's K_n (N·m/rad) and B_n (N·m·s/rad); `TaskRunSettings` fields.
ROBOT_GAINS: Mapping[str, Mapping[str, Any]] = MappingProxyType(
    {
        "panda": MappingProxyType({"mbar_fraction": 0.95, "posture_stiffness": 10.0, "posture_damping": 2.0}),
        "ur5": MappingProxyType({"mbar_fraction": 0.95, "posture_stiffness": 10.0, "posture_damping": 2.0}),
    }
)

#: The runs, by their label in the table (each with the robot's ROBOT_GAINS).
ROBOT_RUNS: tuple[tuple[str, TaskRunSettings], ...] = (
    ("no payload", TaskRunSettings()),
    ("6 kg payload", TaskRunSettings(payload_mass=6.0)),
    ("6 kg payload, joint friction", TaskRunSettings(payload_mass=6.0, joint_coulomb=2.0, joint_viscous=0.614)),
)


#: The laws `--robot` runs by default, in the planar tables' order.
ROBOT_LAWS = tuple(LAWS)
#: The run whose samples the figures draw, one line per law (the paper's Figs. 7-9 compare the
#: laws with the payload).
FIGURE_RUN = "6 kg payload"


class RobotResult(NamedTuple):
    """One of ROBOT_RUNS with one law on a robot: the law, the run's label, the effective g·M̄x
    (kg; the proposed law's), the paper's figures of the run and the run's samples."""

    law: str
    label: str
    mbar: float
    metrics: TaskMetrics
    run: TaskRun


def run_robot(
    robot: str,
    urdf_dir: str | Path | None = None,
    progress: Callable[[int, int], None] | None = None,
    laws: Sequence[str] = ROBOT_LAWS,
    jobs: int = 2,
) -> list[RobotResult]:
    """Each of ROBOT_RUNS on `robot` with each of `laws`, in `jobs` processes (each run is
    deterministic: the results do not depend on `jobs`), in the order law by law."""
    robot_task(robot)  # an unknown robot is refused here, before any worker starts
    where = default_urdf_dir() if urdf_dir is None else Path(urdf_dir)
    cases = [(law, label, replace(settings, law=law, **ROBOT_GAINS.get(robot, {})))
             for law in laws for label, settings in ROBOT_RUNS]
    one = partial(_one_run, robot, where)
    out: list[RobotResult] = []
    with ProcessPoolExecutor(max_workers=jobs) if jobs > 1 else nullcontext() as pool:
        for result in map(one, cases) if pool is None else pool.map(one, cases):
            out.append(result)
            if progress is not None:
                progress(len(out), len(cases))
    return out


def _one_run(robot: str, where: Path, case: tuple[str, str, TaskRunSettings]) -> RobotResult:
    """One case of `run_robot` (in a worker: the task is looked up by the robot's name)."""
    law, label, settings = case
    task = robot_task(robot)
    run = run_task(task, where, settings)
    return RobotResult(law, label, run.mbar, task_metrics(run, task), run)


def _axes(values: Sequence[float]) -> str:
    """One figure per axis; "–" where the phase never came (σ in contact of a run without one)."""
    return " / ".join(f"{v:.3g}" if math.isfinite(v) else "–" for v in values)


def robot_markdown(robot: str, results: Sequence[RobotResult]) -> str:
    """The table of `run_robot`'s results, in the planar tables' columns (σ per base axis)."""
    lines = [
        f"## Experiment 1 on the {robot}: 10 % model error, the table task",
        "",
        "| law | run | g·M̄x kg | max free deviation mm | impact force N | first contact s "
        "| contact lost in the slide s | σ free RMS x / y / z N | σ contact RMS x / y / z N "
        "| σ contact max x / y / z N |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for law, label, mbar, m, _ in results:
        first = "–" if m.first_contact_s is None else f"{m.first_contact_s:.3g}"
        cls = law_class(law)
        gain = f"{mbar:.3f}" if "tde.mbar" in cls.per_axis else "–"
        lines.append(
            f"| {cls.title} | {label} | {gain} | {m.free_deviation_mm:.3g} | {m.impact_force_n:.3g} | {first} | "
            f"{m.contact_lost_s:.3g} | {_axes(m.sigma_rms_free)} | {_axes(m.sigma_rms_contact)} | "
            f"{_axes(m.sigma_max_contact)} |"
        )
    return "\n".join(lines)


def write_robot_results(out: Path, robot: str, results: Sequence[RobotResult], plots: bool = True) -> list[Path]:
    """OUT/robot.json ({"robot": NAME, "runs": [{"run", "mbar", metrics...}]}), OUT/robot.md
    and, with `plots`, the figures 7-9 (paper/robot_figures.py)."""
    out.mkdir(parents=True, exist_ok=True)
    runs = [{"law": r.law, "run": r.label, "mbar": r.mbar, **asdict(r.metrics)} for r in results]
    js, md = out / "robot.json", out / "robot.md"
    js.write_text(json.dumps({"robot": robot, "runs": runs}, indent=2) + "\n")
    md.write_text(robot_markdown(robot, results) + "\n")
    written = [js, md]
    if plots:
        from imcic_ros.paper.robot_figures import robot_figures

        laws = list(dict.fromkeys(r.law for r in results))
        drawn = (
            [(law_class(r.law).title, r.run, r.metrics, r.law) for r in results if r.label == FIGURE_RUN]
            if len(laws) > 1
            else [(r.label, r.run, r.metrics, None) for r in results]
        )
        written += robot_figures(out, robot, robot_task(robot), drawn)
    return written
