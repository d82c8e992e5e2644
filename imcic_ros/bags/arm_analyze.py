"""The report of a recorded run of a URDF arm: the figures of the in-process robot run
(`sim.urdf.task_run.task_metrics`: the free-space deviation, the first contact, the impact
force, the contact lost in the slide, σ of eq. (46) per task axis, RMS and max, in the free and
the contact phases, contact being a force into the recorded wall along its normal), from the
bag alone (`arm_reader`), one per segment between parameter changes (`timeline.segment_spans`).

σ is computed as the in-process run computes it (`task_run.run_sigma`: ẍ from the sampled ẋ by
central differences over the control period), from the controller's measurements (`metrics`)
and, where the bag has the simulator's ground truth, from the true state and force
(`metrics_true`: the in-process run's own figures, which take the plant's contact force).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from imcic_ros.analysis.arm_animate import WallAxes, animate_arm
from imcic_ros.bags.arm_reader import ArmRecording, read_arm_recording
from imcic_ros.bags.recovery import BagError
from imcic_ros.bags.timeline import controller_values, run_name, segment_spans
from imcic_ros.core.parameters import CONTROLLER_NODE, specs
from imcic_ros.core.robot.description import read_description
from imcic_ros.sim.urdf.contact import WallPlane
from imcic_ros.sim.urdf.task_run import TaskMetrics, TaskRun, TaskRunSettings, describe, run_sigma, task_metrics

__all__ = ["ArmReport", "analyze_arm_bag", "animate_arm_bag", "arm_task_runs"]


@dataclass(frozen=True)
class ArmReport:
    """One segment of a URDF arm's run: where it was read, the arm (robot name, tool frame,
    task axes), law and payload (kg), the wall (point m, unit normal), samples and span (s),
    the figures from the controller's measurements and from the truth (None: no truth)."""

    bag: str
    name: str
    segment: int
    t_start: float
    t_end: float
    robot: str
    tool_frame: str
    axes: tuple[str, ...]
    law: str
    payload_mass: float
    wall_point: tuple[float, float, float]
    wall_normal: tuple[float, float, float]
    samples: int
    metrics: TaskMetrics
    metrics_true: TaskMetrics | None
    notes: tuple[str, ...] = ()

    def to_json(self) -> dict[str, Any]:
        """The report as JSON values (NaN as null)."""
        def clean(v: Any) -> Any:
            if isinstance(v, float):
                return None if math.isnan(v) else v
            if isinstance(v, (list, tuple)):
                return [clean(x) for x in v]
            if isinstance(v, dict):
                return {k: clean(x) for k, x in v.items()}
            return v

        return {"kind": "urdf", **clean(dataclasses.asdict(self))}

    def describe(self) -> str:
        """The report as text: a head line, then `task_run.describe`'s lines (and the truth's)."""
        head = (f"{self.name}: {self.robot} ({self.tool_frame}), {self.law}, payload {self.payload_mass:g} kg, "
                f"{self.samples} samples {self.t_start:.3f}-{self.t_end:.3f} s, wall through "
                f"{list(self.wall_point)} normal {[round(v, 6) for v in self.wall_normal]}")
        lines = [head, *("  " + line for line in describe(self.metrics, self.axes).splitlines())]
        if self.metrics_true is not None:
            lines.append("  from the true state and force:")
            lines += ["    " + line for line in describe(self.metrics_true, self.axes).splitlines()]
        return "\n".join(lines)


def arm_task_runs(rec: ArmRecording) -> list[tuple[TaskRun, TaskRun | None, dict[str, Any], dict[str, Any]]]:
    """Per segment of `rec`: (the run as the controller measured it, as the truth has it or
    None, the controller's and the simulator's parameters in force), as `task_run.TaskRun`s
    whose settings hold the segment's law, impedance, payload and control period."""
    out = []
    first = controller_values(rec.parameters)
    for start, end, ctl, sim in segment_spans(rec.parameters, rec.changes, float(rec.t[0]), float(rec.t[-1]) + 1e-9):
        now = (rec.t >= start) & (rec.t < end)
        if np.count_nonzero(now) < 3:
            continue
        # The segment's settings as the controller took its changes (`check_parameters`).
        changed = {k: v for k, v in ctl.items() if k in specs(CONTROLLER_NODE) and first.get(k) != v}
        arm = rec.controller.check_parameters(changed) if changed else rec.controller.settings
        config = arm.law_config
        settings = TaskRunSettings(law=arm.law_name, impedance=config.impedance,
                                   payload_mass=float(sim["payload_mass"]), period=float(config.period))
        measured = TaskRun(t=rec.t[now], q=rec.q[now], dq=rec.dq[now], x=rec.x[now], dx=rec.dx[now], xd=rec.xd[now],
                           dxd=rec.dxd[now], ddxd=rec.ddxd[now], f_ext=rec.f_ext[now], tau=rec.tau[now],
                           settings=settings, mbar=math.nan, inertia_range=(math.nan, math.nan))
        truth = None
        if rec.truth is not None:
            x, dx, f = rec.truth
            truth = dataclasses.replace(measured, x=x[now], dx=dx[now], f_ext=f[now])
        out.append((measured, truth, ctl, sim))
    return out


