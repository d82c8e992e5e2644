"""Operational-space quantities of a task of m coordinates on an arm of n joints (Khatib, the
paper's [17] and its eq. (4)), and the null-space posture torque of a redundant arm.

For M (n, n) and the task's Jacobian J (m, n):

    Λ  = (J M⁻¹ Jᵀ)⁻¹              (m, m)  the operational inertia, the paper's M_x of (4)
    J̄  = M⁻¹ Jᵀ Λ                  (n, m)  the dynamically consistent generalised inverse
    N  = I − Jᵀ J̄ᵀ                 (n, n)  the null-space projector for torques
    τ₀ = N (−K_n (q − q_n) − B_n q̇)  (n,)   a posture torque that loads no task acceleration

J M⁻¹ N = 0, so N τ produces no task acceleration: J M⁻¹ τ₀ = 0. With n = m and J regular
Λ = J⁻ᵀ M J⁻¹ (the paper's form), J̄ = J⁻¹ and N = 0.

Near a singularity. Λ grows without bound along the direction J loses, and so would the task
force Λ u a law commands along it. Λ is therefore capped: every eigenvalue of Λ⁻¹ = J M⁻¹ Jᵀ
below 1/`inertia_limit` is raised to it, so that Λ ≤ inertia_limit (kg along a translation,
kg·m² about a rotation: for a pose task the SI units weigh a rotation by a length of 1 m).
Where the arm is well-conditioned (every eigenvalue of Λ above the limit's inverse) the
quantities are the exact ones; the cap is continuous in q, so the torque neither jumps nor
grows without bound through a singularity, and `OperationalSpace.capped` says whether it
acted, for a controller that would rather stop. Under the cap N is not exactly a projector
along the lost direction (the task cannot be held there anyway). Non-finite M or J give
non-finite results, which the controller turns into a safe zero command.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple, Protocol, cast

import numpy as np
from numpy.typing import NDArray

from imcic_ros.errors import ParameterError

__all__ = [
    "DEFAULT_INERTIA_LIMIT",
    "DynamicsModel",
    "NullspacePosture",
    "OperationalSpace",
    "compensated_torque",
    "operational_space",
    "operational_space_from_inverse",
]

Vec = NDArray[np.float64]
Mat = NDArray[np.float64]

#: The default cap on Λ, kg (kg·m²): ~60 times the paper's planar arm's largest Λ at q2 = 1 rad
#: (it reaches the cap at |q2| ≈ 0.08 rad from the stretched-out singularity); the Panda's
#: largest Λ exceeds it at 0.2 % (position) and 5 % (pose) of uniformly random configurations,
#: all near a singularity (its median largest Λ: 7 kg, position; 18 kg, pose).
DEFAULT_INERTIA_LIMIT = 1e3


class DynamicsModel(Protocol):
    """What a model object gives the task-space maths (`UrdfArm`, `PlanarArm`): arrays in
    the base frame, J (6, n) rows [linear; angular]."""

    def mass_matrix(self, q: Vec) -> Mat: ...  # (n, n)
    def jacobian(self, q: Vec) -> Mat: ...  # (6, n)
    def jacobian_dot_qdot(self, q: Vec, dq: Vec) -> Vec: ...  # (6,)
    def nonlinear_torque(self, q: Vec, dq: Vec) -> Vec: ...  # (n,)


class OperationalSpace(NamedTuple):
    """Λ, J̄ and what they are built from, at one state (`operational_space`).

    jacobian: J (m, n), the task's rows; m_inv_jt: M⁻¹Jᵀ (n, m); inertia: Λ (m, m), kg (kg·m²);
    inverse: J̄ (n, m); capped: whether Λ was capped at the inertia limit (near a singularity).
    """

    jacobian: Mat
    m_inv_jt: Mat
    inertia: Mat
    inverse: Mat
    capped: bool

    @property
    def redundant(self) -> bool:
        """n > m: the arm has a null space."""
        m, n = self.jacobian.shape
        return n > m

    def project(self, torque: Vec) -> Vec:
        """N τ = τ − Jᵀ (J̄ᵀ τ), (n,): the part of `torque` (n,) that loads no task acceleration
        (without forming N)."""
        return torque - self.jacobian.T @ (self.inverse.T @ torque)

    def projector(self) -> Mat:
        """N = I − Jᵀ J̄ᵀ, (n, n)."""
        n = self.jacobian.shape[1]
        return np.eye(n) - self.jacobian.T @ self.inverse.T


def _inverse(a: Mat) -> Mat:
    """a⁻¹ (m, m); numpy's LinAlgError for an exactly singular a. A 3 × 3 (the position task's Λ⁻¹)
    by its adjugate in floats: numpy's inv costs about ten times that arithmetic on it."""
    if a.shape != (3, 3):
        return cast(Mat, np.linalg.inv(a))
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = a.tolist()
    c00, c01, c02 = a11 * a22 - a12 * a21, a12 * a20 - a10 * a22, a10 * a21 - a11 * a20
    det = a00 * c00 + a01 * c01 + a02 * c02
    if det == 0.0:
        raise np.linalg.LinAlgError("Singular matrix")
    k = 1.0 / det
    return np.array([
        [c00 * k, (a02 * a21 - a01 * a22) * k, (a01 * a12 - a02 * a11) * k],
        [c01 * k, (a00 * a22 - a02 * a20) * k, (a02 * a10 - a00 * a12) * k],
        [c02 * k, (a01 * a20 - a00 * a21) * k, (a00 * a11 - a01 * a10) * k],
    ])


