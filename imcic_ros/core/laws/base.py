"""The one interface of an impedance control law, and what every law is given.

A law maps the measured arm state and the reference (x_d, ẋ_d, ẍ_d) at step k to the joint
torques τ_k held over the next control period L. `reset` starts it bumplessly from the
measured state (used at start-up and whenever the controller switches to it mid-run), and
`configure` changes its gains without losing its internal state. A law class carries what is
said about it elsewhere: its `name` (the `law` parameter's value), `summary`, `title` (tables
and legends), `color` (figures) and `parameters`, the declarations of its own gains.

Each law's per-step arithmetic is written once, as kernels: plain functions over floats and
sequences, math.* only, no objects but the `ArmState` and `ReferencePoint` tuples. Their
arguments are `g`, the gains as rows of floats (`ControlLaw.gain_rows`: the rows G_* below that
every law shares, then the law's own), `s`, the law's state as rows of floats that the kernel
advances in place (`state_rows`, the law's S_* rows), the measurement `state` and the reference
`ref`. The law classes call them with tuples and lists (floats in CPython), and the compiled
runner of sweeps (sim_node/compiled.py) compiles these same functions with numba and calls them
with float64 arrays: the same IEEE operations in the same order, so the same bits.
"""

from __future__ import annotations

import dataclasses
import math
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from types import MappingProxyType
from typing import Any, ClassVar, NamedTuple, Protocol

import numpy as np
from numpy.typing import NDArray

from imcic_ros.core.arm import ArmModel, Pair, Vec2, pair, planar_inverse_dynamics
from imcic_ros.core.impedance import Impedance
from imcic_ros.core.paramspec import ParamSpec, validate
from imcic_ros.core.task_space.axis_groups import TaskInertia
from imcic_ros.core.trajectory import ReferencePoint
from imcic_ros.errors import ParameterError

__all__ = [
    "G_B",
    "G_COEF",
    "G_IM",
    "G_K",
    "G_OWN",
    "G_PERIOD",
    "ArmState",
    "Axes",
    "ControlLaw",
    "JointDynamics",
    "LawConfig",
    "Pair",
    "axes",
    "elapsed",
    "elapsed_since",
    "joint_torques",
    "model_based_torque",
    "planar_model_based_torque",
    "planar_task_force",
    "shared_gain_rows",
    "task_force",
    "transpose_times",
]

#: One float per task axis (m of them; two on the paper's planar arm, where it is a `Pair`),
#: or per joint (n).
Axes = tuple[float, ...]


def axes(v: Any) -> Axes:
    """The floats of a vector (array, list or tuple), one per axis."""
    return tuple(float(a) for a in (v.tolist() if isinstance(v, np.ndarray) else v))


#: The gain rows every law's `gain_rows` starts with (`shared_gain_rows`): [L] (s), Md⁻¹Bd
#: (1/s), Md⁻¹Kd (1/s²), Md⁻¹ (1/kg) per task axis, and the planar model's coefficients
#: (a1, a2, a3, g1, g2) (zeros without one); a law's own rows follow from G_OWN.
G_PERIOD, G_B, G_K, G_IM, G_COEF, G_OWN = 0, 1, 2, 3, 4, 5


def joint_torques(jac: Any, f: Any, out: Any) -> None:
    """Jᵀ f into out (n,), for J as m rows of n floats and f (m,): each joint's sum over the axes
    in axis order (on the planar arm the same two products and one sum as written out)."""
    m = len(jac)
    for j in range(len(jac[0])):
        t = jac[0][j] * f[0]
        for i in range(1, m):
            t += jac[i][j] * f[i]
        out[j] = t


def transpose_times(jac: Any, f: Axes) -> Axes:
    """Jᵀ f, (n,), for J as m rows of n floats and f (m,) (`joint_torques`)."""
    out = [0.0] * len(jac[0])
    joint_torques(jac, f, out)
    return tuple(out)


def planar_task_force(jac: Any, t0: float, t1: float) -> Pair:
    """F with Jᵀ F = τ for a 2 × 2 J (rows), in closed form (`arm.solve2` on Jᵀ); NaN at a singular J."""
    a00, a01, a10, a11 = jac[0][0], jac[1][0], jac[0][1], jac[1][1]  # Jᵀ
    det = a00 * a11 - a01 * a10
    if det == 0.0:
        return (math.nan, math.nan)
    return ((a11 * t0 - a01 * t1) / det, (a00 * t1 - a10 * t0) / det)


