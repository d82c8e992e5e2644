"""DB-IC: dynamics-based impedance control (Hogan), eqs. (5)–(6)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from imcic_ros.core.laws.base import G_B, G_IM, G_K, ArmState, Axes
from imcic_ros.core.laws.model_based import ModelBasedLaw
from imcic_ros.core.trajectory import ReferencePoint

__all__ = ["DbIc", "db_ic_acceleration", "impedance_acceleration"]


def impedance_acceleration(
    g: Any, ref: ReferencePoint, x: Sequence[float], dx: Sequence[float], f_ext: Sequence[float], i: int
) -> float:
    """u_d = ẍ_d + Md⁻¹[Bd(ẋ_d − ẋ) + Kd(x_d − x) − F_e], eq. (6), m/s², on task axis i, for the
    tool at x (m), ẋ (m/s) and the force F_e (N); Md⁻¹Bd, Md⁻¹Kd, Md⁻¹ from the gain rows g."""
    return ref.ddx[i] + g[G_B][i] * (ref.dx[i] - dx[i]) + g[G_K][i] * (ref.x[i] - x[i]) - g[G_IM][i] * f_ext[i]


def db_ic_acceleration(g: Any, state: ArmState, ref: ReferencePoint, u: Any) -> None:
    """u_k of DB-IC into u (one float per task axis): u_d of (6) on every axis (the kernel of
    `DbIc.acceleration`)."""
    x, dx, f = state.x, state.dx, state.f_ext
    for i in range(len(x)):
        u[i] = impedance_acceleration(g, ref, x, dx, f, i)


class DbIc(ModelBasedLaw):
    """τ = M̂ J⁻¹(u_d − J̇q̇) + N̂ + Jᵀ F_e with u_d of (6): the desired impedance imposed through
    the controller's dynamic model (in n-D: τ = Jᵀ[Λ̂(u_d − J̇q̇) + F_e] + ĥ). Exact with a perfect
    model; sensitive to model error (18)."""

    name = "db_ic"
    summary = "dynamics-based impedance control, eqs. (5)-(6)"
    title = "DB-IC"
    color = "tab:red"
    parameters = ()  # no gains of its own: the impedance and the model are all it uses

    def reset(self, state: ArmState, tau_prev: Axes, prev_state: ArmState | None = None) -> None:
        """DB-IC is static: nothing to initialise."""

    def acceleration(self, state: ArmState, ref: ReferencePoint, u: list[float]) -> None:
        db_ic_acceleration(self.gain_rows, state, ref, u)
