"""The paper's figures 7-9 of a URDF arm's runs, drawn as the planar arm's are, in the wall's
own coordinates: the runs of experiment 1 for `imcic paper --robot NAME` (`robot_figures`), and
the segments of recorded runs for `imcic analyze BAG --plots DIR` (`bag_figures`).

The planar figures show x along the wall and y toward it; here the same two axes are the
task's slide direction u and its normal n (core/robot/tasks.py `RobotTask`), measured from the
wall's point, so a figure of the Panda reads like the paper's. A recorded run has its wall's
point and normal (`ArmReport.wall_point`, `wall_normal`) and u along its reference path, as
`imcic animate` draws it (`analysis.arm_animate.WallAxes.of`). The third direction (n × u) is
the one the planar arm has not; σ is drawn on the base frame's x, y and z, as the tables give it.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from imcic_ros.analysis.arm_animate import WallAxes
from imcic_ros.analysis.plots import law_style, save_figure
from imcic_ros.bags.arm_analyze import ArmReport, ArmSegment
from imcic_ros.core.robot.tasks import RobotTask
from imcic_ros.sim.urdf.contact import WallPlane
from imcic_ros.sim.urdf.task_run import (
    IMPACT_S,
    SLIDE_END_S,
    SLIDE_START_S,
    TaskMetrics,
    TaskRun,
    run_sigma,
    wall_press,
)

__all__ = ["bag_figures", "robot_figures"]

#: The runs' colours, in ROBOT_RUNS's order.
COLORS = ("tab:green", "tab:blue", "tab:red", "tab:purple")
#: |σ| is drawn on a log axis; exact zeros are lifted to this floor, N (ideal sensors leave σ
#: of the robots' runs at 1e-5-1e-3 N, below the planar figures' floor).
FLOOR = 1e-8


def _wall_axes(wall: RobotTask | WallAxes) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(point, u, n): the wall's point (3,) m, the slide direction and the normal (unit)."""
    if isinstance(wall, WallAxes):
        point, u, n = wall.point, wall.slide, wall.normal
    else:
        point, u, n = np.asarray(wall.wall_point, float), np.asarray(wall.slide, float), np.asarray(wall.normal, float)
    return point, u / np.linalg.norm(u), n / np.linalg.norm(n)


def robot_figures(
    out: Path, robot: str, wall: RobotTask | WallAxes, runs: Sequence[tuple[str, TaskRun, TaskMetrics, str | None]],
    stem: str = "",
) -> list[Path]:
    """OUT/STEMfig7_paths.png, STEMfig8_force.png and STEMfig9_sigma.png of `runs` ((label, run,
    metrics, law) each: a law is drawn in its colour, a run without one in COLORS's) on
    `robot`'s wall: its task's, or a wall's point, normal and slide direction. The slide
    (SLIDE_START_S to SLIDE_END_S) is shaded where the runs' time has it."""
    out.mkdir(parents=True, exist_ok=True)
    p, u, n = _wall_axes(wall)
    plane = WallPlane(point=tuple(p.tolist()), normal=tuple(n.tolist()))
    styles: list[dict[str, Any]] = [
        {**law_style(law), "label": label} if law is not None else {"color": COLORS[i % len(COLORS)], "label": label}
        for i, (label, _, _, law) in enumerate(runs)
    ]
    written = []

    fig, ax = plt.subplots(figsize=(7, 5))
    first = runs[0][1]
    ax.plot((first.xd - p) @ u, -((first.xd - p) @ n), "k--", lw=1, label="desired")
    for (_, run, _, _), style in zip(runs, styles):
        ax.plot((run.x - p) @ u, -((run.x - p) @ n), lw=1.2, **style)
    ax.axhline(0.0, color="0.5", lw=3, alpha=0.5, label="wall")
    ax.set(
        xlabel="along the wall, u (m)",
        ylabel="toward the wall, -n (m)",
        title=f"Fig. 7 on the {robot}: the tool's path in the wall's plane of motion",
    )
    ax.legend(fontsize=8)
    written.append(save_figure(fig, out / f"{stem}fig7_paths.png"))

    fig, axes = plt.subplots(1, 2, figsize=(12, 4))
    for (_, run, _, _), style in zip(runs, styles):
        for a in axes:
            a.plot(run.t, wall_press(run, plane), lw=1, **style)
    contacts = [m.first_contact_s for _, _, m, _ in runs if m.first_contact_s is not None]
    if contacts:
        t_c = min(contacts)
        axes[1].set_xlim(t_c - 0.05, t_c + IMPACT_S)
    axes[0].set(xlabel="t (s)", ylabel="force into the wall (N)", title=f"Fig. 8 on the {robot}: contact force")
    axes[1].set(xlabel="t (s)", ylabel="force into the wall (N)", title=f"the first {IMPACT_S:g} s of contact")
    start = max(SLIDE_START_S, min(float(run.t[0]) for _, run, _, _ in runs))
    end = min(SLIDE_END_S, max(float(run.t[-1]) for _, run, _, _ in runs))
    if start < end:
        axes[0].axvspan(start, end, color="0.9", zorder=0, label="the slide")
    axes[0].legend(fontsize=8)
    written.append(save_figure(fig, out / f"{stem}fig8_force.png"))

    fig, axes = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    for (_, run, _, _), style in zip(runs, styles):
        sigma = np.maximum(np.abs(run_sigma(run)), FLOOR)
        for axis, a in enumerate(axes):
            a.semilogy(run.t, sigma[:, axis], lw=0.7, **style)
    for a, name in zip(axes, "xyz"):
        a.set(ylabel=f"|σ_{name}| (N)")
        if contacts:
            a.axvline(min(contacts), color="0.4", lw=0.8, ls=":")
    axes[0].set_title(f"Fig. 9 on the {robot}: the impedance error of eq. (46) on the base axes")
    axes[-1].set_xlabel("t (s)")
    axes[0].legend(fontsize=8)
    written.append(save_figure(fig, out / f"{stem}fig9_sigma.png"))
    return written


def bag_figures(out: Path, parts: Sequence[tuple[ArmReport, ArmSegment]]) -> list[Path]:
    """`robot_figures` of recorded URDF arms' segments (`bags.arm_analyze.analyze_arm_segments`):
    one set per arm and wall, OUT/ROBOT_fig7_paths.png, ... (ROBOT-2_... for the arm's second
    wall, and so on), a line per segment from the controller's measurements, labelled with the
    segment's name and law and drawn in the law's colour when no two segments share a law. The
    slide direction is the reference path's in the wall's plane (`WallAxes.of`)."""
    groups: dict[tuple[str, tuple[float, ...], tuple[float, ...]], list[tuple[ArmReport, ArmSegment]]] = {}
    for report, part in parts:
        groups.setdefault((report.robot, report.wall_point, report.wall_normal), []).append((report, part))
    written: list[Path] = []
    walls: dict[str, int] = {}
    for (robot, point, normal), group in groups.items():
        walls[robot] = walls.get(robot, 0) + 1
        stem = robot if walls[robot] == 1 else f"{robot}-{walls[robot]}"
        axes = WallAxes.of(point, normal, np.concatenate([part.measured.xd for _, part in group]))
        laws = [report.law for report, _ in group]
        distinct = len(set(laws)) == len(laws)
        runs = [(f"{report.name}: {law_style(report.law)['label']}", part.measured, report.metrics,
                 report.law if distinct else None) for report, part in group]
        written += robot_figures(out, robot, axes, runs, stem=f"{stem}_")
    return written
