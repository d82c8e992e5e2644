"""The paper's experiment on a URDF arm, in process: a `RobotTask` (core/robot/tasks.py), the
plant of the arm (`UrdfPlant`, its wall the task's plane) and a law, in one loop, no ROS.

Timing is the planar runner's (imcic_ros/sim/simulation.py): at step k the plant is measured,
the law computes τ_k from that measurement, and the plant integrates [t_k, t_k + L] with τ_k
held. The sensors are ideal (`UrdfPlant.read`): the controller reads the true q, q̇ and the
six-axis F/T sensor's force in the tool frame. The controller is the controller node's core
(`core.robot.ArmController`, with the parameters `controller_values` gives), so a lockstep run
through the nodes with those parameters is this run.

The controller's side: its model is the arm with every mass scaled by `mass_scale` (the
paper's 10 % model error) and no payload; the task is the tool's position (`position`, m = 3),
or with `space` = pose also its orientation about the one at the start (m = 6, the rotational
impedance `rotational_impedance`), the reference the task's knots in the base frame; a
redundant arm holds its first posture in the null space (`NullspacePosture` through the
model's dynamically consistent projector; the posture term adds no task force). Every law
runs here, the model-based ones (DB-IC, PB-IC, IM-IC) through that model (eq. (5) in n-D),
PB-IC with the `paper` profile's inner loop on every axis. IMC+TDE's M̄x is `mbar_fraction`
of the stable window's upper end along the task, from the model's position-task inertia (a
pose: M̄ ∝ each axis group's smallest eigenvalue, scaled so that the coupled modes' largest
ratio is that fraction of the window's upper end, core/task_space/axis_groups.py); the
fraction and the posture's gains are tuned per arm by `imcic tune --robot`
(imcic_ros/tuning.py; `imcic_ros.paper.robots.ROBOT_GAINS`), the defaults here are the planar
arm's fraction (0.95, its 2.485 kg under the `paper` profile) and a posture of 50 N·m/rad,
10 N·m·s/rad.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from imcic_ros.core.impedance import Impedance, impedance_error
from imcic_ros.core.laws.imc_tde import stable_mass_ratios
from imcic_ros.core.profiles import PAPER_CONTROLLER
from imcic_ros.core.robot.arm_controller import ArmController
from imcic_ros.core.robot.arm_settings import inertia_along
from imcic_ros.core.robot.tasks import RobotTask, position_inertia_range, task_joints
from imcic_ros.core.robot.urdf_arm import UrdfArm
from imcic_ros.core.sim_time import from_stamp, to_stamp
from imcic_ros.core.task_space import TaskInertia, TaskSpace
from imcic_ros.errors import ParameterError
from imcic_ros.sim.urdf.contact import WallPlane
from imcic_ros.sim.urdf.friction import JointFriction
from imcic_ros.sim.urdf.plant import UrdfPlant

__all__ = [
    "TaskMetrics",
    "TaskPhases",
    "TaskRun",
    "TaskRunSettings",
    "TaskSetUp",
    "abs_max",
    "controller_values",
    "describe",
    "rms",
    "run_sigma",
    "run_task",
    "set_up_task",
    "task_metrics",
    "task_phases",
    "wall_press",
]

Vec = NDArray[np.float64]

#: Section IV-B's impedance on each of the three position axes.
PAPER_IMPEDANCE_3D = Impedance((20.0,) * 3, (900.0,) * 3, (400.0,) * 3)
#: A pose's rotational impedance on rx, ry, rz (*assumed*; the paper's task has no orientation):
#: Md 1 kg·m², Bd 45 N·m·s/rad, Kd 20 N·m/rad, the translational Md⁻¹Bd and Md⁻¹Kd (45 1/s,
#: 20 1/s²), so that one TDE window holds every axis (core/task_space/axis_groups.py).
ROTATIONAL_IMPEDANCE = Impedance((1.0,) * 3, (45.0,) * 3, (20.0,) * 3)
#: The phases' edges of the task (s), as the planar task's: contact is kept from the hold
#: before the slide to the slide's end.
SLIDE_START_S, SLIDE_END_S = 6.0, 15.0
IMPACT_S = 0.5  # the impact phase: the first 0.5 s of contact


@dataclass(frozen=True)
class TaskRunSettings:
    """law: the `law` (any of the registry's); impedance: Md, Bd, Kd per
    task axis (kg, N·s/m, N/m; the paper's on each of x, y, z); payload_mass: the unknown
    payload at the tool, kg; mass_scale: the controller model's masses over the true ones;
    gravity: the plant's and the model's, m/s² (0: the paper's arm moves in a horizontal
    plane); joint_coulomb (N·m) and joint_viscous (N·m·s/rad): the plant's joint friction on
    every joint, with stiction (None: the URDF's `<dynamics friction damping>`);
    mbar_fraction: see the module; posture_stiffness (N·m/rad) and posture_damping
    (N·m·s/rad): the null-space posture (0, 0: none); period: L, s; duration: s (None: the task's);
    space: the `task.space`, position or pose; rotational_impedance: a pose's on rx, ry, rz
    (kg·m², N·m·s/rad, N·m/rad)."""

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
    space: str = "position"
    rotational_impedance: Impedance = ROTATIONAL_IMPEDANCE

    @property
    def task_impedance(self) -> Impedance:
        """Md, Bd, Kd on every task axis: `impedance`, then for a pose `rotational_impedance`."""
        if self.space != "pose":
            return self.impedance
        a, b = self.impedance, self.rotational_impedance
        return Impedance([*a.mass.tolist(), *b.mass.tolist()], [*a.damping.tolist(), *b.damping.tolist()],
                         [*a.stiffness.tolist(), *b.stiffness.tolist()])


@dataclass(frozen=True)
class TaskRun:
    """One run's samples, one row per step: t (k,) s; q, dq (k, n); x, dx, xd, dxd, ddxd,
    f_ext (k, 3), base frame (f_ext: the tool's force on the wall); tau (k, n) N·m; and what the
    run was given: the settings, the effective g·M̄x (kg) and the model's inertia range along
    the task (kg); for a pose the orientation error e_R (k, 3), rad, base frame, the rotational
    g·M̄ (kg·m²) and the model's rotational inertia range (kg·m²)."""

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
    orientation_error: Vec | None = None
    rotational_mbar: float | None = None
    rotational_range: tuple[float, float] | None = None


def controller_values(task: RobotTask, urdf_dir: str | os.PathLike[str], settings: TaskRunSettings,
                      mbar: float | Sequence[float], posture: Sequence[float]) -> dict[str, Any]:
    """The controller node's parameters of the run: the task's arm and knots (base frame), the
    law with `mbar` (kg; one, or one per task axis) and the posture `posture` (rad); no torque
    limit and no guard (the in-process run has none)."""
    s, imp = settings, settings.task_impedance
    m = imp.axes
    points = task.knot_points()
    return {
        "robot_description_file": os.path.join(os.fspath(urdf_dir), task.urdf),
        "base_frame": task.base_frame,
        "tool_frame": task.tool_frame,
        "locked_joints": [f"{name}:{value!r}" for name, value in task.locked_joints.items()],
        "task.space": s.space,
        "model.mass_scale": s.mass_scale,
        "law": s.law,
        "control_period": s.period,
        "impedance.mass": [float(v) for v in imp.mass],
        "impedance.damping": [float(v) for v in imp.damping],
        "impedance.stiffness": [float(v) for v in imp.stiffness],
        "tde.mbar": [float(mbar)] * m if isinstance(mbar, float | int) else [float(v) for v in mbar],
        "tde.lpf_cutoff": 0.0,
        "tde.estimator": "paper",
        "pb_ic.kp": [PAPER_CONTROLLER["pb_ic.kp"][0]],  # the `paper` profile's, tuned under ideal sensors as here
        "pb_ic.kv": [PAPER_CONTROLLER["pb_ic.kv"][0]],
        "nullspace.stiffness": [s.posture_stiffness],
        "nullspace.damping": [s.posture_damping],
        "nullspace.posture": [float(v) for v in posture],
        "trajectory.times": list(task.knots.times),
        "trajectory.x": points[:, 0].tolist(),
        "trajectory.y": points[:, 1].tolist(),
        "trajectory.z": points[:, 2].tolist(),
        "wrench.frame": "tool",
        "effort_limit": [1e4],
        "effort_rate_limit": 0.0,
        "safety.max_tracking_error": 0.0,
        "safety.max_saturated_time": 0.0,
        "safety.max_speed": 0.0,
    }


def _pose_mbar(inertia: TaskInertia, top: float) -> tuple[float, ...]:
    """A pose's g·M̄ per axis (kg, kg·m²): each group's smallest eigenvalue of its block of Λ,
    the rotational one times the factor (of a grid from 1/4 to 8) that keeps the coupled modes'
    smallest ratio highest, all scaled so that their largest ratio is `top`."""
    (t_lo, _), (r_lo, _) = (g.inertia for g in inertia.groups)
    best: tuple[float, tuple[float, ...]] = (-math.inf, ())
    for f in np.geomspace(0.25, 8.0, 31).tolist():
        base = (t_lo,) * 3 + (f * r_lo,) * 3
        lo, hi = inertia.ratios(base)
        best = max(best, (lo / hi, tuple(top / hi * b for b in base)))
    return best[1]


@dataclass(frozen=True)
class TaskSetUp:
    """A run before its first step: the controller's parameters and core, the plant, the g·M̄x
    (kg) and the model's inertia range along the task (kg), the steps; for a pose the model's
    `TaskInertia` along the task and the per-axis g·M̄ (kg, kg·m²)."""

    values: dict[str, Any]
    controller: ArmController
    plant: UrdfPlant
    mbar: float
    inertia_range: tuple[float, float]
    steps: int
    task_inertia: TaskInertia | None = None
    axis_mbar: tuple[float, ...] = ()


def set_up_task(
    task: RobotTask, urdf_dir: str | os.PathLike[str], settings: TaskRunSettings | None = None
) -> TaskSetUp:
    """The controller and the plant of the task's run (see `run_task`)."""
    s = settings or TaskRunSettings()
    true = UrdfArm(os.path.join(urdf_dir, task.urdf), base_frame=task.base_frame, tool_frame=task.tool_frame,
                   locked_joints=task.locked_joints, gravity=s.gravity)
    model = true.with_mass_scale(s.mass_scale)
    joints = task_joints(task, true)
    lo, hi = position_inertia_range(task, model, joints)
    if s.impedance.axes != 3 or s.rotational_impedance.axes != 3:
        raise ParameterError("the impedance and the rotational impedance take 3 axes each: give one value per axis")
    imp = s.task_impedance
    r_hi = min(stable_mass_ratios(float(b / m), float(k / m), s.period)[1]
               for m, b, k in zip(imp.mass, imp.damping, imp.stiffness))
    mbar = s.mbar_fraction * r_hi * lo
    inertia: TaskInertia | None = None
    axis_mbar: tuple[float, ...] = (mbar,) * 3
    if s.space == "pose":
        _, inertia = inertia_along(model, TaskSpace("pose"), joints)
        assert inertia is not None
        axis_mbar = _pose_mbar(inertia, s.mbar_fraction * r_hi)
        mbar, (lo, hi) = axis_mbar[0], inertia.groups[0].inertia
    values = controller_values(task, urdf_dir, s, list(axis_mbar), joints[0])
    controller = ArmController(values)
    plant_arm = true.with_payload(s.payload_mass) if s.payload_mass else true
    n = true.dof
    friction = JointFriction.of(
        true,
        None if s.joint_coulomb is None else [s.joint_coulomb] * n,
        None if s.joint_viscous is None else [s.joint_viscous] * n,
    )
    plant = UrdfPlant(plant_arm, wall=WallPlane(point=task.wall_point, normal=task.normal), friction=friction,
                      period=s.period, q0=joints[0])
    steps = round((task.knots.times[-1] if s.duration is None else s.duration) / s.period)
    return TaskSetUp(values, controller, plant, mbar, (lo, hi), steps, inertia, axis_mbar)


def run_task(task: RobotTask, urdf_dir: str | os.PathLike[str], settings: TaskRunSettings | None = None) -> TaskRun:
    """The task's run with `settings` (default `TaskRunSettings()`); ParameterError for a law
    that does not run on the task's axes, or gains it refuses. The controller is the node's
    core (`ArmController`) reading the plant's ideal sensors as the controller node reads the
    simulator's messages: q, q̇ of the joints, the F/T sensor's wrench in the tool frame, the
    time of the step's stamp. x, ẋ and the reference are the position's rows (a pose's
    orientation error is `TaskRun.orientation_error`)."""
    s = settings or TaskRunSettings()
    setup = set_up_task(task, urdf_dir, s)
    controller, plant, steps = setup.controller, setup.plant, setup.steps
    n = plant.arm.dof
    out = {k: np.empty((steps + 1, w)) for k, w in
           (("q", n), ("dq", n), ("x", 3), ("dx", 3), ("xd", 3), ("dxd", 3), ("ddxd", 3), ("f_ext", 3), ("tau", n))}
    pose = s.space == "pose"
    rot: Vec = np.empty((steps + 1, 3))
    t_all: Vec = np.empty(steps + 1)
    for k in range(steps + 1):
        reading = plant.read()
        t = from_stamp(*to_stamp(reading.t))  # as the controller node reads the stamp
        state = controller.measure(t, reading.position, reading.velocity, reading.wrench)
        step = controller.step(state)
        ref, tau = step.reference, step.tau
        t_all[k] = t
        for key, v in (("q", state.q), ("dq", state.dq), ("x", state.x[:3]), ("dx", state.dx[:3]), ("xd", ref.x[:3]),
                       ("dxd", ref.dx[:3]), ("ddxd", ref.ddx[:3]), ("f_ext", plant.contact_force()), ("tau", tau)):
            out[key][k] = v
        if pose:
            rot[k] = state.x[3:]
        if controller.faults:
            raise ParameterError(f"the law {s.law} gave a non-finite torque at t = {t:.3f} s")
        if k < steps:
            plant.step(tau)
    groups = setup.task_inertia.groups if setup.task_inertia is not None else None
    return TaskRun(t_all, settings=s, mbar=setup.mbar, inertia_range=setup.inertia_range, **out,
                   orientation_error=rot if groups else None, rotational_mbar=setup.axis_mbar[3] if groups else None,
                   rotational_range=groups[1].inertia if groups else None)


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


def rms(a: Vec) -> tuple[float, ...]:
    """The RMS of each column of `a` (k, m); NaN for no rows."""
    return tuple(float(v) for v in np.sqrt(np.mean(a * a, axis=0))) if len(a) else (math.nan,) * a.shape[1]


def abs_max(a: Vec) -> tuple[float, ...]:
    """The largest |value| of each column of `a` (k, m); NaN for no rows."""
    return tuple(float(v) for v in np.abs(a).max(axis=0)) if len(a) else (math.nan,) * a.shape[1]


def run_sigma(run: TaskRun) -> Vec:
    """σ of eq. (46) of `run` per base axis (steps + 1, 3), N; ẍ from the sampled velocity
    (central differences)."""
    ddx = np.gradient(run.dx, run.settings.period, axis=0)
    return impedance_error(run.settings.impedance, run.xd, run.dxd, run.ddxd, run.x, run.dx, ddx, run.f_ext)


def wall_press(run: TaskRun, task: RobotTask | WallPlane) -> Vec:
    """The force of `run` into the task's wall (or a wall plane: a recorded run's) along its
    normal (steps + 1,), N: positive while the tool presses."""
    return -(run.f_ext @ (np.array(task.normal) / np.linalg.norm(task.normal)))


class TaskPhases(NamedTuple):
    """The phases of a run, one mask (steps + 1,) each: touching (a force into the wall),
    free (before the first contact, at first_contact_s s; None: none), impact (its first
    IMPACT_S), contact (IMPACT_S after the first contact to the slide's end) and slide
    (SLIDE_START_S to SLIDE_END_S)."""

    first_contact_s: float | None
    touching: NDArray[np.bool_]
    free: NDArray[np.bool_]
    impact: NDArray[np.bool_]
    contact: NDArray[np.bool_]
    slide: NDArray[np.bool_]


def task_phases(run: TaskRun, task: RobotTask | WallPlane) -> TaskPhases:
    """`TaskPhases` of `run` against the task's wall (or a wall plane)."""
    t = run.t
    touching = wall_press(run, task) > 0.0
    first = float(t[np.argmax(touching)]) if touching.any() else None
    free = t < (first if first is not None else math.inf)
    in_contact = (t >= first + IMPACT_S) & (t < SLIDE_END_S) if first is not None else np.zeros(len(t), bool)
    impact = (t >= first) & (t < first + IMPACT_S) if first is not None else np.zeros(len(t), bool)
    slide = (t >= SLIDE_START_S) & (t < SLIDE_END_S)
    return TaskPhases(first, touching, free, impact, in_contact, slide)


def task_metrics(run: TaskRun, task: RobotTask | WallPlane) -> TaskMetrics:
    """`TaskMetrics` of `run` (σ: `run_sigma`, phases: `task_phases`) against the task's wall
    (or a wall plane)."""
    sigma = run_sigma(run)
    first, touching, free, impact, in_contact, slide = task_phases(run, task)
    return TaskMetrics(
        free_deviation_mm=1e3 * float(np.linalg.norm(run.x[free] - run.xd[free], axis=1).max()),
        first_contact_s=first,
        impact_force_n=float(np.linalg.norm(run.f_ext[impact], axis=1).max()) if impact.any() else 0.0,
        contact_lost_s=float(np.count_nonzero(slide & ~touching)) * run.settings.period,
        sigma_rms_free=rms(sigma[free]),
        sigma_max_free=abs_max(sigma[free]),
        sigma_rms_contact=rms(sigma[in_contact]),
        sigma_max_contact=abs_max(sigma[in_contact]),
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
