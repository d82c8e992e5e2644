"""`ArmSettings`: the controller's parameters on a URDF arm, checked and built once.

What the controller of a URDF arm runs (core/robot/arm_controller.py) from its parameters:
its model (the URDF's chain, every link's mass times `model.mass_scale`), the task space
(`task.space`: `planar` x, y or `position` x, y, z of the tool frame's origin, base frame, or
`pose`: x, y, z and the orientation rx, ry, rz), the impedance and the laws' per-axis gains on
its m axes (a pose's rotational ones in kg·m², N·m·s/rad, N·m/rad), the knots' minimum-jerk
reference (`trajectory.times`, `.x`, `.y` and, for `position` and `pose`, `.z`; a pose's
orientation is held where it is at activation), the null-space posture, the torque limits per
joint, the guard.

The laws' stability checks need the operational inertia along the task: the task's path (the
400 samples `controller.task_path` takes) solved by inverse kinematics, from and toward
`nullspace.posture` (else the middle of the joint limits), the tool's orientation held as there
for an arm of six joints or more, every joint `JOINT_MARGIN` inside its URDF limits. A pose's
Λ has a translational and a rotational block, each with its own range (`TaskInertia`).

`joint_limits.lower` / `.upper`, one value per joint when given (at their defaults: the URDF's
limits), must hold that path too. A move to a `~/target` (`check_move`) is checked the same
way along its own path, from the measured joints; a hold pose (`check_hold`) at the joints.

Refused with the reason: the planar arm's F/T chain (`ft.*`). The model-based laws take the
controller's model (`model.mass_scale` times the URDF's masses) as their model object: eq. (5)
in n-D (core/laws/model_based.py).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from imcic_ros.core.force_sensor import WrenchChain
from imcic_ros.core.impedance import Impedance
from imcic_ros.core.laws import LAWS, LawConfig, law_class
from imcic_ros.core.parameters import CONTROLLER_NODE, defaults, specs
from imcic_ros.core.prepared import Stages, complete
from imcic_ros.core.robot.arm_setup import UrdfSource, arm_from_parameters, arm_specs, spread, urdf_source
from imcic_ros.core.robot.inverse_kinematics import solve_ik, solve_ik_path
from imcic_ros.core.robot.tasks import JOINT_MARGIN
from imcic_ros.core.robot.urdf_arm import UrdfArm
from imcic_ros.core.safety import Limits
from imcic_ros.core.task_space import NullspacePosture, Pose, TaskInertia, TaskSpace, pose_task_inertia
from imcic_ros.core.trajectory import MinimumJerkTrajectory, ReferencePoint
from imcic_ros.errors import ImcicError, ParameterError, WorkspaceError

__all__ = ["ArmSettings", "KnotTrajectory", "inertia_along"]

Mat = NDArray[np.float64]
#: Samples of the task's path for the stability check (as `controller.task_path`).
PATH_SAMPLES = 400


class KnotTrajectory:
    """x_d(t) through the knots on 2 (x, y) or 3 (x, y, z) axes, m: each axis the minimum-jerk
    profile of `core.trajectory` (its arithmetic, axis by axis). A pose's orientation rows are
    the controller's (`ArmController._reference`: 0, the orientation held at R_d)."""

    def __init__(self, times: Sequence[float], xs: Sequence[float], ys: Sequence[float],
                 zs: Sequence[float] | None = None) -> None:
        self._xy = MinimumJerkTrajectory(times, xs, ys)
        if zs is not None and len(zs) != len(times):
            raise ParameterError(
                f"trajectory.z must have one value per knot ({len(times)}, as trajectory.times), got {len(zs)}"
            )
        self._z = None if zs is None else MinimumJerkTrajectory(times, zs, zs)
        #: What it was made from: (times, xs, ys, zs).
        self.knots = (times, xs, ys, zs)
        self.times = self._xy.times
        self._paths: dict[int, Mat] = {}

    @property
    def first_point(self) -> tuple[float, ...]:
        """The first knot on the position axes (x, y or x, y, z), m."""
        _, xs, ys, zs = self.knots
        return (float(xs[0]), float(ys[0])) + (() if zs is None else (float(zs[0]),))

    def same_knots(self, other: object) -> bool:
        """Whether `other` runs through the same knots at the same times."""
        return isinstance(other, KnotTrajectory) and other.knots == self.knots

    def __call__(self, t: float) -> ReferencePoint:
        r = self._xy(t)
        if self._z is None:
            return r
        z = self._z(t)
        # ReferencePoint is typed for the planar task's pairs; its fields hold 3 floats here.
        return ReferencePoint((*r.x, z.x[0]), (*r.dx, z.dx[0]), (*r.ddx, z.ddx[0]))  # type: ignore[arg-type]

    def path(self, samples: int = PATH_SAMPLES) -> Mat:
        """x_d (samples, 3), m, evenly in time from the first knot to the last (z = 0 on 2 axes);
        read-only, sampled once per `samples`."""
        out = self._paths.get(samples)
        if out is None:
            out = np.zeros((samples, 3))
            for i, t in enumerate(np.linspace(self.times[0], self.times[-1], samples)):
                x = self(float(t)).x[:3]
                out[i, : len(x)] = x
            out.flags.writeable = False
            self._paths[samples] = out
        return out