def _wall(rec: ArmRecording, why: str) -> WallPlane:
    """The recorded run's wall; BagError saying `why` it is needed when the run names none."""
    if rec.wall is None:
        raise BagError(
            f"{rec.path}: the run names no wall (no simulator's wall.point and wall.normal in the bag, and "
            f"{rec.controller.settings.model.tool_frame}'s arm has no known task): {why}"
        )
    return rec.wall


def analyze_arm_bag(path: Path | str, namespace: str | None = None) -> list[ArmReport]:
    """One `ArmReport` per segment of the URDF arm's run in `path` (`namespace` as in
    `bags.reader.read_recording`). BagError for a run without a wall (neither the simulator's
    `wall.point`, `wall.normal` nor a known task's), whose contact cannot be told."""
    rec = read_arm_recording(path, namespace)
    wall = _wall(rec, "contact cannot be told")
    name = run_name(rec.path)
    robot = read_description(rec.controller.settings.source.text, rec.controller.settings.source.name).robot
    parts = arm_task_runs(rec)
    reports = []
    for i, (measured, truth, ctl, sim) in enumerate(parts):
        true_figures = None
        if truth is not None and np.isfinite(truth.x).all():
            true_figures = task_metrics(truth, wall)
        reports.append(ArmReport(
            bag=str(rec.path), name=name if len(parts) == 1 else f"{name}#{i}", segment=i,
            t_start=float(measured.t[0]), t_end=float(measured.t[-1]), robot=robot,
            tool_frame=rec.controller.settings.model.tool_frame, axes=rec.axes, law=str(ctl["law"]),
            payload_mass=float(sim["payload_mass"]), wall_point=wall.point, wall_normal=wall.normal,
            samples=len(measured.t), metrics=task_metrics(measured, wall), metrics_true=true_figures,
            notes=tuple(rec.notes),
        ))
    return reports


def animate_arm_bag(path: Path | str, out: Path, frame_period: float = 0.02, namespace: str | None = None,
                    progress: Callable[[int, int], None] | None = None) -> Path:
    """`analysis.arm_animate.animate_arm` of the URDF arm's run in `path`: its polyline from the
    model's kinematics at each recorded q (`UrdfArm.joint_origins`), the reference, the
    controller's F_e and σ of its first segment (`task_run.run_sigma`), in the recorded wall's
    axes. A planar task space's (x, y) are drawn at the tool's height."""
    rec = read_arm_recording(path, namespace)
    wall = _wall(rec, "there are no wall axes to draw it in")
    model = rec.controller.settings.model
    points = np.array([model.joint_origins(q) for q in rec.q])
    m = len(rec.axes)
    xd, f_ext = np.zeros((len(rec.t), 3)), np.zeros((len(rec.t), 3))
    xd[:, :m], f_ext[:, :m] = rec.xd, rec.f_ext
    if m < 3:
        xd[:, m:] = points[:, -1, m:]
    measured, _, ctl, sim = arm_task_runs(rec)[0]
    sigma = np.full((len(rec.t), m), np.nan)
    sigma[: len(measured.t)] = run_sigma(measured)
    axes = WallAxes.of(wall.point, wall.normal, xd, points[0, 0])
    title = f"{run_name(rec.path)}: {ctl['law']} on {model.tool_frame}'s arm, payload {sim['payload_mass']:g} kg"
    return animate_arm(rec.t, points, xd, f_ext, sigma, axes, out, frame_period, title, rec.axes, progress)