def _capped_inverse(inverse_inertia: Mat, floor: float) -> tuple[Mat, bool]:
    """(Λ, capped) of Λ⁻¹ (m, m): its inverse, with every eigenvalue of Λ⁻¹ below `floor` raised
    to it (every eigenvalue of Λ above 1/floor lowered to it)."""
    try:
        inertia = _inverse(inverse_inertia)
        # Λ is positive definite, so its trace bounds its largest eigenvalue: below the limit no
        # eigenvalue can be capped, and the common, well-conditioned case needs no eigenvalues.
        if sum(inertia.diagonal().tolist()) * floor <= 1.0:
            return inertia, False
    except np.linalg.LinAlgError:  # exactly singular
        inertia = np.full_like(inverse_inertia, np.nan)
    try:
        mu, v = np.linalg.eigh(inverse_inertia)
    except np.linalg.LinAlgError:  # non-finite entries
        return np.full_like(inverse_inertia, np.nan), True
    if float(mu[0]) >= floor:
        return inertia, False
    return (v / np.maximum(mu, floor)) @ v.T, True


def operational_space(
    mass_matrix: Mat, jacobian: Mat, inertia_limit: float = DEFAULT_INERTIA_LIMIT
) -> OperationalSpace:
    """Λ and J̄ of the task Jacobian `jacobian` J (m, n) on an arm of mass matrix M (n, n),
    Λ capped at `inertia_limit` kg (kg·m²) as the module says."""
    return _from_m_inv_jt(jacobian, cast(Mat, np.linalg.solve(mass_matrix, jacobian.T)), inertia_limit)


def operational_space_from_inverse(
    mass_inverse: Mat, jacobian: Mat, inertia_limit: float = DEFAULT_INERTIA_LIMIT
) -> OperationalSpace:
    """`operational_space` from M⁻¹ (n, n) instead of M (`UrdfArm.mass_matrix_inverse`, from
    ABA's recursion): one product M⁻¹Jᵀ instead of a solve, the same quantities to rounding."""
    return _from_m_inv_jt(jacobian, mass_inverse @ jacobian.T, inertia_limit)


def _from_m_inv_jt(jacobian: Mat, m_inv_jt: Mat, inertia_limit: float) -> OperationalSpace:
    inertia, capped = _capped_inverse(jacobian @ m_inv_jt, 1.0 / inertia_limit)  # m_inv_jt: (n, m)
    return OperationalSpace(jacobian, m_inv_jt, inertia, m_inv_jt @ inertia, capped)


def compensated_torque(space: OperationalSpace, u: Vec, jdot_qdot: Vec, nonlinear: Vec, f_ext: Vec) -> Vec:
    """τ = Jᵀ [Λ (u − J̇q̇) + F_e] + ĥ, (n,): eq. (5) for a task of any dimension (docs/scenario.md).

    u: the task acceleration to realise (m,); jdot_qdot: J̇q̇ (m,), the task's rows; nonlinear:
    ĥ = N̂(q, q̇) (n,) of the controller's model; f_ext: F_e (m,), the force the tool exerts.
    With n = m it is (5), M̂ J⁻¹ (u − J̇q̇) + N̂ + Jᵀ F_e; with n > m the null space is left to a
    posture torque (`NullspacePosture`), added to it.
    """
    return space.jacobian.T @ (space.inertia @ (u - jdot_qdot) + f_ext) + nonlinear


def _gains(value: float | Sequence[float] | Vec, n: int, name: str, unit: str, positive: bool) -> Vec:
    v = np.array(value, dtype=np.float64).reshape(-1)
    if v.shape == (1,):
        v = np.full(n, v[0])
    if v.shape != (n,) or not np.all(np.isfinite(v)) or (positive and not np.all(v >= 0.0)):
        what = "finite values >= 0" if positive else "finite values"
        got = np.ravel(value).tolist()
        raise ParameterError(f"{name} must be one or {n} {what} in {unit} (one per joint), got {got}")
    return v


@dataclass(frozen=True, eq=False)
class NullspacePosture:
    """The null-space posture of a redundant arm: `nullspace.stiffness` K_n (N·m/rad; N/m for
    a prismatic joint), `nullspace.damping` B_n (N·m·s/rad), each one value or one per joint
    (a diagonal), and `nullspace.posture` q_n (n,), rad. ParameterError names a bad value.

    *Assumed*: the paper's arm has no null space; this is the usual joint-space spring-damper,
    projected so that it never loads the task.
    """

    stiffness: Vec
    damping: Vec
    posture: Vec

    def __init__(
        self,
        posture: Sequence[float] | Vec,
        stiffness: float | Sequence[float] | Vec = 0.0,
        damping: float | Sequence[float] | Vec = 0.0,
    ) -> None:
        q = _gains(posture, np.size(posture), "nullspace.posture", "rad", positive=False)
        n = q.shape[0]
        object.__setattr__(self, "posture", q)
        object.__setattr__(self, "stiffness", _gains(stiffness, n, "nullspace.stiffness", "N*m/rad", True))
        object.__setattr__(self, "damping", _gains(damping, n, "nullspace.damping", "N*m*s/rad", True))

    def check_arm(self, dof: int) -> None:
        """ParameterError unless the posture has one value per joint of an arm of `dof` joints."""
        if self.posture.shape != (dof,):
            raise ParameterError(
                f"nullspace.posture has {self.posture.shape[0]} values and the arm {dof} joints: give one per joint"
            )

    def torque(self, space: OperationalSpace, q: Vec, dq: Vec) -> Vec:
        """τ₀ = N (−K_n (q − q_n) − B_n q̇), (n,), N·m; exactly zero when n ≤ m (no null space)."""
        if not space.redundant:
            return np.zeros(space.jacobian.shape[1])
        return space.project(-self.stiffness * (q - self.posture) - self.damping * dq)