@functools.lru_cache(maxsize=16)
def _task_joints(
    arm: UrdfArm, kind: str, path: bytes, seed: tuple[float, ...]
) -> tuple[Mat, tuple[float, float], TaskInertia | None]:
    """The joints (k, n) along `path` (the bytes of a (k, 3) array, m), the (smallest, largest)
    eigenvalue of the task's operational inertia there, kg (a pose's: its translational block's),
    and for a pose its `TaskInertia`; see the module."""
    points = np.frombuffer(path).reshape(-1, 3)
    space = TaskSpace(kind)
    hold = TaskSpace("pose") if arm.dof >= 6 else space
    rotation = arm.forward_kinematics(np.array(seed))[1] if hold.orientation else np.eye(3)
    targets = [Pose(p, rotation) for p in points]
    try:
        q0 = solve_ik(arm, targets[0], seed, task=hold, posture=seed, margin=JOINT_MARGIN).q
        joints = solve_ik_path(arm, targets, q0, task=hold, posture=seed, margin=JOINT_MARGIN)
    except ImcicError as err:
        raise type(err)(
            f"trajectory: the task's path cannot be solved from nullspace.posture {list(seed)} rad, "
            f"{JOINT_MARGIN} rad inside the URDF's joint limits ({err}): move the knots, or give a "
            "nullspace.posture near the task"
        ) from err
    joints.flags.writeable = False
    return (joints, *inertia_along(arm, space, joints))


def inertia_along(arm: UrdfArm, space: TaskSpace, joints: Mat) -> tuple[tuple[float, float], TaskInertia | None]:
    """The (smallest, largest) eigenvalue of the task's operational inertia at the joints
    (k, n), kg (a pose's: its translational block's), and for a pose its `TaskInertia`."""
    if space.orientation:
        jacobians = [arm.jacobian(q) for q in joints]
        inertia = pose_task_inertia(np.array([j @ np.linalg.solve(arm.mass_matrix(q), j.T)
                                              for q, j in zip(joints, jacobians)]))
        return inertia.groups[0].inertia, inertia
    rows = space.rows
    eig = np.array([np.linalg.eigvalsh(arm.operational_inertia(q, rows)) for q in joints])
    return (float(eig[:, 0].min()), float(eig[:, -1].max())), None


def _check_joint_limits(v: Mapping[str, Any], arm: UrdfArm, path: Mat, joints: Mat,
                        what: str = "trajectory: the task", remedy: str = "move the knots") -> None:
    """`joint_limits.lower` / `.upper` (one value per joint; at their defaults: the URDF's, which
    the inverse kinematics holds already) must hold `what`'s path; ParameterError names the
    first point and joint that leave them."""
    own = defaults(CONTROLLER_NODE)
    if v["joint_limits.lower"] == own["joint_limits.lower"] and v["joint_limits.upper"] == own["joint_limits.upper"]:
        return
    n = arm.dof
    lower, upper = np.array(v["joint_limits.lower"], dtype=float), np.array(v["joint_limits.upper"], dtype=float)
    if lower.shape != (n,) or upper.shape != (n,):
        raise ParameterError(f"joint_limits.lower and joint_limits.upper need one value per joint ({n}: "
                             f"{', '.join(arm.joint_names)}), got {lower.size} and {upper.size}")
    if not np.all(lower < upper):
        raise ParameterError(f"joint_limits.lower {lower.tolist()} must lie below joint_limits.upper "
                             f"{upper.tolist()} rad")
    bad = np.argwhere((joints < lower) | (joints > upper))
    if bad.size:
        k, i = (int(x) for x in bad[0])
        p = path[k]
        raise ParameterError(
            f"{what} passes ({p[0]:.4f}, {p[1]:.4f}, {p[2]:.4f}) m, which needs {arm.joint_names[i]} = "
            f"{joints[k, i]:.3f} rad, outside joint_limits [{lower[i]:g}, {upper[i]:g}] rad: {remedy} or "
            "widen joint_limits.lower/upper"
        )


