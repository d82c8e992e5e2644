"""The report of a recorded run of a URDF arm: the figures of the in-process robot run
(`sim.urdf.task_run.task_metrics`: the free-space deviation, the first contact, the impact
force, the contact lost in the slide, σ of eq. (46) per task axis, RMS and max, in the free and
the contact phases, contact being a force into the recorded wall along its normal), from the
bag alone (`arm_reader`), one per segment between parameter changes (`timeline.segment_spans`).

σ is computed as the in-process run computes it (`task_run.run_sigma`: ẍ from the sampled ẋ by
central differences over the control period), from the controller's measurements (`metrics`)
and, where the bag has the simulator's ground truth, from the true state and force
(`metrics_true`: the in-process run's own figures, which take the plant's contact force).

On a pose (`task.space: pose`) these figures are the position rows' (x, y, z) as on the
position task, and the rotational rows' come beside them (`rotation`, `rotation_true`:
`sim.urdf.rotation_metrics`): the orientation error |e_R| and σ on rx, ry, rz (N·m) in the same
phases.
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
from imcic_ros.core.impedance import Impedance
from imcic_ros.core.parameters import CONTROLLER_NODE, specs
from imcic_ros.core.robot.description import read_description
from imcic_ros.sim.urdf.contact import WallPlane
from imcic_ros.sim.urdf.rotation_metrics import (
    RotationMetrics,
    RotationRun,
    describe_rotation,
    rotation_metrics,
    rotation_sigma,
)
from imcic_ros.sim.urdf.task_run import (
    TaskMetrics,
    TaskRun,
    TaskRunSettings,
    describe,
    run_sigma,
    task_metrics,
    task_phases,
)

__all__ = ["ArmReport", "ArmSegment", "analyze_arm_bag", "analyze_arm_segments", "animate_arm_bag", "arm_task_runs"]


@dataclass(frozen=True)
class ArmReport:
    """One segment of a URDF arm's run: where it was read, the arm (robot name, tool frame,
    task axes), law and payload (kg), the wall (point m, unit normal), samples and span (s),
    the figures from the controller's measurements and from the truth (None: no truth); on a
    pose the rotational rows' figures from each (None: a task without orientation, or no
    truth)."""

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
    rotation: RotationMetrics | None = None
    rotation_true: RotationMetrics | None = None

    def to_json(self) -> dict[str, Any]:
        """The report as JSON values (NaN as null); `rotation` and `rotation_true` only on a pose."""
        def clean(v: Any) -> Any:
            if isinstance(v, float):
                return None if math.isnan(v) else v
            if isinstance(v, (list, tuple)):
                return [clean(x) for x in v]
            if isinstance(v, dict):
                return {k: clean(x) for k, x in v.items()}
            return v

        values = clean(dataclasses.asdict(self))
        if self.rotation is None:
            del values["rotation"], values["rotation_true"]
        return {"kind": "urdf", **values}

    def describe(self) -> str:
        """The report as text: a head line, then `task_run.describe`'s lines (and the truth's)."""
        head = (f"{self.name}: {self.robot} ({self.tool_frame}), {self.law}, payload {self.payload_mass:g} kg, "
                f"{self.samples} samples {self.t_start:.3f}-{self.t_end:.3f} s, wall through "
                f"{list(self.wall_point)} normal {[round(v, 6) for v in self.wall_normal]}")
        lines = [head, *("  " + line for line in self._figures(self.metrics, self.rotation))]
        if self.metrics_true is not None:
            lines.append("  from the true state and force:")
            lines += ["    " + line for line in self._figures(self.metrics_true, self.rotation_true)]
        return "\n".join(lines)

    def _figures(self, metrics: TaskMetrics, rotation: RotationMetrics | None) -> list[str]:
        """`task_run.describe`'s lines on the position axes, then a pose's rotational ones."""
        p = len(metrics.sigma_rms_free)
        lines = describe(metrics, self.axes[:p]).splitlines()
        return lines if rotation is None else lines + describe_rotation(rotation, self.axes[p:]).splitlines()


@dataclass(frozen=True)
class ArmSegment:
    """One segment of a recorded URDF arm's run: its position rows as the controller measured
    them and as the truth has them (None: no truth), as `task_run.TaskRun`s whose settings
    hold the segment's law, impedance, payload and control period; on a pose its rotational
    rows the same two ways (None: a task without orientation, or no truth); the controller's
    and the simulator's parameters in force."""

    measured: TaskRun
    truth: TaskRun | None
    rotation: RotationRun | None
    rotation_true: RotationRun | None
    controller: dict[str, Any]
    sim: dict[str, Any]


