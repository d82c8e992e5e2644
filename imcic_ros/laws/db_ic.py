"""DB-IC: dynamics-based impedance control (Hogan), eqs. (5)–(6)."""

from __future__ import annotations

from ..arm import Vec2
from ..trajectory import ReferencePoint
from .base import ArmState, ControlLaw, LawConfig, model_based_torque

__all__ = ["DbIc", "impedance_acceleration"]


def impedance_acceleration(config: LawConfig, ref: ReferencePoint, x: Vec2, dx: Vec2, f_ext: Vec2) -> Vec2:
    """u_d = ẍ_d + Md⁻¹[Bd(ẋ_d − ẋ) + Kd(x_d − x) − F_e], eq. (6), m/s²."""
    u: Vec2 = (
        ref.ddx
        + config.damping_over_mass * (ref.dx - dx)
        + config.stiffness_over_mass * (ref.x - x)
        - config.inverse_mass * f_ext
    )
    return u


class DbIc(ControlLaw):
    """τ = M̂ J⁻¹(u_d − J̇q̇) + N̂ + Jᵀ F_e with u_d of (6): the desired impedance imposed through
    the controller's dynamic model. Exact with a perfect model; sensitive to model error (18)."""

    name = "db_ic"
    summary = "dynamics-based impedance control, eqs. (5)-(6)"

    def reset(self, state: ArmState, tau_prev: Vec2, prev_state: ArmState | None = None) -> None:
        """DB-IC is static: nothing to initialise."""

    def update(self, state: ArmState, ref: ReferencePoint) -> Vec2:
        u = impedance_acceleration(self.config, ref, state.x, state.dx, state.f_ext)
        return model_based_torque(self.config.model, state, u)
