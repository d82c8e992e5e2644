"""PB-IC: position-based impedance control, eqs. (8)–(10)."""

from __future__ import annotations

import numpy as np

from ..arm import Vec2, solve2
from ..trajectory import ReferencePoint
from .base import ArmState, ControlLaw, LawConfig, elapsed, model_based_torque
from .db_ic import impedance_acceleration

__all__ = ["PbIc", "inner_loop_acceleration"]


def inner_loop_acceleration(kp: Vec2, kv: Vec2, xr: Vec2, dxr: Vec2, ddxr: Vec2, x: Vec2, dx: Vec2) -> Vec2:
    """u_p = ẍ_r + Kv(ẋ_r − ẋ) + Kp(x_r − x), eq. (10), m/s²."""
    u: Vec2 = ddxr + kv * (dxr - dx) + kp * (xr - x)
    return u


class PbIc(ControlLaw):
    """The impedance model (8) turns F_e into a position command x_r = x_d − Z_d⁻¹ F_e (9),
    which the inner loop (10) tracks through the compensation of (5).

    The model (8) is integrated in the controller from one measurement to the next (Δt = L in
    lockstep) with ẍ_r held over the interval (exact for a constant ẍ_r):
    x_r ← x_r + ẋ_r Δt + ẍ_r Δt²/2, ẋ_r ← ẋ_r + ẍ_r Δt.
    A reset is a bumpless transfer: the model restarts at the measured velocity (ẋ_r = ẋ) and
    at the position x_r = x + δ whose inner-loop error δ makes the first command equal the
    torque applied over the last period (δ = 0 at start-up from rest). δ is what PB-IC would
    have built up itself to hold that torque, e.g. ~50 µm against the joint friction.
    """

    name = "pb_ic"
    summary = "position-based impedance control with an inner position loop, eqs. (8)-(10)"

    def __init__(self, config: LawConfig) -> None:
        super().__init__(config)
        self.xr = np.zeros(2)
        self.dxr = np.zeros(2)
        self._ddxr = np.zeros(2)  # ẍ_r of the last step, held until this one
        self._t_prev: float | None = None
        self._u_hold: Vec2 | None = None

    def reset(self, state: ArmState, tau_prev: Vec2, prev_state: ArmState | None = None) -> None:
        model = self.config.model
        # The u_p that eq. (5) maps to τ_prev: u = J M̂⁻¹(τ − N̂ − Jᵀ F_e) + J̇q̇. The offset δ
        # that produces it needs the reference, so it is placed at the first update.
        rhs = np.asarray(tau_prev, dtype=float) - model.nonlinear_torque(state.q, state.dq) - state.jac.T @ state.f_ext
        self._u_hold = state.jac @ solve2(model.mass_matrix(state.q), rhs) + state.jdot_qdot
        self.xr, self.dxr = state.x.copy(), state.dx.copy()
        self._ddxr, self._t_prev = np.zeros(2), None

    def update(self, state: ArmState, ref: ReferencePoint) -> Vec2:
        cfg = self.config
        if self._t_prev is not None:
            dt = elapsed(cfg, state.t, self._t_prev)
            self.xr = self.xr + self.dxr * dt + 0.5 * self._ddxr * dt * dt
            self.dxr = self.dxr + self._ddxr * dt
        ddxr = impedance_acceleration(cfg, ref, self.xr, self.dxr, state.f_ext)
        if self._u_hold is not None:
            # x_r = x + δ with ẋ_r = ẋ: u_p = ẍ_r(δ) + Kp δ = ẍ_r(0) + (Kp − Kd/Md) δ = u_hold.
            gain = cfg.kp - cfg.stiffness_over_mass
            delta = np.where(gain > 0.0, (self._u_hold - ddxr) / np.where(gain > 0.0, gain, 1.0), 0.0)
            self.xr = self.xr + delta
            ddxr = impedance_acceleration(cfg, ref, self.xr, self.dxr, state.f_ext)
            self._u_hold = None
        u = inner_loop_acceleration(cfg.kp, cfg.kv, self.xr, self.dxr, ddxr, state.x, state.dx)
        self._ddxr, self._t_prev = ddxr, state.t
        return model_based_torque(cfg.model, state, u)
