"""The linearised loop of the proposed law (`imc_tde`, published estimate) on one axis of a point
mass, and the range of TDE gains it is stable for, from which `ImcTde.check` takes the stable
range of M̄x (the variants' loops are in tde_estimators.py).

With a_{k−1} from velocity differences and the torque held over L, the loop is stable only for
r_min < g·M̄x/m < r_max (r_max ≈ 4/3 at L = 1 ms, r_min ≈ (Bd/Md)·L). A task whose axes
differ in unit (`pose`) is checked per axis group and through their coupling
(`check_axis_groups`, core/task_space/axis_groups.py).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from imcic_ros.core.laws.tde_estimators import EDGE_STEPS, ratio_map
from imcic_ros.core.memo import memoized
from imcic_ros.core.task_space.axis_groups import TaskInertia
from imcic_ros.errors import UnstableGainError

__all__ = ["check_axis_groups", "loop_matrix", "loop_spectral_radius", "stable_mass_ratios"]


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


def check_axis_groups(inertia: TaskInertia, gains: Any, ratios: Sequence[tuple[float, float]]) -> None:
    """UnstableGainError unless the effective g·M̄ (`gains`, the law's TdeGains) is stable on a
    task of axis groups: each group's g·M̄ (kg; kg·m²) inside (r_min × the largest, r_max × the
    smallest) eigenvalue of its block of Λ along the task, and every mode's ratio, an eigenvalue
    of Λ⁻¹ g·M̄ along the task, inside the narrowest axis's (r_min, r_max) (`ratios`, one per
    axis, of the configured estimator's loop). The message names the group and the range."""
    eff = gains.effective_mbar
    what = f"tde.mbar = {list(gains.mbar)} with tde.estimator = {gains.estimator}"
    filt = f" (g = λL/(1+λL) = {gains.filter_gain:.3f}, tde.lpf_cutoff = {gains.lpf_cutoff:g} rad/s)"
    filt = filt if gains.filter_gain < 1.0 else ""
    for group in inertia.groups:
        axes = range(group.start, group.stop)
        r_lo, r_hi = max(ratios[i][0] for i in axes), min(ratios[i][1] for i in axes)
        m_lo, m_hi = group.inertia
        lo, hi = r_lo * m_hi, r_hi * m_lo
        values = [eff[i] for i in axes]
        if not (min(values) > lo and max(values) < hi):
            raise UnstableGainError(
                f"{what} cannot be stable on the {group.name} axes ({', '.join(group.axes)}): their effective "
                f"g·M̄{filt} {[round(v, 6) for v in values]} {group.unit} must lie in ({lo:.4g}, {hi:.4g}) "
                f"{group.unit}, between {r_lo:.3g} × the largest and {r_hi:.3g} × the smallest eigenvalue of the "
                f"operational inertia's {group.name} block along the task ({m_lo:.4g} … {m_hi:.4g} {group.unit}). "
                f"Give tde.mbar one value per task axis, the {group.name} ones inside that range."
            )
    r_lo, r_hi = max(r[0] for r in ratios), min(r[1] for r in ratios)
    rho_lo, rho_hi = inertia.ratios(eff)
    if not (rho_lo > r_lo and rho_hi < r_hi):
        high = rho_hi >= r_hi
        side = f"reaches {rho_hi:.3g}, above {r_hi:.3g}" if high else f"falls to {rho_lo:.3g}, below {r_lo:.3g}"
        factor = 0.95 * r_hi / rho_hi if high else 1.05 * r_lo / rho_lo
        raise UnstableGainError(
            f"{what} cannot be stable: the translational and rotational axes couple through the operational "
            f"inertia, and the ratio g·M̄/Λ of the coupled modes (the eigenvalues of Λ⁻¹ g·M̄{filt} along the "
            f"task) {side}, the edge of the stable range ({r_lo:.3g}, {r_hi:.3g}). Scale tde.mbar on every "
            f"axis by about {factor:.3g}."
        )
