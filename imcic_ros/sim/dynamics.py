"""The plant's equations of motion and its two integrators, in plain floats compiled with numba:
an in-process run of the 20 s task must take well under a second, and the right-hand side
runs several times per millisecond. The same functions run uncompiled through `.py_func`, and
the tests cross-check them against `ArmModel.mass_matrix` / `coriolis`, `Friction.torque` and
`Wall.normal_force`. See `imcic_ros/sim/plant.py` for the friction models and the choice of step.
"""

from __future__ import annotations

import math

from numba import njit

__all__ = ["Coefficients", "joint_acceleration", "mode_acceleration", "rk4_period", "stick_slip_period", "tip_state"]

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
def mode_acceleration(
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
    k1a, k1b = mode_acceleration(c, s1, s2, q1, q2, w1, w2, t1, t2)
    v2a, v2b = w1 + hh * k1a, w2 + hh * k1b
    k2a, k2b = mode_acceleration(c, s1, s2, q1 + hh * w1, q2 + hh * w2, v2a, v2b, t1, t2)
    v3a, v3b = w1 + hh * k2a, w2 + hh * k2b
    k3a, k3b = mode_acceleration(c, s1, s2, q1 + hh * v2a, q2 + hh * v2b, v3a, v3b, t1, t2)
    v4a, v4b = w1 + h * k3a, w2 + h * k3b
    k4a, k4b = mode_acceleration(c, s1, s2, q1 + h * v3a, q2 + h * v3b, v4a, v4b, t1, t2)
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