def _seed(arm: UrdfArm, posture: Sequence[float]) -> tuple[float, ...]:
    if posture:
        return tuple(float(v) for v in posture)
    lo, hi = arm.limits.position_lower, arm.limits.position_upper
    mid = np.where(np.isfinite(lo) & np.isfinite(hi), 0.5 * (lo + hi), 0.0)
    return tuple(float(v) for v in mid)


@dataclass(frozen=True, eq=False)
class ArmSettings:
    """A validated controller parameter set of a URDF arm and what is built from it: `values`
    (the parameters, per-axis and per-joint arrays at full length), the law's name and config,
    the model (mass-scaled) and its task space, the reference, the posture's gains and
    posture (None: the posture at activation), the torque limits per joint, the state
    timeout (s) and the F/T chain (`ft.offset`, `wrench.frame`, `ft.tare_samples`,
    `ft.filter_cutoff`)."""

    values: Mapping[str, Any]
    source: UrdfSource
    law_name: str
    law_config: LawConfig
    model: UrdfArm
    space: TaskSpace
    trajectory: KnotTrajectory
    posture_gains: tuple[tuple[float, ...], tuple[float, ...]]
    posture: tuple[float, ...] | None
    limits: Limits
    state_timeout: float
    force_chain: WrenchChain

    @property
    def dof(self) -> int:
        return self.model.dof

    @property
    def above_urdf(self) -> tuple[tuple[str, float, float], ...]:
        """(joint, effort_limit, the URDF's <limit effort>) of each joint whose torque limit is
        above the URDF's (N·m or N): an `effort_limit` given so (a study of the ideal law), which
        an arm's driver may refuse. Left at its default, effort_limit is at most the URDF's."""
        return tuple(
            (name, e, u) for name, e, u in zip(self.model.joint_names, self.limits.effort,
                                               self.model.limits.effort.tolist())
            if math.isfinite(u) and u > 0.0 and e > u
        )

    def check_hold(self, q: Sequence[float]) -> None:
        """Raise UnstableGainError (the reason in its text) unless the law's stability checks,
        which hold along the task, hold at the joints `q` (rad) too: the pose `hold` keeps,
        with the operational inertia of the controller's model there."""
        self._check_stable(np.array([q], dtype=np.float64))

    def check_move(self, path: Mat, q: Sequence[float], rotation: Mat, what: str) -> None:
        """Raise (WorkspaceError, ParameterError, UnstableGainError, saying why and naming
        `what`) unless the tool's positions `path` (k, 3), m, solve by inverse kinematics from
        the measured joints `q` (rad, also the null-space pull's posture unless
        `nullspace.posture` is given) `JOINT_MARGIN` inside the URDF's limits, inside
        `joint_limits.lower/upper`, with the law's stability checks holding all along. The
        tool's orientation is held at `rotation` (3, 3) for a pose and an arm of six joints or
        more, as along the task."""
        arm, hold = self.model, TaskSpace("pose") if self.dof >= 6 else self.space
        posture = self.posture if self.posture is not None else tuple(q)
        targets = [Pose(p, rotation) for p in path]
        try:
            solve_ik(arm, targets[-1], q, task=hold, posture=posture, margin=JOINT_MARGIN)
            joints = solve_ik_path(arm, targets, q, task=hold, posture=posture, margin=JOINT_MARGIN)
        except ImcicError as err:
            raise type(err)(f"{what} cannot be solved from the joints {np.round(q, 4).tolist()} rad, "
                            f"{JOINT_MARGIN} rad inside the URDF's joint limits ({err})") from err
        try:
            _check_joint_limits(self.values, arm, path, joints, what, "give another target")
        except ParameterError as err:  # the limits were checked at start-up: the target is refused
            raise WorkspaceError(str(err)) from err
        try:
            self._check_stable(joints)
        except ImcicError as err:
            raise type(err)(f"{what}: {err}") from err

    def _check_stable(self, joints: Mat) -> None:
        """The law's stability checks with the operational inertia at the joints (k, n)."""
        inertia, groups = inertia_along(self.model, self.space, joints)
        config = self.law_config.at_inertia(inertia)
        if groups is not None:
            config = dataclasses.replace(config, task_inertia=groups)
        law_class(self.law_name).check(config)

    def nullspace(self, measured: Sequence[float]) -> NullspacePosture | None:
        """The posture term (None when its gains are zero), about `posture` or `measured`."""
        stiffness, damping = self.posture_gains
        if not (any(stiffness) or any(damping)):
            return None
        return NullspacePosture(self.posture if self.posture is not None else measured, stiffness, damping)

    @classmethod
    def from_parameters(cls, values: Mapping[str, Any], previous: ArmSettings | None = None) -> ArmSettings:
        """Build and check everything; ParameterError (or a subclass) says what to change.
        `previous`: the settings in force, whose arm is kept (a URDF changes with a restart)."""
        return complete(cls.stages(values, previous))

    @classmethod
    def stages(cls, values: Mapping[str, Any], previous: ArmSettings | None = None) -> Stages[ArmSettings]:
        """`from_parameters` in stages (core/prepared.py), each a fraction of a period once the
        arm is made."""
        table = arm_specs(specs(CONTROLLER_NODE))
        v = dict(values)
        source = previous.source if previous is not None else urdf_source(v)
        if source is None:
            raise ParameterError("no URDF: set robot_description or robot_description_file")
        space = TaskSpace(str(v["task.space"]))
        base = previous.model if previous is not None else arm_from_parameters(v, source)
        model = base if previous is not None else base.with_mass_scale(float(v["model.mass_scale"]))
        own = defaults(CONTROLLER_NODE)
        force_chain = WrenchChain(v["ft.offset"], str(v["wrench.frame"]), int(v["ft.tare_samples"]),
                                  float(v["ft.filter_cutoff"]), float(v["control_period"]))
        m, n = space.dimension, model.dof
        per_axis = ["impedance.mass", "impedance.damping", "impedance.stiffness"]
        per_axis += sorted({name for law in LAWS.values() for name in law.per_axis})
        for name in per_axis:
            v[name] = spread(v, table, name, m, "task axis")
        at_default = list(v["effort_limit"]) == list(own["effort_limit"])
        for name in ("effort_limit", "nullspace.stiffness", "nullspace.damping"):
            v[name] = spread(v, table, name, n, "joint")
        if at_default:  # never more than the URDF's <limit effort> of a joint
            v["effort_limit"] = [min(e, u) if math.isfinite(u) and u > 0.0 else e
                                 for e, u in zip(v["effort_limit"], model.limits.effort.tolist())]
        posture = tuple(float(x) for x in v["nullspace.posture"]) or None
        if posture is not None and len(posture) != n:
            raise ParameterError(f"nullspace.posture has {len(posture)} values and the arm {n} joints "
                                 f"{list(model.joint_names)}: give one per joint, or none")
        zs = v["trajectory.z"] if m >= 3 else None
        knots = (v["trajectory.times"], v["trajectory.x"], v["trajectory.y"], zs)
        if previous is not None and previous.trajectory.knots == knots:
            trajectory = previous.trajectory  # its path is sampled once (a set between two steps)
        else:
            trajectory = KnotTrajectory(*knots)
        impedance = Impedance(v["impedance.mass"], v["impedance.damping"], v["impedance.stiffness"])
        law = law_class(v["law"])
        yield
        path = trajectory.path()
        joints, inertia, groups = _task_joints(model, space.kind, path.tobytes(), _seed(model, v["nullspace.posture"]))
        _check_joint_limits(v, model, path, joints)
        config = LawConfig(
            impedance=impedance,
            model=model,  # the model-based laws' eq. (5) in n-D (core/laws/model_based.py)
            period=v["control_period"],
            operational_inertia=inertia,
            gains={spec.name: v[spec.name] for law in LAWS.values() for spec in law.parameters},
            task_inertia=groups,
        )
        yield
        law.check(config)
        return cls(
            v, source, law.name, config, model, space, trajectory,
            (tuple(v["nullspace.stiffness"]), tuple(v["nullspace.damping"])), posture,
            Limits.from_values(v, n), float(v["state_timeout"]), force_chain,
        )
