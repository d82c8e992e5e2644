"""The paper's experiment on a URDF arm, in process: a `RobotTask` (core/robot/tasks.py), the
plant of the arm (`UrdfPlant`, its wall the task's plane) and a law, in one loop, no ROS.

Timing is the planar runner's (imcic_ros/sim/simulation.py): at step k the plant is measured,
the law computes τ_k from that measurement, and the plant integrates [t_k, t_k + L] with τ_k
held. The sensors are ideal: the controller reads the true q, q̇ and F_e (base frame).

The controller's side: its model is the arm with every mass scaled by `mass_scale` (the
paper's 10 % model error) and no payload; the task is the tool's position (`position`, m = 3),
the reference the task's knots in the base frame; a redundant arm holds its first posture in
the null space (`NullspacePosture` through the model's dynamically consistent projector; the
posture term adds no task force). The laws that run on any number of task axes run here
(`imc_tde`). Its M̄x is `mbar_fraction` of the stable window's upper end along the task, from
the model's position-task inertia; the fraction and the posture's gains are tuned per arm by
`imcic tune --robot` (imcic_ros/tuning.py; `imcic_ros.paper.robots.ROBOT_GAINS`), the defaults
here are the planar arm's fraction (0.95, its 2.485 kg under the `paper` profile) and a
posture of 50 N·m/rad, 10 N·m·s/rad.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from imcic_ros.core.impedance import Impedance, impedance_error
from imcic_ros.core.laws import LawConfig, law_class
from imcic_ros.core.laws.base import ArmState
from imcic_ros.core.laws.imc_tde import stable_mass_ratios
from imcic_ros.core.parameters import CONTROLLER_NODE, defaults
from imcic_ros.core.robot.tasks import RobotTask, position_inertia_range, task_joints
from imcic_ros.core.robot.urdf_arm import UrdfArm
from imcic_ros.core.task_space import NullspacePosture, TaskSpace
from imcic_ros.core.trajectory import ReferencePoint
from imcic_ros.errors import ParameterError
from imcic_ros.sim.urdf.contact import WallPlane
from imcic_ros.sim.urdf.friction import JointFriction
from imcic_ros.sim.urdf.plant import UrdfPlant

__all__ = ["TaskMetrics", "TaskRun", "TaskRunSettings", "describe", "run_task", "task_metrics"]

Vec = NDArray[np.float64]

#: Section IV-B's impedance on each of the three position axes.
PAPER_IMPEDANCE_3D = Impedance((20.0,) * 3, (900.0,) * 3, (400.0,) * 3)
#: The phases' edges of the task (s), as the planar task's: contact is kept from the hold
#: before the slide to the slide's end.
SLIDE_START_S, SLIDE_END_S = 6.0, 15.0
IMPACT_S = 0.5  # the impact phase: the first 0.5 s of contact
#: `TaskRun`'s sampled fields, in the order `run_task` samples them.
_SAMPLED = ("q", "dq", "x", "dx", "xd", "dxd", "ddxd", "f_ext", "tau")


@dataclass(frozen=True)
class TaskRunSettings:
    """law: the `law` (one that runs on any number of task axes); impedance: Md, Bd, Kd per
    task axis (kg, N·s/m, N/m; the paper's on each of x, y, z); payload_mass: the unknown
    payload at the tool, kg; mass_scale: the controller model's masses over the true ones;
    gravity: the plant's and the model's, m/s² (0: the paper's arm moves in a horizontal
    plane); joint_coulomb (N·m) and joint_viscous (N·m·s/rad): the plant's joint friction on
    every joint, with stiction (None: the URDF's `<dynamics friction damping>`);
    mbar_fraction: see the module; posture_stiffness (N·m/rad) and posture_damping
    (N·m·s/rad): the null-space posture (0, 0: none); period: L, s; duration: s (None: the task's)."""

    law: str = "imc_tde"
    impedance: Impedance = PAPER_IMPEDANCE_3D
    payload_mass: float = 0.0
    mass_scale: float = 0.9
    gravity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    joint_coulomb: float | None = None
    joint_viscous: float | None = None
    mbar_fraction: float = 0.95
    posture_stiffness: float = 50.0
    posture_damping: float = 10.0
    period: float = 0.001
    duration: float | None = None


@dataclass(frozen=True)
class TaskRun:
    """One run's samples, one row per step: t (k,) s; q, dq (k, n); x, dx, xd, dxd, ddxd,
    f_ext (k, 3), base frame (f_ext: the tool's force on the wall); tau (k, n) N·m; and what the
    run was given: the settings, the effective g·M̄x (kg) and the model's inertia range along
    the task (kg)."""

    t: Vec
    q: Vec
    dq: Vec
    x: Vec
    dx: Vec
    xd: Vec
    dxd: Vec
    ddxd: Vec
    f_ext: Vec
    tau: Vec
    settings: TaskRunSettings
    mbar: float
    inertia_range: tuple[float, float]


def _reference(task: RobotTask) -> Callable[[float], ReferencePoint]:
    """x_d(t), ẋ_d, ẍ_d in the base frame: the task's trajectory of wall coordinates (along, off),
    built once, mapped through the wall's point c, slide u and normal n (x_d = c + along·u +
    off·n), in floats: numpy's arithmetic, a tenth of its cost on 3-vectors."""
    trajectory = task.trajectory()
    n, u = np.array(task.normal), np.array(task.slide)
    (c0, c1, c2), (n0, n1, n2), (u0, u1, u2) = task.wall_point, (n / np.linalg.norm(n)).tolist(), \
        (u / np.linalg.norm(u)).tolist()

    def at(t: float) -> ReferencePoint:
        (a, o), (da, do), (dda, ddo) = trajectory(t)
        # Three axes in the planar task's ReferencePoint, whose fields are typed as pairs.
        x: Any = (c0 + a * u0 + o * n0, c1 + a * u1 + o * n1, c2 + a * u2 + o * n2)
        dx: Any = (da * u0 + do * n0, da * u1 + do * n1, da * u2 + do * n2)
        ddx: Any = (dda * u0 + ddo * n0, dda * u1 + ddo * n1, dda * u2 + ddo * n2)
        return ReferencePoint(x, dx, ddx)

    return at


def run_task(task: RobotTask, urdf_dir: str | os.PathLike[str], settings: TaskRunSettings | None = None) -> TaskRun:
    """The task's run with `settings` (default `TaskRunSettings()`); ParameterError for a law
    that does not run on the task's axes, or gains it refuses."""
    s = settings or TaskRunSettings()
    true = UrdfArm(os.path.join(urdf_dir, task.urdf), base_frame=task.base_frame, tool_frame=task.tool_frame,
                   locked_joints=task.locked_joints, gravity=s.gravity)
    model = true.with_mass_scale(s.mass_scale)
    space = TaskSpace("position")
    joints = task_joints(task, true)
    lo, hi = position_inertia_range(task, model, joints)
    imp = s.impedance
    if imp.axes != space.dimension:
        raise ParameterError(f"the impedance has {imp.axes} axes, the task {space.dimension}: give one value per axis")
    r_hi = min(stable_mass_ratios(float(b / m), float(k / m), s.period)[1]
               for m, b, k in zip(imp.mass, imp.damping, imp.stiffness))
    mbar = s.mbar_fraction * r_hi * lo
    gains = {**defaults(CONTROLLER_NODE), "tde.mbar": [mbar] * 3, "tde.lpf_cutoff": 0.0, "tde.estimator": "paper"}
    config = LawConfig(imp, None, s.period, (lo, hi), gains)
    law = law_class(s.law)(config)
    plant_arm = true.with_payload(s.payload_mass) if s.payload_mass else true
    n = true.dof
    friction = JointFriction.of(
        true,
        None if s.joint_coulomb is None else [s.joint_coulomb] * n,
        None if s.joint_viscous is None else [s.joint_viscous] * n,
    )
    plant = UrdfPlant(plant_arm, wall=WallPlane(point=task.wall_point, normal=task.normal), friction=friction,
                      period=s.period, q0=joints[0])
    posture = NullspacePosture(joints[0], stiffness=s.posture_stiffness, damping=s.posture_damping)
    steps = round((task.knots.times[-1] if s.duration is None else s.duration) / s.period)
    t_all: Vec = np.arange(steps + 1, dtype=np.float64) * s.period
    reference = _reference(task)
    with_posture = bool(s.posture_stiffness or s.posture_damping)
    samples: tuple[list[Vec | tuple[float, ...]], ...] = tuple([] for _ in _SAMPLED)
    q_s, dq_s, x_s, dx_s, xd_s, dxd_s, ddxd_s, f_s, tau_s = samples
    for k, t in enumerate(t_all.tolist()):
        p = plant.state()
        tool = model.tool_state(p.q, p.dq)
        x, dx = tool.position, tool.velocity[:3]
        state = ArmState(t, tuple(p.q.tolist()), tuple(p.dq.tolist()), tuple(p.contact_force.tolist()),
                         tuple(x.tolist()), tuple(dx.tolist()), tuple(map(tuple, tool.jacobian[:3].tolist())),
                         tuple(tool.jacobian_dot_qdot[:3].tolist()))
        if k == 0:
            law.reset(state, (0.0,) * n)
        ref = reference(t)
        tau = np.array(law.update(state, ref))
        if with_posture:
            ops = space.operational_space_from_inverse(model.mass_matrix_inverse(p.q), tool.jacobian)
            tau = tau + posture.torque(ops, p.q, p.dq)
        q_s.append(p.q)
        dq_s.append(p.dq)
        x_s.append(x)
        dx_s.append(dx)
        xd_s.append(ref.x)
        dxd_s.append(ref.dx)
        ddxd_s.append(ref.ddx)
        f_s.append(p.contact_force)
        tau_s.append(tau)
        if not np.isfinite(tau).all():
            raise ParameterError(f"the law {s.law} gave a non-finite torque at t = {t:.3f} s")
        if k < steps:
            plant.step(tau)
    out = {key: np.array(rows, dtype=np.float64) for key, rows in zip(_SAMPLED, samples)}
    return TaskRun(t_all, settings=s, mbar=mbar, inertia_range=(lo, hi), **out)


@dataclass(frozen=True)
class TaskMetrics:
    """The paper's figures of one run: free-space max deviation |x − x_d| (mm) before the first
    contact; impact force: max |F_e| in its first IMPACT_S (N); contact lost: the time without
    contact between SLIDE_START_S and SLIDE_END_S (s); σ of eq. (46) per axis (x, y, z of the
    base, N), RMS and max in the free and the contact phases (contact: IMPACT_S after the first
    contact to the slide's end)."""

    free_deviation_mm: float
    first_contact_s: float | None
    impact_force_n: float
    contact_lost_s: float
    sigma_rms_free: tuple[float, ...]
    sigma_max_free: tuple[float, ...]
    sigma_rms_contact: tuple[float, ...]
    sigma_max_contact: tuple[float, ...]


def _rms(a: Vec) -> tuple[float, ...]:
    return tuple(float(v) for v in np.sqrt(np.mean(a * a, axis=0))) if len(a) else (math.nan,) * a.shape[1]


def _max(a: Vec) -> tuple[float, ...]:
    return tuple(float(v) for v in np.abs(a).max(axis=0)) if len(a) else (math.nan,) * a.shape[1]


def task_metrics(run: TaskRun, task: RobotTask) -> TaskMetrics:
    """`TaskMetrics` of `run`; ẍ from the sampled velocity (central differences)."""
    t, period = run.t, run.settings.period
    ddx = np.gradient(run.dx, period, axis=0)
    sigma = impedance_error(run.settings.impedance, run.xd, run.dxd, run.ddxd, run.x, run.dx, ddx, run.f_ext)
    press = -(run.f_ext @ (np.array(task.normal) / np.linalg.norm(task.normal)))  # N, into the wall
    contact = press > 0.0
    first = float(t[np.argmax(contact)]) if contact.any() else None
    free = t < (first if first is not None else math.inf)
    in_contact = (t >= first + IMPACT_S) & (t < SLIDE_END_S) if first is not None else np.zeros(len(t), bool)
    impact = (t >= first) & (t < first + IMPACT_S) if first is not None else np.zeros(len(t), bool)
    slide = (t >= SLIDE_START_S) & (t < SLIDE_END_S)
    return TaskMetrics(
        free_deviation_mm=1e3 * float(np.linalg.norm(run.x[free] - run.xd[free], axis=1).max()),
        first_contact_s=first,
        impact_force_n=float(np.linalg.norm(run.f_ext[impact], axis=1).max()) if impact.any() else 0.0,
        contact_lost_s=float(np.count_nonzero(slide & ~contact)) * period,
        sigma_rms_free=_rms(sigma[free]),
        sigma_max_free=_max(sigma[free]),
        sigma_rms_contact=_rms(sigma[in_contact]),
        sigma_max_contact=_max(sigma[in_contact]),
    )


def describe(metrics: TaskMetrics, axes: Sequence[str] = ("x", "y", "z")) -> str:
    """One line per figure, for a report."""
    m = metrics
    lines = [
        f"free-space max deviation {m.free_deviation_mm:.4f} mm; first contact at {m.first_contact_s} s",
        f"impact force {m.impact_force_n:.1f} N; contact lost {m.contact_lost_s:.3f} s between "
        f"{SLIDE_START_S:g} and {SLIDE_END_S:g} s",
    ]
    for name, values in (("σ RMS free", m.sigma_rms_free), ("σ max free", m.sigma_max_free),
                         ("σ RMS contact", m.sigma_rms_contact), ("σ max contact", m.sigma_max_contact)):
        lines.append(f"{name}: " + ", ".join(f"{a} {v:.4f}" for a, v in zip(axes, values)) + " N")
    return "\n".join(lines)
