"""The linearised loop of the proposed law (`imc_tde`, published estimate) on one axis of a point
mass, and the range of TDE gains it is stable for, from which `ImcTde.check` takes the stable
range of M̄x (the variants' loops are in tde_estimators.py).

With a_{k−1} from velocity differences and the torque held over L, the loop is stable only for
r_min < g·M̄x/m < r_max (r_max ≈ 4/3 at L = 1 ms, r_min ≈ (Bd/Md)·L).
"""

from __future__ import annotations

import numpy as np

from imcic_ros.core.laws.tde_estimators import EDGE_STEPS, ratio_map
from imcic_ros.core.memo import memoized

__all__ = ["loop_matrix", "loop_spectral_radius", "stable_mass_ratios"]


def loop_matrix(
    ratio: float, beta: float, kappa: float, period: float, contact: float = 0.0, mass_over_md: float = 0.0
) -> np.ndarray:
    """The one-step map z_{k+1} = A z_k of this law on one axis of a point mass m.

    z = [x, ẋ, x_{k−1}, ẋ_{k−1}, v_{k−1}, F_{u,k−1}/m]; ratio = g·M̄x/m; beta = Bd/Md (1/s);
    kappa = Kd/Md (1/s²); contact = Ke/m (1/s²) of a wall at x = 0 pressed from the start
    (0: free space), whose force F_e = Ke·x is measured and fed back; mass_over_md = m/Md.
    Returns a (6, 6) matrix.
    """
    x, dx, x_prev, dx_prev, v_prev, f_prev = np.eye(6)
    L = period
    a_prev = (dx - dx_prev) / L
    v = -contact * mass_over_md * x - (a_prev + beta * dx_prev + kappa * x_prev) + v_prev
    u = v - beta * dx - kappa * x
    f = f_prev + ratio * (u - a_prev)
    acc = f - contact * x
    return np.vstack([x + dx * L + 0.5 * acc * L * L, dx + acc * L, x, dx, v, f])


def loop_spectral_radius(
    ratio: float, beta: float, kappa: float, period: float, contact: float = 0.0, mass_over_md: float = 0.0
) -> float:
    """max |eig(A)| of `loop_matrix`: < 1 is stable."""
    return float(np.max(np.abs(np.linalg.eigvals(loop_matrix(ratio, beta, kappa, period, contact, mass_over_md)))))


@memoized(maxsize=64)
def stable_mass_ratios(beta: float, kappa: float, period: float) -> tuple[float, float]:
    """(r_min, r_max): the linearised free-space loop is stable (spectral radius < 1) for
    r_min < g·M̄x/m < r_max. r_max ≈ 4/3 at L = 1 ms; r_min ≈ (Bd/Md)·L: too small an M̄x
    lets the IMC recursion (45) outrun the estimate. Found by bisection from r = 1."""
    at = ratio_map(lambda r: loop_matrix(r, beta, kappa, period))

    def stable(r: float) -> bool:
        return float(np.max(np.abs(np.linalg.eigvals(at(r))))) < 1.0

    if not stable(1.0):
        return (1.0, 1.0)

    def edge(inside: float, outside: float) -> float:
        for _ in range(EDGE_STEPS):
            mid = 0.5 * (inside + outside)
            inside, outside = (mid, outside) if stable(mid) else (inside, mid)
        return inside

    return (edge(1.0, 1e-9), edge(1.0, 4.0))
