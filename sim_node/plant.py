"""The plant: the true arm, its joint friction, an optional tip payload and the wall, integrated
over one control period at a time with the torque held constant (zero-order hold).

Friction (`friction.model`):
- `stick_slip` (default): Coulomb friction with stiction, τ_f ∈ c·Sign(q̇) + b·q̇. A joint at
  rest stays exactly at rest while the friction torque that holds it, found from the dynamics
  with that joint locked, is within ±c (SCENARIO.md: "a joint at rest stays at rest until
  the torque on it exceeds c"); a sliding joint feels c·sign(q̇) + b·q̇. Integrated event by
  event: RK4 within a mode (each joint stuck, or sliding one way), the instants where a
  sliding joint's velocity reaches zero or a stuck joint's holding torque reaches c located
  by bisection, the mode chosen anew there (of the 9 combinations, the one consistent with
  the set-valued law). Why this model: it is the paper's friction (Coulomb + viscous) taken
  literally, with no parameter it does not give; a smoothing c·tanh(q̇/v_s) turns stiction
  into a damper of c/v_s N·m·s/rad (200–300 at v_s = 0.01 rad/s) that TDE cancels almost
  perfectly, and converges only at v_s ≲ 1e-3 rad/s with 50+ RK4 steps per millisecond;
  LuGre would add bristle parameters that the paper does not give and a stiff state; a
  Karnopp velocity band lets a "stuck" joint creep and is a one-joint model.
- `tanh`: c·tanh(q̇/v_s) + b·q̇, v_s = `friction.smoothing_velocity`; kept for comparison.

Integration: classical fourth-order Runge–Kutta with `substeps` equal steps per control period.
`integrator.substeps` = 0 chooses them from the stiffest time constant of the current
parameters (`auto_substeps`): the eigenvalues λ of the dynamics linearised about rest in
contact with the wall, over every configuration of the arm without payload (a payload only
adds inertia), must satisfy |λ|·h ≤ 0.5. An explicit number whose step lies outside RK4's
stability region (|R(λh)| > 1 for some λ) is refused with the reason (`check_substeps`).
With the defaults the stiffest mode is the wall (√(Ke/m) ≈ 2.6e2 rad/s) and two steps of
0.5 ms are used; `tanh` at v_s = 1e-3 rad/s has a real mode near −2.7e4 1/s and needs 55.

The right-hand side is written with plain floats and compiled with numba: an in-process run
of the 20 s task must take well under a second. The same functions run uncompiled through
`.py_func`, and the tests cross-check them against `ArmModel.mass_matrix` / `coriolis` /
`Friction.torque` / `Wall.normal_force`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from imcic_ros.arm import ArmModel, Pair, Vec2, pair
from imcic_ros.errors import ParameterError
from imcic_ros.parameters import SIM_NODE, defaults, merge

from .wall import Wall

__all__ = [
    "FRICTION_MODELS",
    "Friction",
    "Measurement",
    "Plant",
    "PlantParams",
    "auto_substeps",
    "check_substeps",
    "joint_acceleration",
    "plant_from_parameters",
    "plant_params",
    "rk4_period",
    "stick_slip_period",
    "stiffest_eigenvalues",
]

FRICTION_MODELS = ("stick_slip", "tanh")
#: |λ|·h of the stiffest mode that `integrator.substeps` = 0 aims for (RK4's stability
#: boundary is at 2.6–2.8): results change by < 1 % when the step is halved (test_plant.py).
AUTO_STEP_TARGET = 0.5


@dataclass(frozen=True)
class Friction:
    """Joint friction: Coulomb c (N·m) with stiction, or smoothed as c·tanh(q̇/v_s), plus
    viscous b·q̇ (b in N·m·s/rad). model: `stick_slip` | `tanh`; smoothing_velocity: v_s, rad/s,
    used by `tanh` only."""

    coulomb: tuple[float, float] = (2.0, 3.08)
    viscous: tuple[float, float] = (0.614, 0.614)
    smoothing_velocity: float = 1e-3
    model: str = "stick_slip"

    def __post_init__(self) -> None:
        for name in ("coulomb", "viscous"):
            pair = tuple(float(v) for v in getattr(self, name))
            if len(pair) != 2 or not all(math.isfinite(v) and v >= 0.0 for v in pair):
                raise ParameterError(f"friction.{name} must be two finite values >= 0, got {list(pair)}")
            object.__setattr__(self, name, pair)
        if not (math.isfinite(self.smoothing_velocity) and self.smoothing_velocity > 0.0):
            raise ParameterError(f"friction.smoothing_velocity must be > 0 rad/s, got {self.smoothing_velocity}")
        if self.model not in FRICTION_MODELS:
            raise ParameterError(f"friction.model = {self.model!r} is not allowed: one of {', '.join(FRICTION_MODELS)}")

    def torque(self, dq: Vec2) -> Vec2:
        """τ_f(q̇), N·m, opposing the motion, for a joint that moves (the sliding branch;
        0 for the Coulomb part of a joint at rest, whose friction the dynamics decide)."""
        c, b, vs = self.coulomb, self.viscous, self.smoothing_velocity
        if self.model == "tanh":
            return np.array([c[i] * math.tanh(dq[i] / vs) + b[i] * dq[i] for i in range(2)])
        return np.array([c[i] * float(np.sign(dq[i])) + b[i] * dq[i] for i in range(2)])


@dataclass(frozen=True)
class PlantParams:
    """Everything that defines the simulated world. period: control period L, s; substeps:
    RK4 steps per period, 0 = chosen from the stiffest time constant (`auto_substeps`)."""

    arm: ArmModel = field(default_factory=ArmModel)
    wall: Wall = field(default_factory=Wall)
    friction: Friction = field(default_factory=Friction)
    period: float = 0.001
    substeps: int = 0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.period) and 0.0 < self.period <= 0.1):
            raise ParameterError(f"the control period must be in (0, 0.1] s, got {self.period}")
        if not (0 <= int(self.substeps) <= 100_000):
            raise ParameterError(f"integrator.substeps must be in [0, 100000] (0 = automatic), got {self.substeps}")

    @property
    def steps_per_period(self) -> int:
        """The RK4 steps per control period in use: `substeps`, or the automatic choice."""
        return int(self.substeps) if self.substeps else auto_substeps(self)


class Measurement(NamedTuple):
    """A state of the arm at time t (s): joint angles q (rad), velocities dq (rad/s), the
    torque applied over the last period tau (N·m) and F_e (N), the force of the tip on the wall.
    The plant gives the truth; `sim_node.sensors` turns it into what the sensors report."""

    t: float
    q: Vec2
    dq: Vec2
    tau: Vec2
    f_ext: Vec2


Coefficients = tuple[
    float, float, float, float, float, float, float, float, float, float, float, float, float, float, float
]

# Joint modes of the stick–slip kernel: sliding forwards / backwards (the sign of the Coulomb
# torque), stuck, or free (a joint without Coulomb friction never sticks).
_FWD, _BWD, _STUCK, _FREE = 1, -1, 0, 2
_MAX_EVENTS = 16  # per RK4 step; beyond that (never seen) the step is taken as it is
_BISECTIONS = 30  # locates an event to 2⁻³⁰ of a step


@njit(cache=True)
def _terms(
    c: Coefficients, q1: float, q2: float, w1: float, w2: float, t1: float, t2: float
) -> tuple[float, float, float, float, float]:
    """(M11, M12, M22, r1, r2): M(q) and r = τ − c(q, q̇) − g(q) − b q̇ − Jᵀ F_e, all of the
    dynamics but the Coulomb torque (see `joint_acceleration` for c)."""
    a1, a2, a3, g1, g2, l1, l2 = c[0], c[1], c[2], c[3], c[4], c[5], c[6]
    b1, b2, yw, ke, be = c[9], c[10], c[12], c[13], c[14]
    cos2, sin2 = math.cos(q2), math.sin(q2)
    m11 = a1 + a2 + 2.0 * a3 * cos2
    m12 = a2 + a3 * cos2
    h = a3 * sin2
    q12 = q1 + q2
    cq1, sq1, cq12, sq12 = math.cos(q1), math.sin(q1), math.cos(q12), math.sin(q12)
    r1 = t1 + h * w2 * (2.0 * w1 + w2) - g1 * cq1 - g2 * cq12 - b1 * w1
    r2 = t2 - h * w1 * w1 - g2 * cq12 - b2 * w2
    depth = l1 * sq1 + l2 * sq12 - yw
    if depth > 0.0:
        # Only the y row of J enters Jᵀ F_e; ẏ = J[1] q̇.
        jy1, jy2 = l1 * cq1 + l2 * cq12, l2 * cq12
        fy = ke * depth + be * (jy1 * w1 + jy2 * w2)
        if fy > 0.0:
            r1 -= jy1 * fy
            r2 -= jy2 * fy
    return m11, m12, a2, r1, r2


@njit(cache=True)
def joint_acceleration(
    c: Coefficients, q1: float, q2: float, w1: float, w2: float, t1: float, t2: float
) -> tuple[float, float]:
    """q̈ from M q̈ = τ − c(q, q̇) − g(q) − τ_f(q̇) − Jᵀ F_e with smoothed friction c·tanh(q̇/v_s).

    c = (a1, a2, a3, g1, g2, l1, l2, c1, c2, b1, b2, 1/v_s, y_wall, Ke, Be), see `Plant._load`.
    """
    m11, m12, m22, r1, r2 = _terms(c, q1, q2, w1, w2, t1, t2)
    r1 -= c[7] * math.tanh(w1 * c[11])
    r2 -= c[8] * math.tanh(w2 * c[11])
    det = m11 * m22 - m12 * m12
    return (m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det


@njit(cache=True)
def rk4_period(
    c: Coefficients, q1: float, q2: float, w1: float, w2: float, t1: float, t2: float, h: float, n: int
) -> tuple[float, float, float, float]:
    """n classical RK4 steps of size h (s) of the state (q1, q2, q̇1, q̇2) with τ = (t1, t2)
    held, friction smoothed (`tanh`)."""
    for _ in range(n):
        hh = 0.5 * h
        k1a, k1b = joint_acceleration(c, q1, q2, w1, w2, t1, t2)
        v2a, v2b = w1 + hh * k1a, w2 + hh * k1b
        k2a, k2b = joint_acceleration(c, q1 + hh * w1, q2 + hh * w2, v2a, v2b, t1, t2)
        v3a, v3b = w1 + hh * k2a, w2 + hh * k2b
        k3a, k3b = joint_acceleration(c, q1 + hh * v2a, q2 + hh * v2b, v3a, v3b, t1, t2)
        v4a, v4b = w1 + h * k3a, w2 + h * k3b
        k4a, k4b = joint_acceleration(c, q1 + h * v3a, q2 + h * v3b, v4a, v4b, t1, t2)
        q1 += h / 6.0 * (w1 + 2.0 * v2a + 2.0 * v3a + v4a)
        q2 += h / 6.0 * (w2 + 2.0 * v2b + 2.0 * v3b + v4b)
        w1 += h / 6.0 * (k1a + 2.0 * k2a + 2.0 * k3a + k4a)
        w2 += h / 6.0 * (k1b + 2.0 * k2b + 2.0 * k3b + k4b)
    return q1, q2, w1, w2


# ---- stick–slip ---------------------------------------------------------------------------
@njit(cache=True)
def _mode_dynamics(
    c1: float, c2: float, m11: float, m12: float, m22: float, r1: float, r2: float, s1: int, s2: int
) -> tuple[float, float, float, float]:
    """(q̈1, q̈2, h1, h2) in joint modes (s1, s2): a stuck joint has q̈ = 0 and needs the
    holding friction torque h (N·m); a sliding one feels ±c; a free one no Coulomb torque."""
    f1 = c1 * s1 if s1 == _FWD or s1 == _BWD else 0.0
    f2 = c2 * s2 if s2 == _FWD or s2 == _BWD else 0.0
    if s1 != _STUCK and s2 != _STUCK:
        det = m11 * m22 - m12 * m12
        e1, e2 = r1 - f1, r2 - f2
        return (m22 * e1 - m12 * e2) / det, (m11 * e2 - m12 * e1) / det, 0.0, 0.0
    if s1 == _STUCK and s2 == _STUCK:
        return 0.0, 0.0, r1, r2
    if s1 == _STUCK:
        a2 = (r2 - f2) / m22
        return 0.0, a2, r1 - m12 * a2, 0.0
    a1 = (r1 - f1) / m11
    return a1, 0.0, 0.0, r2 - m12 * a1


@njit(cache=True)
def _consistent(s: int, w: float, acc: float, hold: float, coulomb: float) -> bool:
    """Does mode s agree with the set-valued Coulomb law at velocity w?"""
    if s == _STUCK:
        return abs(hold) <= coulomb
    if s == _FREE or w != 0.0:
        return True
    return s * acc > 0.0  # starting to slide from rest: in the direction it accelerates


@njit(cache=True)
def _mode_of(coulomb: float, w: float, k: int) -> int:
    """The k-th candidate mode of a joint: its sliding direction, or (at rest) stuck, +, −."""
    if coulomb == 0.0:
        return _FREE
    if w > 0.0:
        return _FWD
    if w < 0.0:
        return _BWD
    return _STUCK if k == 0 else (_FWD if k == 1 else _BWD)


@njit(cache=True)
def _select_mode(c: Coefficients, q1: float, q2: float, w1: float, w2: float, t1: float, t2: float) -> tuple[int, int]:
    """The joint modes at this state: sliding joints keep their direction; for joints at rest
    the first consistent combination of stuck / sliding forwards / backwards (one exists and
    is unique for a positive definite M: this is a 2×2 linear complementarity problem)."""
    c1, c2 = c[7], c[8]
    n1 = 3 if (c1 > 0.0 and w1 == 0.0) else 1
    n2 = 3 if (c2 > 0.0 and w2 == 0.0) else 1
    if n1 == 1 and n2 == 1:
        return _mode_of(c1, w1, 0), _mode_of(c2, w2, 0)
    m11, m12, m22, r1, r2 = _terms(c, q1, q2, w1, w2, t1, t2)
    for i in range(n1):
        s1 = _mode_of(c1, w1, i)
        for j in range(n2):
            s2 = _mode_of(c2, w2, j)
            a1, a2, h1, h2 = _mode_dynamics(c1, c2, m11, m12, m22, r1, r2, s1, s2)
            if _consistent(s1, w1, a1, h1, c1) and _consistent(s2, w2, a2, h2, c2):
                return s1, s2
    # Only at a boundary, by rounding: release a joint at rest towards its unbalanced torque.
    s1, s2 = _mode_of(c1, w1, 0), _mode_of(c2, w2, 0)
    if s1 == _STUCK and abs(r1) > c1:
        s1 = _FWD if r1 > 0.0 else _BWD
    if s2 == _STUCK and abs(r2) > c2:
        s2 = _FWD if r2 > 0.0 else _BWD
    return s1, s2


@njit(cache=True)
def _mode_acceleration(
    c: Coefficients, s1: int, s2: int, q1: float, q2: float, w1: float, w2: float, t1: float, t2: float
) -> tuple[float, float]:
    m11, m12, m22, r1, r2 = _terms(c, q1, q2, w1, w2, t1, t2)
    a1, a2, _, _ = _mode_dynamics(c[7], c[8], m11, m12, m22, r1, r2, s1, s2)
    return a1, a2


@njit(cache=True)
def _rk4_mode(
    c: Coefficients, s1: int, s2: int, q1: float, q2: float, w1: float, w2: float, t1: float, t2: float, h: float
) -> tuple[float, float, float, float]:
    """One RK4 step of size h in fixed joint modes (a stuck joint's q and q̇ do not move)."""
    hh = 0.5 * h
    k1a, k1b = _mode_acceleration(c, s1, s2, q1, q2, w1, w2, t1, t2)
    v2a, v2b = w1 + hh * k1a, w2 + hh * k1b
    k2a, k2b = _mode_acceleration(c, s1, s2, q1 + hh * w1, q2 + hh * w2, v2a, v2b, t1, t2)
    v3a, v3b = w1 + hh * k2a, w2 + hh * k2b
    k3a, k3b = _mode_acceleration(c, s1, s2, q1 + hh * v2a, q2 + hh * v2b, v3a, v3b, t1, t2)
    v4a, v4b = w1 + h * k3a, w2 + h * k3b
    k4a, k4b = _mode_acceleration(c, s1, s2, q1 + h * v3a, q2 + h * v3b, v4a, v4b, t1, t2)
    return (
        q1 + h / 6.0 * (w1 + 2.0 * v2a + 2.0 * v3a + v4a),
        q2 + h / 6.0 * (w2 + 2.0 * v2b + 2.0 * v3b + v4b),
        w1 + h / 6.0 * (k1a + 2.0 * k2a + 2.0 * k3a + k4a),
        w2 + h / 6.0 * (k1b + 2.0 * k2b + 2.0 * k3b + k4b),
    )


@njit(cache=True)
def _beyond_wall(c: Coefficients, q1: float, q2: float) -> bool:
    return c[5] * math.sin(q1) + c[6] * math.sin(q1 + q2) > c[12]


@njit(cache=True)
def _mode_ends(
    c: Coefficients, s1: int, s2: int, inside: bool, q1: float, q2: float, w1: float, w2: float, t1: float, t2: float
) -> bool:
    """Has the mode ended by this state? A sliding joint reached or passed zero velocity, a
    stuck joint needs more than c to stay stuck, or the tip crossed the wall (`inside`: it
    was beyond the wall when the mode began; the kink of the wall force is located too, or
    it would cost RK4 its order at every contact)."""
    if _beyond_wall(c, q1, q2) != inside:
        return True
    if (s1 == _FWD or s1 == _BWD) and s1 * w1 <= 0.0:
        return True
    if (s2 == _FWD or s2 == _BWD) and s2 * w2 <= 0.0:
        return True
    if s1 != _STUCK and s2 != _STUCK:
        return False
    m11, m12, m22, r1, r2 = _terms(c, q1, q2, w1, w2, t1, t2)
    _, _, h1, h2 = _mode_dynamics(c[7], c[8], m11, m12, m22, r1, r2, s1, s2)
    return (s1 == _STUCK and abs(h1) > c[7]) or (s2 == _STUCK and abs(h2) > c[8])


@njit(cache=True)
def stick_slip_period(
    c: Coefficients, q1: float, q2: float, w1: float, w2: float, t1: float, t2: float, h: float, n: int
) -> tuple[float, float, float, float]:
    """n RK4 steps of size h (s) with Coulomb friction and stiction (`stick_slip`), τ held.

    Within a step the joint modes and the side of the wall are fixed; where one of them ends
    (see `_mode_ends`) the instant is bisected, the state taken just past it (a sliding joint
    that reached zero velocity is put exactly at rest), the modes chosen anew and the rest of
    the step integrated.
    """
    for _ in range(n):
        left = h
        for event in range(_MAX_EVENTS + 1):
            s1, s2 = _select_mode(c, q1, q2, w1, w2, t1, t2)
            inside = _beyond_wall(c, q1, q2)
            e1, e2, e3, e4 = _rk4_mode(c, s1, s2, q1, q2, w1, w2, t1, t2, left)
            if event == _MAX_EVENTS or not _mode_ends(c, s1, s2, inside, e1, e2, e3, e4, t1, t2):
                q1, q2, w1, w2 = e1, e2, e3, e4
                break
            lo, hi = 0.0, 1.0
            for _b in range(_BISECTIONS):
                mid = 0.5 * (lo + hi)
                f1, f2, f3, f4 = _rk4_mode(c, s1, s2, q1, q2, w1, w2, t1, t2, mid * left)
                if _mode_ends(c, s1, s2, inside, f1, f2, f3, f4, t1, t2):
                    hi = mid
                else:
                    lo = mid
            q1, q2, w1, w2 = _rk4_mode(c, s1, s2, q1, q2, w1, w2, t1, t2, hi * left)
            if (s1 == _FWD or s1 == _BWD) and s1 * w1 <= 0.0:
                w1 = 0.0
            if (s2 == _FWD or s2 == _BWD) and s2 * w2 <= 0.0:
                w2 = 0.0
            left -= hi * left
            if left <= 0.0:
                break
    return q1, q2, w1, w2


@njit(cache=True)
def tip_state(c: Coefficients, q1: float, q2: float, w1: float, w2: float) -> tuple[float, float]:
    """(y, ẏ) of the tip, m and m/s."""
    l1, l2 = c[5], c[6]
    q12 = q1 + q2
    return l1 * math.sin(q1) + l2 * math.sin(q12), (l1 * math.cos(q1) + l2 * math.cos(q12)) * w1 + l2 * math.cos(
        q12
    ) * w2


# ---- step size ----------------------------------------------------------------------------
def stiffest_eigenvalues(params: PlantParams) -> np.ndarray:
    """The eigenvalues λ (1/s, complex) of the dynamics linearised about rest, in contact with
    the wall, for configurations over the whole joint space of the arm without payload, shape (K,).

    Linearised: d/dt [δq, δq̇] = [[0, I], [−M⁻¹K, −M⁻¹D]] with K = Ke·j jᵀ (j the y row of J)
    and D = diag(b) + Be·j jᵀ, plus diag(c/v_s) for `tanh` (its slope at q̇ = 0; stiction
    contributes no slope: its events are located, not integrated through).
    """
    arm = params.arm.with_payload(0.0)
    fr, wall = params.friction, params.wall
    q1 = np.linspace(-math.pi, math.pi, 24, endpoint=False)
    q2 = np.linspace(0.02, math.pi - 0.02, 24)
    g1, g2 = np.meshgrid(q1, q2, indexing="ij")
    qs = np.column_stack([g1.ravel(), g2.ravel()])
    slope = np.array(fr.viscous, dtype=float)
    if fr.model == "tanh":
        slope = slope + np.array(fr.coulomb) / fr.smoothing_velocity
    systems = np.zeros((len(qs), 4, 4))
    for i, q in enumerate(qs):
        j = arm.jacobian(q)[1]
        jj = np.outer(j, j)
        m_inv = np.linalg.inv(arm.mass_matrix(q))
        systems[i, 0:2, 2:4] = np.eye(2)
        systems[i, 2:4, 0:2] = -m_inv @ (wall.stiffness * jj)
        systems[i, 2:4, 2:4] = -m_inv @ (np.diag(slope) + wall.damping * jj)
    return np.linalg.eigvals(systems).ravel()


def _rk4_gain(z: np.ndarray) -> np.ndarray:
    """|R(z)| of classical RK4, R(z) = 1 + z + z²/2 + z³/6 + z⁴/24."""
    return np.abs(1.0 + z + z**2 / 2.0 + z**3 / 6.0 + z**4 / 24.0)


def auto_substeps(params: PlantParams) -> int:
    """The RK4 steps per control period for which |λ|·h ≤ AUTO_STEP_TARGET for every λ of
    `stiffest_eigenvalues` (at least 1)."""
    rate = float(np.max(np.abs(stiffest_eigenvalues(params))))
    return max(1, math.ceil(rate * params.period / AUTO_STEP_TARGET - 1e-9))


def check_substeps(params: PlantParams) -> None:
    """Raise ParameterError if an explicit `substeps` puts a mode outside RK4's stability region."""
    if not params.substeps:
        return
    h = params.period / int(params.substeps)
    lam = stiffest_eigenvalues(params)
    lam = lam[lam.real <= 0.0]  # a growing mode is the physics (e.g. gravity), not the integrator
    gain = _rk4_gain(lam * h)
    if np.all(gain <= 1.0 + 1e-12):
        return
    worst = lam[int(np.argmax(gain))]
    raise ParameterError(
        f"integrator.substeps = {params.substeps} is unstable: a step of {h * 1e3:.4g} ms puts the stiffest mode "
        f"(λ = {worst.real:.4g}{worst.imag:+.4g}j 1/s, friction.model = {params.friction.model}) outside the RK4 "
        f"stability region (|R(λh)| = {float(np.max(gain)):.3g} > 1). Use at least {auto_substeps(params)} "
        "substeps, or 0 to choose them from the parameters."
    )


class Plant:
    """The simulated arm and wall, advanced one control period per `step`."""

    def __init__(self, params: PlantParams, q0: Vec2, dq0: Vec2 | None = None) -> None:
        check_substeps(params)
        self.substeps = params.steps_per_period  # a payload only slows the arm: kept when it changes
        self.params = params
        self.steps = 0
        self.q = np.array(q0, dtype=float)
        self.dq = np.zeros(2) if dq0 is None else np.array(dq0, dtype=float)
        self.tau = np.zeros(2)
        self._load(params)
        # Load (or compile) the kernels now: their first call costs ~0.25 s, which must not
        # fall on the first step of a 1 kHz loop.
        self._kernel(self._c, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, params.period, 0)
        tip_state(self._c, 0.0, 0.0, 0.0, 0.0)

    def _load(self, params: PlantParams) -> None:
        self.params = params
        self._kernel = stick_slip_period if params.friction.model == "stick_slip" else rk4_period
        a1, a2, a3, g1, g2 = params.arm.coefficients
        fr = params.friction
        wall = params.wall
        # All floats, so that the compiled kernels see one tuple type.
        self._c: Coefficients = tuple(
            float(v)
            for v in (  # type: ignore[assignment]
                a1,
                a2,
                a3,
                g1,
                g2,
                params.arm.link_lengths[0],
                params.arm.link_lengths[1],
                fr.coulomb[0],
                fr.coulomb[1],
                fr.viscous[0],
                fr.viscous[1],
                1.0 / fr.smoothing_velocity,
                wall.y,
                wall.stiffness,
                wall.damping,
            )
        )

    def set_payload(self, payload_mass: float) -> None:
        """Change the tip payload (kg) from now on: the paper's "unknown payload"."""
        self._load(replace(self.params, arm=self.params.arm.with_payload(payload_mass)))

    def set_params(self, params: PlantParams) -> None:
        """Swap the world's parameters, keeping the state."""
        check_substeps(params)
        self.substeps = params.steps_per_period
        self._load(params)

    def step(self, tau: Vec2 | Pair) -> None:
        """Advance one control period L with τ (N·m) held constant."""
        t1, t2 = pair(tau)
        if not (math.isfinite(t1) and math.isfinite(t2)):
            raise ParameterError(f"the plant was given a non-finite torque {tau!r}")
        n = self.substeps
        q1, q2 = self.q.tolist()
        w1, w2 = self.dq.tolist()
        state = np.array([*self._kernel(self._c, q1, q2, w1, w2, t1, t2, self.params.period / n, n), t1, t2])
        self.q, self.dq, self.tau = state[0:2], state[2:4], state[4:6]
        self.steps += 1

    def reset(self, q0: Vec2) -> None:
        """Back to rest at q0, at t = 0, with no torque applied."""
        self.steps = 0
        self.q, self.dq, self.tau = np.array(q0, dtype=float), np.zeros(2), np.zeros(2)

    @property
    def t(self) -> float:
        """Sim time t_k = k·L, s (counted in steps: no accumulated rounding)."""
        return self.steps * self.params.period

    def contact_force(self) -> Vec2:
        """True F_e, N, at the current state."""
        q1, q2 = self.q.tolist()
        w1, w2 = self.dq.tolist()
        y, dy = tip_state(self._c, q1, q2, w1, w2)
        return np.array([0.0, self.params.wall.normal_force(y, dy)])

    def truth(self) -> Measurement:
        """The true state now. The arrays are the plant's own: it replaces, never mutates, them."""
        return Measurement(self.t, self.q, self.dq, self.tau, self.contact_force())

    def energy(self) -> float:
        """Kinetic + gravitational + wall-spring energy of the true system, J."""
        arm = self.params.arm
        y = float(arm.forward_kinematics(self.q)[1])
        return arm.kinetic_energy(self.q, self.dq) + arm.potential_energy(self.q) + self.params.wall.potential_energy(y)


def plant_params(values: dict[str, Any]) -> PlantParams:
    """The world described by the simulator's validated parameters (imcic_ros.parameters)."""
    arm = ArmModel(
        tuple(values["arm.link_lengths"]), tuple(values["arm.link_masses"]), values["payload_mass"], values["gravity"]
    )
    friction = Friction(
        tuple(values["friction.coulomb"]),
        tuple(values["friction.viscous"]),
        values["friction.smoothing_velocity"],
        values["friction.model"],
    )
    return PlantParams(
        arm=arm,
        wall=Wall(values["wall.y"], values["wall.stiffness"], values["wall.damping"]),
        friction=friction,
        period=1.0 / values["rate_hz"],
        substeps=values["integrator.substeps"],
    )


def plant_from_parameters(values: dict[str, Any]) -> Plant:
    """The plant described by the simulator's parameters (defaults for those not given), at
    rest at the inverse kinematics (q2 > 0) of `initial_position`."""
    v = merge(SIM_NODE, defaults(SIM_NODE), values)
    params = plant_params(v)
    return Plant(params, params.arm.inverse_kinematics(np.asarray(v["initial_position"])))
