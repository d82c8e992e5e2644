"""PB-IC: position-based impedance control, eqs. (8)–(10)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from imcic_ros.core.arm import Pair, pair, solve2
from imcic_ros.core.laws.base import ArmState, Axes, ControlLaw, LawConfig, elapsed, model_based_torque
from imcic_ros.core.laws.db_ic import impedance_acceleration
from imcic_ros.core.paramspec import double_array
from imcic_ros.core.trajectory import ReferencePoint

__all__ = ["InnerLoopGains", "PbIc", "inner_loop_acceleration"]


class InnerLoopGains(NamedTuple):
    """(Kp, Kv) of an inner loop (10), per axis [x, y]: stiffness 1/s², damping 1/s."""

    kp: Pair
    kv: Pair


def inner_loop_acceleration(
    gains: InnerLoopGains,
    xr: Sequence[float],
    dxr: Sequence[float],
    ddxr: Sequence[float],
    x: Sequence[float],
    dx: Sequence[float],
) -> Pair:
    """u_p = ẍ_r + Kv(ẋ_r − ẋ) + Kp(x_r − x), eq. (10), m/s², per axis; gains = (Kp, Kv)."""
    kp, kv = gains
    return (
        ddxr[0] + kv[0] * (dxr[0] - dx[0]) + kp[0] * (xr[0] - x[0]),
        ddxr[1] + kv[1] * (dxr[1] - dx[1]) + kp[1] * (xr[1] - x[1]),
    )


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

    task_axes = 2
    name = "pb_ic"
    summary = "position-based impedance control with an inner position loop, eqs. (8)-(10)"
    title = "PB-IC"
    color = "tab:blue"
    parameters = (
        double_array(
            "pb_ic.kp",
            (4900.0, 4900.0),
            "1/s^2",
            "PB-IC inner-loop stiffness Kp of (10), tuned (imcic tune --profile realistic: stable with a period "
            "of delay; the paper profile's 360000 under ideal sensors)",
            0.0,
            1e8,
            True,
        ),
        double_array(
            "pb_ic.kv",
            (98.0, 98.0),
            "1/s",
            "PB-IC inner-loop damping Kv of (10), tuned (imcic tune --profile realistic; the paper profile's 1800)",
            0.0,
            1e5,
            True,
        ),
    )
    gains: InnerLoopGains

    def __init__(self, config: LawConfig) -> None:
        super().__init__(config)
        self.xr: Axes = (0.0, 0.0)
        self.dxr: Axes = (0.0, 0.0)
        self._ddxr: Pair = (0.0, 0.0)  # ẍ_r of the last step, held until this one
        self._t_prev: float | None = None
        self._u_hold: Pair | None = None

    @classmethod
    def gains_of(cls, config: LawConfig) -> InnerLoopGains:
        v = cls.parameter_values(config)
        return InnerLoopGains(pair(v["pb_ic.kp"]), pair(v["pb_ic.kv"]))

    def reset(self, state: ArmState, tau_prev: Axes, prev_state: ArmState | None = None) -> None:
        model = self.config.planar_model
        # The u_p that eq. (5) maps to τ_prev: u = J M̂⁻¹(τ − N̂ − Jᵀ F_e) + J̇q̇. The offset δ
        # that produces it needs the reference, so it is placed at the first update.
        q, dq, jac, fe = np.asarray(state.q), np.asarray(state.dq), np.asarray(state.jac), np.asarray(state.f_ext)
        rhs = np.asarray(tau_prev, dtype=float) - model.nonlinear_torque(q, dq) - jac.T @ fe
        self._u_hold = pair(jac @ solve2(model.mass_matrix(q), rhs) + np.asarray(state.jdot_qdot))
        self.xr, self.dxr = state.x, state.dx
        self._ddxr, self._t_prev = (0.0, 0.0), None

    def update(self, state: ArmState, ref: ReferencePoint) -> Pair:
        cfg = self.config
        xd, dxd, ddxd = ref
        x, dx, fe = state.x, state.dx, state.f_ext
        xr, dxr = self.xr, self.dxr
        if self._t_prev is not None:
            dt = elapsed(cfg, state.t, self._t_prev)
            a = self._ddxr
            xr = (xr[0] + dxr[0] * dt + 0.5 * a[0] * dt * dt, xr[1] + dxr[1] * dt + 0.5 * a[1] * dt * dt)
            dxr = (dxr[0] + a[0] * dt, dxr[1] + a[1] * dt)
        ddxr = impedance_acceleration(cfg, xd, dxd, ddxd, xr, dxr, fe)
        if self._u_hold is not None:
            # x_r = x + δ with ẋ_r = ẋ: u_p = ẍ_r(δ) + Kp δ = ẍ_r(0) + (Kp − Kd/Md) δ = u_hold,
            # per axis; no offset on an axis whose inner loop is not stiffer than the model.
            kp, k = self.gains.kp, cfg.stiffness_over_mass
            gain = (kp[0] - k[0], kp[1] - k[1])
            u_hold = self._u_hold
            delta = [(u_hold[i] - ddxr[i]) / gain[i] if gain[i] > 0.0 else 0.0 for i in (0, 1)]
            xr = (xr[0] + delta[0], xr[1] + delta[1])
            ddxr = impedance_acceleration(cfg, xd, dxd, ddxd, xr, dxr, fe)
            self._u_hold = None
        u = inner_loop_acceleration(self.gains, xr, dxr, ddxr, x, dx)
        self.xr, self.dxr, self._ddxr, self._t_prev = xr, dxr, ddxr, state.t
        return model_based_torque(cfg.planar_model, state, u)
