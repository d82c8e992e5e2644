"""The one interface of an impedance control law, and what every law is given.

A law maps the measured arm state and the reference (x_d, ẋ_d, ẍ_d) at step k to the joint
torques τ_k held over the next control period L. `reset` starts it bumplessly from the
measured state (used at start-up and whenever the controller switches to it mid-run), and
`configure` changes its gains without losing its internal state.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from functools import cached_property
from typing import ClassVar, NamedTuple

import numpy as np

from imcic_ros.core.arm import ArmModel, Pair, PairMat, Vec2, pair
from imcic_ros.core.impedance import Impedance
from imcic_ros.core.trajectory import ReferencePoint
from imcic_ros.errors import ParameterError

__all__ = ["ArmState", "ControlLaw", "LawConfig", "Pair", "elapsed", "model_based_torque"]


class ArmState(NamedTuple):
    """The measurement at step k and its task-space image through the controller's kinematics,
    as float pairs (see `arm.Pair`).

    t: time, s; q: joint angles, rad; dq: joint velocities, rad/s; f_ext: F_e, the force that
    the tip exerts on the environment, N; x: tip position, m; dx = J q̇, m/s; jac: J as rows;
    jdot_qdot: J̇q̇, m/s². Build it with `ArmState.measure`, once per step, for all consumers.
    """

    t: float
    q: Pair
    dq: Pair
    f_ext: Pair
    x: Pair
    dx: Pair
    jac: PairMat
    jdot_qdot: Pair

    @classmethod
    def measure(cls, model: ArmModel, t: float, q: Vec2 | Pair, dq: Vec2 | Pair, f_ext: Vec2 | Pair) -> ArmState:
        q, dq = pair(q), pair(dq)
        x, dx, jac, jdqd = model.task_kinematics(q, dq)
        return cls(float(t), q, dq, pair(f_ext), x, dx, jac, jdqd)


def _vec(name: str, value: object, minimum: float, inclusive: bool = False) -> Vec2:
    arr = np.asarray(value, dtype=float).reshape(-1)
    ok = arr.shape == (2,) and bool(np.all(np.isfinite(arr)))
    ok = ok and bool(np.all(arr >= minimum) if inclusive else np.all(arr > minimum))
    if not ok:
        rel = ">=" if inclusive else ">"
        raise ParameterError(f"{name} must be two finite numbers {rel} {minimum}, got {arr.tolist()}")
    return arr


@dataclass(frozen=True)
class LawConfig:
    """Everything a law may read. Each law uses only its own fields.

    impedance: Md, Bd, Kd; model: the controller's arm model (kinematics for all laws, dynamics
    for the model-based ones); period: control period L, s; kp (1/s²), kv (1/s): PB-IC inner
    loop (10); im_kp, im_kv: the same for IM-IC, tuned separately; mbar: M̄x of TDE (33), kg,
    diagonal [x, y]; lpf_cutoff: λ of (42), rad/s, 0 = no filter; operational_inertia:
    (smallest, largest) eigenvalue of M_x along the task from `model`, kg, against which M̄x is
    checked. The defaults live in one place, the parameter declarations
    (`imcic_ros.core.parameters`); `controller.Settings.from_parameters` builds a LawConfig.
    """

    impedance: Impedance
    model: ArmModel
    period: float
    kp: Vec2
    kv: Vec2
    im_kp: Vec2
    im_kv: Vec2
    mbar: Vec2
    lpf_cutoff: float
    operational_inertia: tuple[float, float]

    def __post_init__(self) -> None:
        if not (math.isfinite(self.period) and 0.0 < self.period <= 0.1):
            raise ParameterError(f"control_period must be in (0, 0.1] s, got {self.period}")
        object.__setattr__(self, "kp", _vec("pb_ic.kp", self.kp, 0.0))
        object.__setattr__(self, "kv", _vec("pb_ic.kv", self.kv, 0.0))
        object.__setattr__(self, "im_kp", _vec("im_ic.kp", self.im_kp, 0.0))
        object.__setattr__(self, "im_kv", _vec("im_ic.kv", self.im_kv, 0.0))
        object.__setattr__(self, "mbar", _vec("tde.mbar", self.mbar, 0.0))
        if not (math.isfinite(self.lpf_cutoff) and self.lpf_cutoff >= 0.0):
            raise ParameterError(f"tde.lpf_cutoff must be >= 0 rad/s (0 = off), got {self.lpf_cutoff}")
        lo, hi = self.operational_inertia
        if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo <= hi):
            raise ParameterError(f"operational_inertia must be 0 < min <= max kg, got {self.operational_inertia}")

    # Derived gains, computed here and only here, as floats per axis for the per-step maths.
    @cached_property
    def tde_gain(self) -> float:
        """g = λL/(1 + λL) of eq. (43); 1 without the filter."""
        lam_l = self.lpf_cutoff * self.period
        return 1.0 if self.lpf_cutoff == 0.0 else lam_l / (1.0 + lam_l)

    @cached_property
    def damping_over_mass(self) -> Pair:
        """Md⁻¹Bd, 1/s."""
        return pair(self.impedance.damping / self.impedance.mass)

    @cached_property
    def stiffness_over_mass(self) -> Pair:
        """Md⁻¹Kd, 1/s²."""
        return pair(self.impedance.stiffness / self.impedance.mass)

    @cached_property
    def inverse_mass(self) -> Pair:
        """Md⁻¹, 1/kg."""
        return pair(1.0 / self.impedance.mass)

    @cached_property
    def effective_mbar(self) -> Pair:
        """g·M̄x, kg: the TDE gain with the filter folded in, eq. (43)."""
        return pair(self.tde_gain * self.mbar)

    @cached_property
    def pb_ic_gains(self) -> tuple[Pair, Pair]:
        """(Kp, Kv) of PB-IC's inner loop (10)."""
        return pair(self.kp), pair(self.kv)

    @cached_property
    def im_ic_gains(self) -> tuple[Pair, Pair]:
        """(Kp, Kv) of IM-IC's inner loop."""
        return pair(self.im_kp), pair(self.im_kv)