def arm_task_runs(rec: ArmRecording) -> list[ArmSegment]:
    """The `ArmSegment`s of `rec`, one per segment between parameter changes with 3 samples
    or more."""
    out = []
    first = controller_values(rec.parameters)
    p = rec.controller.position_axes
    pose = len(rec.axes) > p
    for start, end, ctl, sim in segment_spans(rec.parameters, rec.changes, float(rec.t[0]), float(rec.t[-1]) + 1e-9):
        now = (rec.t >= start) & (rec.t < end)
        if np.count_nonzero(now) < 3:
            continue
        # The segment's settings as the controller took its changes (`check_parameters`).
        changed = {k: v for k, v in ctl.items() if k in specs(CONTROLLER_NODE) and first.get(k) != v}
        arm = rec.controller.check_parameters(changed) if changed else rec.controller.settings
        config = arm.law_config
        imp, rotational = config.impedance, None
        if pose:
            d = config.impedance.as_dict()
            imp, rotational = (Impedance(d["mass"][rows], d["damping"][rows], d["stiffness"][rows])
                               for rows in (slice(0, p), slice(p, None)))
        settings = TaskRunSettings(law=arm.law_name, impedance=imp, payload_mass=float(sim["payload_mass"]),
                                   period=float(config.period))
        if rotational is not None:
            settings = dataclasses.replace(settings, space="pose", rotational_impedance=rotational)
        measured = TaskRun(t=rec.t[now], q=rec.q[now], dq=rec.dq[now], x=rec.x[now, :p], dx=rec.dx[now, :p],
                           xd=rec.xd[now, :p], dxd=rec.dxd[now, :p], ddxd=rec.ddxd[now, :p], f_ext=rec.f_ext[now, :p],
                           tau=rec.tau[now], settings=settings, mbar=math.nan, inertia_range=(math.nan, math.nan),
                           orientation_error=rec.x[now, p:] if pose else None)
        rotation = None
        if rotational is not None:
            rotation = RotationRun(t=measured.t, error=rec.x[now, p:], omega=rec.dx[now, p:], reference=rec.xd[now, p:],
                                   reference_rate=rec.dxd[now, p:], reference_acceleration=rec.ddxd[now, p:],
                                   moment=rec.f_ext[now, p:], impedance=rotational, period=settings.period)
        truth = rotation_true = None
        if rec.truth is not None:
            x, dx, f = rec.truth
            truth = dataclasses.replace(measured, x=x[now, :p], dx=dx[now, :p], f_ext=f[now, :p],
                                        orientation_error=x[now, p:] if pose else None)
            if rotation is not None:
                rotation_true = dataclasses.replace(rotation, error=x[now, p:], omega=dx[now, p:], moment=f[now, p:])
        out.append(ArmSegment(measured, truth, rotation, rotation_true, ctl, sim))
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
    return [report for report, _ in analyze_arm_segments(path, namespace)]


def analyze_arm_segments(path: Path | str, namespace: str | None = None) -> list[tuple[ArmReport, ArmSegment]]:
    """`analyze_arm_bag`'s reports, each with the segment it reports (its samples, for figures)."""
    rec = read_arm_recording(path, namespace)
    wall = _wall(rec, "contact cannot be told")
    name = run_name(rec.path)
    robot = read_description(rec.controller.settings.source.text, rec.controller.settings.source.name).robot
    parts = arm_task_runs(rec)
    reports: list[tuple[ArmReport, ArmSegment]] = []
    for i, part in enumerate(parts):
        measured, truth, ctl, sim = part.measured, part.truth, part.controller, part.sim
        true_figures = true_rotation = None
        if truth is not None and np.isfinite(truth.x).all():
            true_figures = task_metrics(truth, wall)
            if part.rotation_true is not None:
                true_rotation = rotation_metrics(part.rotation_true, task_phases(truth, wall))
        rotation = None if part.rotation is None else rotation_metrics(part.rotation, task_phases(measured, wall))
        reports.append((ArmReport(
            bag=str(rec.path), name=name if len(parts) == 1 else f"{name}#{i}", segment=i,
            t_start=float(measured.t[0]), t_end=float(measured.t[-1]), robot=robot,
            tool_frame=rec.controller.settings.model.tool_frame, axes=rec.axes, law=str(ctl["law"]),
            payload_mass=float(sim["payload_mass"]), wall_point=wall.point, wall_normal=wall.normal,
            samples=len(measured.t), metrics=task_metrics(measured, wall), metrics_true=true_figures,
            notes=tuple(rec.notes), rotation=rotation, rotation_true=true_rotation,
        ), part))
    return reports


def animate_arm_bag(path: Path | str, out: Path, frame_period: float = 0.02, namespace: str | None = None,
                    progress: Callable[[int, int], None] | None = None) -> Path:
    """`analysis.arm_animate.animate_arm` of the URDF arm's run in `path`: its polyline from the
    model's kinematics at each recorded q (`UrdfArm.joint_origins`), the reference, the
    controller's F_e and σ of its first segment (`task_run.run_sigma`; a pose's rotational
    rows `rotation_metrics.rotation_sigma`, N·m), in the recorded wall's axes. A planar task
    space's (x, y) are drawn at the tool's height."""
    rec = read_arm_recording(path, namespace)
    wall = _wall(rec, "there are no wall axes to draw it in")
    model = rec.controller.settings.model
    points = np.array([model.joint_origins(q) for q in rec.q])
    p = rec.controller.position_axes
    xd, f_ext = np.zeros((len(rec.t), 3)), np.zeros((len(rec.t), 3))
    xd[:, :p], f_ext[:, :p] = rec.xd[:, :p], rec.f_ext[:, :p]
    if p < 3:
        xd[:, p:] = points[:, -1, p:]
    part = arm_task_runs(rec)[0]
    k = len(part.measured.t)
    sigma = np.full((len(rec.t), len(rec.axes)), np.nan)
    sigma[:k, :p] = run_sigma(part.measured)
    if part.rotation is not None:
        sigma[:k, p:] = rotation_sigma(part.rotation)
    axes = WallAxes.of(wall.point, wall.normal, xd, points[0, 0])
    title = (f"{run_name(rec.path)}: {part.controller['law']} on {model.tool_frame}'s arm, payload "
             f"{part.sim['payload_mass']:g} kg")
    return animate_arm(rec.t, points, xd, f_ext, sigma, axes, out, frame_period, title, rec.axes, progress)
