"""A pose task's figures on its rotational rows (rx, ry, rz): the orientation error and σ of
eq. (46) in N·m, beside `task_run.TaskMetrics`' figures of the position rows.

On a pose the task's rotational coordinates are the orientation error e_R = log(R R_dᵀ) (rad,
base frame; R_d the tool's rotation at activation), their rates the tool's angular velocity ω
(rad/s, base frame), their force the F/T sensor's moment about the tool's origin in the base
frame (N·m). σ on them is eq. (46) with the rotational impedance (Md kg·m², Bd N·m·s/rad, Kd
N·m/rad), ë from the sampled ω by central differences over the control period, as
`task_run.run_sigma` takes ẍ on the position rows; its phases are the position rows'
(`task_run.task_phases`: a force into the wall along its normal).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from imcic_ros.core.impedance import Impedance, impedance_error
from imcic_ros.sim.urdf.task_run import TaskPhases, abs_max, rms

__all__ = ["RotationMetrics", "RotationRun", "describe_rotation", "rotation_metrics", "rotation_sigma"]

Vec = NDArray[np.float64]


@dataclass(frozen=True)
class RotationRun:
    """A pose run's rotational rows, one row per step: t (k,) s; the orientation error e_R,
    its reference, rate and acceleration (k, 3), rad, rad/s, rad/s²; ω (k, 3) rad/s; the
    moment (k, 3) N·m; all in the base frame; the rotational impedance (three axes) and the
    control period L, s."""

    t: Vec
    error: Vec
    omega: Vec
    reference: Vec
    reference_rate: Vec
    reference_acceleration: Vec
    moment: Vec
    impedance: Impedance
    period: float


@dataclass(frozen=True)
class RotationMetrics:
    """The rotational figures of one run: |e_R| (rad), its max, when (s) and RMS over the
    run; σ of eq. (46) on rx, ry, rz (N·m), RMS and max in the free and the contact phases
    (`task_run.TaskPhases`)."""

    orientation_error_max_rad: float
    orientation_error_max_s: float
    orientation_error_rms_rad: float
    sigma_rms_free: tuple[float, ...]
    sigma_max_free: tuple[float, ...]
    sigma_rms_contact: tuple[float, ...]
    sigma_max_contact: tuple[float, ...]


def rotation_sigma(run: RotationRun) -> Vec:
    """σ of eq. (46) on the rotational rows of `run` (k, 3), N·m; ë from the sampled ω
    (central differences)."""
    dde = np.gradient(run.omega, run.period, axis=0)
    return impedance_error(run.impedance, run.reference, run.reference_rate, run.reference_acceleration, run.error,
                           run.omega, dde, run.moment)


def rotation_metrics(run: RotationRun, phases: TaskPhases) -> RotationMetrics:
    """`RotationMetrics` of `run` in the phases of its position rows (`task_run.task_phases`)."""
    sigma = rotation_sigma(run)
    error = np.linalg.norm(run.error, axis=1)
    worst = int(np.argmax(error))
    return RotationMetrics(
        orientation_error_max_rad=float(error[worst]),
        orientation_error_max_s=float(run.t[worst]),
        orientation_error_rms_rad=float(np.sqrt(np.mean(error * error))),
        sigma_rms_free=rms(sigma[phases.free]),
        sigma_max_free=abs_max(sigma[phases.free]),
        sigma_rms_contact=rms(sigma[phases.contact]),
        sigma_max_contact=abs_max(sigma[phases.contact]),
    )


def describe_rotation(metrics: RotationMetrics, axes: Sequence[str] = ("rx", "ry", "rz")) -> str:
    """One line per figure, for a report (after `task_run.describe`'s)."""
    m = metrics
    lines = [f"orientation error |e_R| max {m.orientation_error_max_rad:.4g} rad at {m.orientation_error_max_s:.3f} s, "
             f"RMS {m.orientation_error_rms_rad:.4g} rad"]
    for name, values in (("σ RMS free", m.sigma_rms_free), ("σ max free", m.sigma_max_free),
                         ("σ RMS contact", m.sigma_rms_contact), ("σ max contact", m.sigma_max_contact)):
        lines.append(f"{name}: " + ", ".join(f"{a} {v:.4g}" for a, v in zip(axes, values)) + " N·m")
    return "\n".join(lines)
