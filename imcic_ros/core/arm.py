"""The planar two-link arm: kinematics and rigid-body dynamics.

Both the simulator (the plant's truth) and the controllers (their own, possibly wrong, model)
use this one file; they differ only in the `ArmModel` they are given.

Conventions: joint angles q (rad) measured from the base x axis (q1) and from link 1 (q2);
tip position x = [x, y] (m) in the base frame; links are uniform rods (*assumed*, docs/scenario.md):
centre of mass at mid-link, inertia m·l²/12 about it; an optional point payload at the tip.
Gravity, when not zero, acts along −y (the arm is then in a vertical plane).

Equation of motion (the paper's eq. (3) without F_e):
    M(q) q̈ + c(q, q̇) + g(q) = τ − Jᵀ F_e
with M = [[a1 + a2 + 2 a3 cos q2, a2 + a3 cos q2], [a2 + a3 cos q2, a2]] and
c = a3 sin q2 · [−q̇2 (2 q̇1 + q̇2), q̇1²].
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from imcic_ros.errors import ParameterError, WorkspaceError

__all__ = [
    "ArmModel",
    "Mat2",
    "Pair",
    "PairMat",
    "Vec2",
    "pair",
    "planar_inverse_dynamics",
    "planar_task_kinematics",
    "solve2",
]

Vec2 = NDArray[np.float64]  # shape (2,)
Mat2 = NDArray[np.float64]  # shape (2, 2)

#: Two floats, one per task axis [x, y] or joint: the form of the per-step maths. A numpy
#: operation on a 2-vector costs ~1 µs on these machines, a float operation ~0.02 µs, and the
#: controller runs at 1 kHz: arrays are for recorded samples, pairs for one step.
Pair = tuple[float, float]
#: A 2×2 matrix as rows ((a00, a01), (a10, a11)).
PairMat = tuple[Pair, Pair]


def pair(v: Vec2 | Sequence[float]) -> Pair:
    """The two floats of a 2-vector (array, list or tuple)."""
    a, b = v.tolist() if isinstance(v, np.ndarray) else v
    return (float(a), float(b))


def solve2(a: Mat2, b: Vec2) -> Vec2:
    """x with a x = b for a (2, 2) matrix, in closed form (np.linalg.solve costs ~30 µs here,
    a 1 kHz loop calls this several times per step). Raises ZeroDivisionError-free: a singular
    `a` gives non-finite values, which the controller turns into a safe zero command."""
    a00, a01, a10, a11 = float(a[0, 0]), float(a[0, 1]), float(a[1, 0]), float(a[1, 1])
    det = a00 * a11 - a01 * a10
    if det == 0.0:
        return np.array([math.nan, math.nan])
    b0, b1 = float(b[0]), float(b[1])
    return np.array([(a11 * b0 - a01 * b1) / det, (a00 * b1 - a10 * b0) / det])


# ---- the per-step kernels ------------------------------------------------------------------
# Plain functions of floats and sequences, math.* only: the Python laws call them with floats and
# tuples, and the compiled runner (sim_node/compiled.py) compiles these same functions with numba.


def planar_task_kinematics(
    l1: float, l2: float, q1: float, q2: float, w1: float, w2: float
) -> tuple[Pair, Pair, PairMat, Pair]:
    """(x, ẋ = J q̇, J, J̇q̇) of the planar arm with links l1, l2 (m) at q (rad), q̇ (rad/s)."""
    q12, w12 = q1 + q2, w1 + w2
    c1, s1, c12, s12 = math.cos(q1), math.sin(q1), math.cos(q12), math.sin(q12)
    return (
        (l1 * c1 + l2 * c12, l1 * s1 + l2 * s12),
        (-l1 * s1 * w1 - l2 * s12 * w12, l1 * c1 * w1 + l2 * c12 * w12),
        ((-l1 * s1 - l2 * s12, -l2 * s12), (l1 * c1 + l2 * c12, l2 * c12)),
        (-l1 * c1 * w1 * w1 - l2 * c12 * w12 * w12, -l1 * s1 * w1 * w1 - l2 * s12 * w12 * w12),
    )


def planar_inverse_dynamics(
    coef: Sequence[float], q1: float, q2: float, w1: float, w2: float, u1: float, u2: float
) -> tuple[float, float]:
    """τ = M(q) q̈ + c(q, q̇) + g(q), N·m, of the planar arm with `ArmModel.coefficients` coef
    (a1, a2, a3, g1, g2), for q, q̇, q̈ = u per joint."""
    a1, a2, a3, g1, g2 = coef[0], coef[1], coef[2], coef[3], coef[4]
    c2, h = math.cos(q2), a3 * math.sin(q2)
    m12 = a2 + a3 * c2
    gc12 = g2 * math.cos(q1 + q2)
    return (
        (a1 + a2 + 2.0 * a3 * c2) * u1 + m12 * u2 - h * w2 * (2.0 * w1 + w2) + g1 * math.cos(q1) + gc12,
        m12 * u1 + a2 * u2 + h * w1 * w1 + gc12,
    )


@dataclass(frozen=True)
class ArmModel:
    """Geometry and inertia of the two-link arm.

    link_lengths: [l1, l2] in m; link_masses: [m1, m2] in kg; payload_mass: point mass at the
    tip in kg; gravity: m/s² along −y (0 for the paper's horizontal arm, *assumed*).
    """

    link_lengths: tuple[float, float] = (0.35, 0.294)
    link_masses: tuple[float, float] = (11.17, 6.82)
    payload_mass: float = 0.0
    gravity: float = 0.0
    # Inertial coefficients a1, a2, a3 and gravity coefficients g1, g2, derived once.
    _coef: tuple[float, float, float, float, float] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        l1, l2 = (float(v) for v in self.link_lengths)
        m1, m2 = (float(v) for v in self.link_masses)
        mp = float(self.payload_mass)
        values = {"link_lengths": (l1, l2), "link_masses": (m1, m2)}
        for name, pair in values.items():
            if not all(math.isfinite(v) and v > 0.0 for v in pair):
                raise ParameterError(f"{name} must be two finite values > 0, got {list(pair)}")
        if not (math.isfinite(mp) and mp >= 0.0):
            raise ParameterError(f"payload_mass must be finite and >= 0 kg, got {mp}")
        if not math.isfinite(self.gravity):
            raise ParameterError(f"gravity must be finite, got {self.gravity}")
        object.__setattr__(self, "link_lengths", (l1, l2))
        object.__setattr__(self, "link_masses", (m1, m2))
        object.__setattr__(self, "payload_mass", mp)
        object.__setattr__(self, "gravity", float(self.gravity))
        lc1, lc2 = l1 / 2.0, l2 / 2.0
        i1, i2 = m1 * l1 * l1 / 12.0, m2 * l2 * l2 / 12.0
        a1 = i1 + m1 * lc1 * lc1 + (m2 + mp) * l1 * l1
        a2 = i2 + m2 * lc2 * lc2 + mp * l2 * l2
        a3 = (m2 * lc2 + mp * l2) * l1
        g1 = (m1 * lc1 + (m2 + mp) * l1) * self.gravity
        g2 = (m2 * lc2 + mp * l2) * self.gravity
        object.__setattr__(self, "_coef", (a1, a2, a3, g1, g2))

    def with_payload(self, payload_mass: float) -> ArmModel:
        """The same arm carrying `payload_mass` kg at the tip."""
        return ArmModel(self.link_lengths, self.link_masses, payload_mass, self.gravity)

    @property
    def coefficients(self) -> tuple[float, float, float, float, float]:
        """(a1, a2, a3, g1, g2): the inertial (kg·m²) and gravity (N·m) coefficients."""
        return self._coef

    # ---- kinematics -------------------------------------------------------------------
    def forward_kinematics(self, q: Vec2) -> Vec2:
        """Tip position x(q), m."""
        l1, l2 = self.link_lengths
        q1, q12 = q[0], q[0] + q[1]
        return np.array([l1 * math.cos(q1) + l2 * math.cos(q12), l1 * math.sin(q1) + l2 * math.sin(q12)])

    def jacobian(self, q: Vec2) -> Mat2:
        """J(q) = ∂x/∂q, shape (2, 2)."""
        l1, l2 = self.link_lengths
        s1, c1 = math.sin(q[0]), math.cos(q[0])
        s12, c12 = math.sin(q[0] + q[1]), math.cos(q[0] + q[1])
        return np.array([[-l1 * s1 - l2 * s12, -l2 * s12], [l1 * c1 + l2 * c12, l2 * c12]])

    def jacobian_dot_qdot(self, q: Vec2, dq: Vec2) -> Vec2:
        """J̇(q, q̇) q̇, m/s², the velocity-product part of ẍ = J q̈ + J̇ q̇."""
        l1, l2 = self.link_lengths
        w1, w12 = dq[0], dq[0] + dq[1]
        q1, q12 = q[0], q[0] + q[1]
        return np.array(
            [
                -l1 * math.cos(q1) * w1 * w1 - l2 * math.cos(q12) * w12 * w12,
                -l1 * math.sin(q1) * w1 * w1 - l2 * math.sin(q12) * w12 * w12,
            ]
        )

    def task_kinematics(self, q: Vec2 | Pair, dq: Vec2 | Pair) -> tuple[Pair, Pair, PairMat, Pair]:
        """(x, ẋ = J q̇, J, J̇q̇) in one pass, as floats: what a controller needs at every step."""
        l1, l2 = self.link_lengths
        q1, q2 = pair(q)
        w1, w2 = pair(dq)
        return planar_task_kinematics(l1, l2, q1, q2, w1, w2)

    def tip_states(
        self, q: NDArray[np.float64], dq: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """x and ẋ = J q̇, each (N, 2), for N joint states q, q̇ (N, 2) at once (recorded runs)."""
        l1, l2 = self.link_lengths
        q12, w12 = q[:, 0] + q[:, 1], dq[:, 0] + dq[:, 1]
        c1, s1, c12, s12 = np.cos(q[:, 0]), np.sin(q[:, 0]), np.cos(q12), np.sin(q12)
        x = np.column_stack([l1 * c1 + l2 * c12, l1 * s1 + l2 * s12])
        dx = np.column_stack([-l1 * s1 * dq[:, 0] - l2 * s12 * w12, l1 * c1 * dq[:, 0] + l2 * c12 * w12])
        return x, dx

    def inverse_kinematics(self, x: Vec2, elbow_positive: bool = True) -> Vec2:
        """Joint angles that put the tip at x; q2 > 0 when `elbow_positive`.

        Raises WorkspaceError when x lies outside the annulus |l1 − l2| < |x| < l1 + l2.
        """
        l1, l2 = self.link_lengths
        px, py = float(x[0]), float(x[1])
        r2 = px * px + py * py
        c2 = (r2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
        if not (-1.0 < c2 < 1.0):
            raise WorkspaceError(
                f"point ({px:.4f}, {py:.4f}) m is out of reach: its distance {math.sqrt(r2):.4f} m "
                f"from the base must lie strictly between {abs(l1 - l2):.4f} and {l1 + l2:.4f} m"
            )
        s2 = math.sqrt(1.0 - c2 * c2) * (1.0 if elbow_positive else -1.0)
        q2 = math.atan2(s2, c2)
        q1 = math.atan2(py, px) - math.atan2(l2 * s2, l1 + l2 * c2)
        return np.array([q1, q2])

    # ---- dynamics ---------------------------------------------------------------------
    def mass_matrix(self, q: Vec2) -> Mat2:
        """M(q), kg·m², symmetric positive definite, shape (2, 2)."""
        a1, a2, a3, _, _ = self._coef
        c2 = math.cos(q[1])
        m12 = a2 + a3 * c2
        return np.array([[a1 + a2 + 2.0 * a3 * c2, m12], [m12, a2]])

    def coriolis(self, q: Vec2, dq: Vec2) -> Vec2:
        """Centrifugal and Coriolis torques c(q, q̇) = C(q, q̇) q̇, N·m."""
        h = self._coef[2] * math.sin(q[1])
        return np.array([-h * dq[1] * (2.0 * dq[0] + dq[1]), h * dq[0] * dq[0]])

    def gravity_torque(self, q: Vec2) -> Vec2:
        """g(q), N·m (zero for a horizontal arm)."""
        _, _, _, g1, g2 = self._coef
        c12 = math.cos(q[0] + q[1])
        return np.array([g1 * math.cos(q[0]) + g2 * c12, g2 * c12])

    def nonlinear_torque(self, q: Vec2, dq: Vec2) -> Vec2:
        """N(q, q̇) = c(q, q̇) + g(q), N·m: the paper's N_θ without friction."""
        return self.coriolis(q, dq) + self.gravity_torque(q)

    def inverse_dynamics(self, q: Vec2, dq: Vec2, qdd: Vec2) -> Vec2:
        """τ = M(q) q̈ + c(q, q̇) + g(q), N·m, in one pass (a controller calls it every step)."""
        q1, q2 = (float(v) for v in q)
        w1, w2 = (float(v) for v in dq)
        u1, u2 = (float(v) for v in qdd)
        return np.array(self.inverse_dynamics_floats(q1, q2, w1, w2, u1, u2))

    def inverse_dynamics_floats(
        self, q1: float, q2: float, w1: float, w2: float, u1: float, u2: float
    ) -> tuple[float, float]:
        """`inverse_dynamics` on plain floats (q, q̇, q̈ per joint): the per-step form."""
        return planar_inverse_dynamics(self._coef, q1, q2, w1, w2, u1, u2)

    def operational_inertia(self, q: Vec2) -> Mat2:
        """M_x = J⁻ᵀ M J⁻¹ (below eq. (4)), kg, shape (2, 2)."""
        j_inv = np.linalg.inv(self.jacobian(q))
        return j_inv.T @ self.mass_matrix(q) @ j_inv

    def kinetic_energy(self, q: Vec2, dq: Vec2) -> float:
        """½ q̇ᵀ M q̇, J."""
        return 0.5 * float(dq @ self.mass_matrix(q) @ dq)

    def potential_energy(self, q: Vec2) -> float:
        """Gravitational potential energy, J, zero at y = 0 for every mass."""
        l1, l2 = self.link_lengths
        m1, m2 = self.link_masses
        y1 = l1 * math.sin(q[0])
        y2 = y1 + l2 * math.sin(q[0] + q[1])
        y_c2 = y1 + 0.5 * l2 * math.sin(q[0] + q[1])
        return self.gravity * (m1 * 0.5 * y1 + m2 * y_c2 + self.payload_mass * y2)