def task_force(jac: Any, tau: Axes) -> Axes:
    """F with Jᵀ F = τ, (m,): exact for a square J (m = n; in closed form for 2 × 2), and the
    least-squares F for a redundant arm (n > m: the F whose Jᵀ F comes closest to τ, which
    leaves out τ's null-space part). Non-finite at a singular J, which the controller turns
    into a safe zero command."""
    m, n = len(jac), len(jac[0])
    if m == n == 2:
        return planar_task_force(jac, float(tau[0]), float(tau[1]))
    jt = np.asarray(jac, dtype=float).T  # (n, m)
    if m == n:
        try:
            return axes(np.linalg.solve(jt, np.asarray(tau, dtype=float)))
        except np.linalg.LinAlgError:
            return (math.nan,) * m
    return axes(np.linalg.lstsq(jt, np.asarray(tau, dtype=float), rcond=None)[0])


class ArmState(NamedTuple):
    """The measurement at step k and its task-space image through the controller's kinematics,
    as tuples of floats: n per joint quantity, m per task quantity (on the paper's planar arm
    n = m = 2: `arm.Pair`s).

    t: time, s; q: joint angles, rad (n,); dq: joint velocities, rad/s (n,); f_ext: F_e, the
    force that the tool exerts on the environment, N (m,); x: tool position, m (m,); dx = J q̇,
    m/s (m,); jac: J as m rows of n floats; jdot_qdot: J̇q̇, m/s² (m,). On the planar arm build it
    with `ArmState.measure`, once per step, for all consumers; for another arm from its model's
    kinematics (the task's rows of `UrdfArm.tool_state`).
    """

    t: float
    q: Axes
    dq: Axes
    f_ext: Axes
    x: Axes
    dx: Axes
    jac: tuple[Axes, ...]
    jdot_qdot: Axes

    @classmethod
    def measure(cls, model: ArmModel, t: float, q: Vec2 | Pair, dq: Vec2 | Pair, f_ext: Vec2 | Pair) -> ArmState:
        q, dq = pair(q), pair(dq)
        x, dx, jac, jdqd = model.task_kinematics(q, dq)
        return cls(float(t), q, dq, pair(f_ext), x, dx, jac, jdqd)


class JointDynamics(Protocol):
    """The controller's model of an arm as a model object (`UrdfArm`, `PlanarArm`): the joint-space
    terms of eq. (3) at a state. The task's kinematics (x, ẋ, J, J̇q̇) come with the measurement
    (`ArmState`), so M and h are all a model-based law asks of it."""

    def mass_matrix(self, q: NDArray[np.float64]) -> NDArray[np.float64]: ...  # (n, n), kg·m²
    def nonlinear_torque(self, q: NDArray[np.float64], dq: NDArray[np.float64]) -> NDArray[np.float64]: ...  # (n,)


_AXES_SPECS: dict[tuple[str, int], ParamSpec] = {}


def _on_axes(spec: ParamSpec, axes: int) -> ParamSpec:
    """`spec` (a law's per-axis array parameter; parameter names are unique) with `axes` values,
    made once per declaration and number of axes."""
    key = (spec.name, axes)
    if key not in _AXES_SPECS or _AXES_SPECS[key].default != spec.default:
        _AXES_SPECS[key] = dataclasses.replace(spec, length=axes)
    return _AXES_SPECS[key]