def elapsed(config: LawConfig, t: float, t_prev: float | None) -> float:
    """The time since the previous measurement, s: t − t_prev, or L when there is none (or the
    stamps do not advance). Exactly L in lockstep; larger when a realtime controller skipped
    stale states, and then the laws must use it, not L, or a velocity difference over three
    periods is read as an acceleration over one."""
    if t_prev is None:
        return config.period
    dt = t - t_prev
    return dt if dt > 0.0 and math.isfinite(dt) else config.period


def model_based_torque(model: ArmModel, state: ArmState, u: Pair) -> Pair:
    """Eq. (5) with the typos read as SCENARIO.md says: τ = M̂ J⁻¹(u − J̇q̇) + N̂(q, q̇) + Jᵀ F_e.

    M̂ and N̂ come from the controller's `model` (no friction terms, no payload). A singular J
    gives non-finite torques, which the controller turns into a safe zero command.
    """
    (j00, j01), (j10, j11) = state.jac
    jd0, jd1 = state.jdot_qdot
    r0, r1 = u[0] - jd0, u[1] - jd1
    det = j00 * j11 - j01 * j10
    if det == 0.0:
        return (math.nan, math.nan)
    qdd0, qdd1 = (j11 * r0 - j01 * r1) / det, (j00 * r1 - j10 * r0) / det
    (q0, q1), (w0, w1), (f0, f1) = state.q, state.dq, state.f_ext
    t0, t1 = model.inverse_dynamics_floats(q0, q1, w0, w1, qdd0, qdd1)
    return (t0 + f0 * j00 + f1 * j10, t1 + f0 * j01 + f1 * j11)


class ControlLaw(ABC):
    """An impedance control law: (state, reference) → τ, with a bumpless reset."""

    #: The value of the controller's `law` parameter that selects this class.
    name: ClassVar[str]
    #: One line for `--help` and the docs.
    summary: ClassVar[str]

    def __init__(self, config: LawConfig) -> None:
        self.check(config)
        self.config = config

    @classmethod  # noqa: B027 - an optional hook, accepting by default
    def check(cls, config: LawConfig) -> None:
        """Raise ParameterError if `config` cannot work for this law (default: accept)."""

    def configure(self, config: LawConfig) -> None:
        """Take new gains from the next step on; the internal state is kept."""
        self.check(config)
        self.config = config

    @abstractmethod
    def reset(self, state: ArmState, tau_prev: Pair, prev_state: ArmState | None = None) -> None:
        """Start from the measured `state` as if the law had been running: `tau_prev` is the
        torque applied over the last period and `prev_state` the measurement before `state`
        (None at start-up, when the arm is taken to be at rest)."""

    @abstractmethod
    def update(self, state: ArmState, ref: ReferencePoint) -> Pair:
        """τ_k, N·m, for measurement `state` and reference `ref` at step k."""

    def applied(self, tau: Pair) -> None:  # noqa: B027 - optional hook, no-op by default
        """Told the torque that was really applied when it differs from `update`'s (saturation)."""
