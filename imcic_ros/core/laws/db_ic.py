"""DB-IC: dynamics-based impedance control (Hogan), eqs. (5)–(6)."""

from __future__ import annotations

from collections.abc import Sequence

from imcic_ros.core.arm import Pair
from imcic_ros.core.laws.base import ArmState, Axes, ControlLaw, LawConfig, model_based_torque
from imcic_ros.core.trajectory import ReferencePoint

__all__ = ["DbIc", "impedance_acceleration"]


def impedance_acceleration(
    config: LawConfig,
    xd: Sequence[float],
    dxd: Sequence[float],
    ddxd: Sequence[float],
    x: Sequence[float],
    dx: Sequence[float],
    f_ext: Sequence[float],
) -> Pair:
    """u_d = ẍ_d + Md⁻¹[Bd(ẋ_d − ẋ) + Kd(x_d − x) − F_e], eq. (6), m/s², per axis."""
    b, k, im = config.damping_over_mass, config.stiffness_over_mass, config.inverse_mass
    return (
        ddxd[0] + b[0] * (dxd[0] - dx[0]) + k[0] * (xd[0] - x[0]) - im[0] * f_ext[0],
        ddxd[1] + b[1] * (dxd[1] - dx[1]) + k[1] * (xd[1] - x[1]) - im[1] * f_ext[1],
    )


class DbIc(ControlLaw):
    """τ = M̂ J⁻¹(u_d − J̇q̇) + N̂ + Jᵀ F_e with u_d of (6): the desired impedance imposed through
    the controller's dynamic model. Exact with a perfect model; sensitive to model error (18)."""

    task_axes = 2
    name = "db_ic"
    summary = "dynamics-based impedance control, eqs. (5)-(6)"
    title = "DB-IC"
    color = "tab:red"
    parameters = ()  # no gains of its own: the impedance and the model are all it uses

    def reset(self, state: ArmState, tau_prev: Axes, prev_state: ArmState | None = None) -> None:
        """DB-IC is static: nothing to initialise."""

    def update(self, state: ArmState, ref: ReferencePoint) -> Pair:
        u = impedance_acceleration(self.config, ref.x, ref.dx, ref.ddx, state.x, state.dx, state.f_ext)
        return model_based_torque(self.config.planar_model, state, u)