@dataclass(frozen=True)
class LawConfig:
    """Everything a law may read: what all laws share, and the laws' own parameter values.

    impedance: Md, Bd, Kd, one value per task axis; model: the controller's model, which the
    model-based laws (DB-IC, PB-IC, IM-IC) use for eq. (5): the planar arm's closed form
    (`ArmModel`, on its 2 task axes, with the closed form's own float operations), or a model
    object of any arm (`JointDynamics`: M and h; the kinematics come with `ArmState`), on any
    number of task axes; None for a law that needs no model (`imc_tde`); period: control period L, s;
    operational_inertia: (smallest, largest) eigenvalue of M_x along the task from the
    controller's model, kg, against which TDE's M̄x is checked; gains: parameter name → value
    for the parameters the laws declare (`ControlLaw.parameters`), every registered law's, so
    that any law's `check` can run on the set (a law reads its own: `ControlLaw.gains_of`);
    task_inertia: Λ⁻¹ along a task whose axis groups differ in unit (`pose`; operational_inertia
    then its translation's), None for another. `controller.Settings.from_parameters` builds one.
    """

    impedance: Impedance
    model: ArmModel | JointDynamics | None
    period: float
    operational_inertia: tuple[float, float]
    gains: Mapping[str, Any] = field(default_factory=dict)
    task_inertia: TaskInertia | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.period) and 0.0 < self.period <= 0.1):
            raise ParameterError(f"control_period must be in (0, 0.1] s, got {self.period}")
        lo, hi = self.operational_inertia
        if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo <= hi):
            raise ParameterError(f"operational_inertia must be 0 < min <= max kg, got {self.operational_inertia}")
        object.__setattr__(self, "gains", MappingProxyType(dict(self.gains)))
        # What the laws derive from this config, kept by `ControlLaw.derived` (the config is
        # frozen: a change is a new config, with nothing kept yet).
        object.__setattr__(self, "_derived", {})

    def at_inertia(self, inertia: tuple[float, float]) -> LawConfig:
        """This config with another `operational_inertia` (kg), for checking the laws at other
        poses: the laws' gains do not depend on it, so what they derived is shared."""
        other = dataclasses.replace(self, operational_inertia=inertia)
        object.__setattr__(other, "_derived", self._derived)  # type: ignore[attr-defined]
        return other

    @property
    def planar_model(self) -> ArmModel:
        """`model`, for the users of the planar arm's closed form; ParameterError without one."""
        if not isinstance(self.model, ArmModel):
            raise ParameterError("this needs the controller's model of the planar arm (LawConfig.model, an ArmModel)")
        return self.model

    @property
    def closed_form(self) -> bool:
        """Whether `model` is the planar arm's closed form (`ArmModel`), not a model object."""
        return isinstance(self.model, ArmModel)

    # Derived from the impedance, shared by every law: computed here and only here, as floats
    # per axis for the per-step maths. A law's own gains are derived in its `gains_of`.
    @cached_property
    def damping_over_mass(self) -> Axes:
        """Md⁻¹Bd, 1/s, per task axis."""
        return axes(self.impedance.damping / self.impedance.mass)

    @cached_property
    def stiffness_over_mass(self) -> Axes:
        """Md⁻¹Kd, 1/s², per task axis."""
        return axes(self.impedance.stiffness / self.impedance.mass)

    @cached_property
    def inverse_mass(self) -> Axes:
        """Md⁻¹, 1/kg, per task axis."""
        return axes(1.0 / self.impedance.mass)


def shared_gain_rows(config: LawConfig) -> tuple[tuple[float, ...], ...]:
    """The rows G_PERIOD … G_COEF of every law's `gain_rows`."""
    coef = config.model.coefficients if isinstance(config.model, ArmModel) else (0.0,) * 5
    return ((config.period,), config.damping_over_mass, config.stiffness_over_mass, config.inverse_mass, coef)


def elapsed_since(period: float, t: float, t_prev: float) -> float:
    """The time since the previous measurement, s: t − t_prev, or the control period L when
    there is none (t_prev NaN) or the stamps do not advance (`elapsed`)."""
    dt = t - t_prev
    return dt if dt > 0.0 and math.isfinite(dt) else period


def elapsed(config: LawConfig, t: float, t_prev: float | None) -> float:
    """The time since the previous measurement, s: t − t_prev, or L when there is none (or the
    stamps do not advance). Exactly L in lockstep; larger when a realtime controller skipped
    stale states, and then the laws must use it, not L, or a velocity difference over three
    periods is read as an acceleration over one."""
    return elapsed_since(config.period, t, math.nan if t_prev is None else t_prev)


def planar_model_based_torque(coef: Any, state: ArmState, u0: float, u1: float) -> Pair:
    """Eq. (5) with the typos read as docs/scenario.md says: τ = M̂ J⁻¹(u − J̇q̇) + N̂(q, q̇) + Jᵀ F_e,
    for u = (u0, u1), m/s², on the planar arm of `ArmModel.coefficients` coef (g's G_COEF row).

    M̂ and N̂ come from the controller's model (no friction terms, no payload). A singular J
    gives non-finite torques, which the controller turns into a safe zero command.
    """
    jac, jdqd = state.jac, state.jdot_qdot
    j00, j01, j10, j11 = jac[0][0], jac[0][1], jac[1][0], jac[1][1]
    r0, r1 = u0 - jdqd[0], u1 - jdqd[1]
    det = j00 * j11 - j01 * j10
    if det == 0.0:
        return (math.nan, math.nan)
    qdd0, qdd1 = (j11 * r0 - j01 * r1) / det, (j00 * r1 - j10 * r0) / det
    q, dq, f = state.q, state.dq, state.f_ext
    t0, t1 = planar_inverse_dynamics(coef, q[0], q[1], dq[0], dq[1], qdd0, qdd1)
    return (t0 + f[0] * j00 + f[1] * j10, t1 + f[0] * j01 + f[1] * j11)


def model_based_torque(model: ArmModel, state: ArmState, u: Pair) -> Pair:
    """Eq. (5) with the controller's `model` (`planar_model_based_torque`)."""
    return planar_model_based_torque(model.coefficients, state, u[0], u[1])


class ControlLaw(ABC):
    """An impedance control law: (state, reference) → τ, with a bumpless reset."""

    #: The value of the controller's `law` parameter that selects this class.
    name: ClassVar[str]
    #: One line for `--help` and the docs.
    summary: ClassVar[str]
    #: Its label in the report tables and the figure legends.
    title: ClassVar[str]
    #: Its matplotlib colour in the figures.
    color: ClassVar[str]
    #: The declarations of its own gains, named `<prefix>.<gain>`: the controller node declares,
    #: validates and documents them with the common parameters (`imcic_ros.core.parameters`).
    parameters: ClassVar[tuple[ParamSpec, ...]] = ()

    #: What `gains_of` derived from the current config, renewed by every `configure`.
    gains: Any
    #: The gains as the law's kernels read them, rows of floats (module docstring), renewed by
    #: every `configure` from `gain_rows_of`.
    gain_rows: tuple[tuple[float, ...], ...]

    def __init__(self, config: LawConfig) -> None:
        self.configure(config)

    @classmethod
    def derived(cls, config: LawConfig) -> Any:
        """`gains_of(config)`, computed once per law and config: a parameter check builds every
        law's config and checks it several ways (the task, the poses, the switch to each law),
        and a set is checked between two control steps."""
        kept: dict[type, Any] = config._derived  # type: ignore[attr-defined]
        if cls not in kept:
            kept[cls] = cls.gains_of(config)
        return kept[cls]

    @classmethod
    def parameter_values(cls, config: LawConfig) -> dict[str, Any]:
        """This law's parameter values in `config.gains`, each validated against its declaration;
        ParameterError names a missing or invalid one."""
        values = {}
        for spec in cls.parameters:
            if spec.name in cls.per_axis:  # one value per task axis: as many as the impedance has
                spec = _on_axes(spec, config.impedance.axes)
            if spec.name not in config.gains:
                raise ParameterError(
                    f"the law {cls.name} needs its parameter {spec.name!r}, missing from LawConfig.gains: "
                    "build the config with controller.Settings.from_parameters, or give every registered "
                    "law's parameters"
                )
            values[spec.name] = validate(spec, config.gains[spec.name])
        return values

    @classmethod
    def gains_of(cls, config: LawConfig) -> Any:
        """The gains the per-step maths uses, derived once per configuration from
        `parameter_values` (default: those values as they are)."""
        return cls.parameter_values(config)

    #: Whether the law's torque is eq. (5) through the controller's model (LawConfig.model).
    model_based: ClassVar[bool] = False
    #: Its array parameters that hold one value per task axis (declared with the planar task's
    #: two; a config of m axes takes m).
    per_axis: ClassVar[frozenset[str]] = frozenset()

    @classmethod
    def check(cls, config: LawConfig) -> None:
        """Raise ParameterError if `config` cannot work for this law (default: its parameters
        must be present and valid, one per task axis where they are per axis; a model-based law
        needs a model: the planar closed form on its 2 task axes, or a model object)."""
        if cls.model_based:
            m = config.impedance.axes
            if config.model is None:
                raise ParameterError(
                    f"the law {cls.name} computes its torque through the controller's model (eq. (5)), and "
                    "LawConfig.model is None: give the arm's model (the planar ArmModel, or a model object such "
                    "as UrdfArm), or use imc_tde, which needs none"
                )
            if config.closed_form and m != 2:
                raise ParameterError(
                    f"the law {cls.name} with the closed-form model is written for the planar arm's 2 task axes, "
                    f"not {m}: give the arm as a model object (LawConfig.model = UrdfArm or PlanarArm), or use "
                    "imc_tde"
                )
        cls.derived(config)

    def configure(self, config: LawConfig) -> None:
        """Take new gains from the next step on; the internal state is kept."""
        self.check(config)
        self.config = config
        self.gains = self.derived(config)
        self.gain_rows = self.gain_rows_of(config, self.gains)

    @classmethod
    def gain_rows_of(cls, config: LawConfig, gains: Any) -> tuple[tuple[float, ...], ...]:
        """`gain_rows` for `config` and its `gains_of`: the shared rows (G_PERIOD … G_COEF), then
        the law's own (default: none)."""
        return shared_gain_rows(config)

    @abstractmethod
    def reset(self, state: ArmState, tau_prev: Axes, prev_state: ArmState | None = None) -> None:
        """Start from the measured `state` as if the law had been running: `tau_prev` is the
        torque applied over the last period and `prev_state` the measurement before `state`
        (None at start-up, when the arm is taken to be at rest)."""

    @abstractmethod
    def update(self, state: ArmState, ref: ReferencePoint) -> Axes:
        """τ_k, N·m, for measurement `state` and reference `ref` at step k."""

    def applied(self, tau: Axes) -> None:  # noqa: B027 - optional hook, no-op by default
        """Told the torque that was really applied when it differs from `update`'s (saturation)."""
