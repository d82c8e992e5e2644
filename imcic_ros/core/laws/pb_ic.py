"""PB-IC: position-based impedance control, eqs. (8)–(10)."""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from imcic_ros.core.arm import Pair, pair, solve2
from imcic_ros.core.laws.base import (
    G_COEF,
    G_K,
    G_OWN,
    G_PERIOD,
    ArmState,
    Axes,
    ControlLaw,
    LawConfig,
    elapsed_since,
    planar_model_based_torque,
)
from imcic_ros.core.laws.db_ic import impedance_acceleration
from imcic_ros.core.paramspec import double_array
from imcic_ros.core.trajectory import ReferencePoint

__all__ = ["G_KP", "G_KV", "InnerLoopGains", "PbIc", "inner_loop_acceleration", "pb_ic_step"]

#: The gain rows of an inner loop (10) after the shared ones: Kp (1/s²), Kv (1/s) per axis.
G_KP, G_KV = G_OWN, G_OWN + 1
#: PB-IC's state rows: the model's x_r (m), ẋ_r (m/s), ẍ_r of the last step (m/s², held until
#: this one), [t of the last step] (s; NaN before the first), and [u_hold0, u_hold1, pending]:
#: the bumpless offset's target u_p (m/s²) and 1.0 until the first step has placed it.
S_XR, S_DXR, S_DDXR, S_T, S_HOLD = 0, 1, 2, 3, 4


class InnerLoopGains(NamedTuple):
    """(Kp, Kv) of an inner loop (10), per axis [x, y]: stiffness 1/s², damping 1/s."""

    kp: Pair
    kv: Pair


def inner_loop_acceleration(
    g: Any, xr: Any, dxr: Any, ddxr: Any, x: Any, dx: Any, i: int
) -> float:  # fmt: skip
    """u_p = ẍ_r + Kv(ẋ_r − ẋ) + Kp(x_r − x), eq. (10), m/s², on axis i; Kp, Kv from g's G_KP,
    G_KV rows."""
    return ddxr[i] + g[G_KV][i] * (dxr[i] - dx[i]) + g[G_KP][i] * (xr[i] - x[i])


def pb_ic_step(g: Any, s: Any, state: ArmState, ref: ReferencePoint) -> Pair:
    """τ_k of PB-IC (the kernel of `PbIc.update`), its state rows s advanced in place."""
    xr0, xr1, dxr0, dxr1 = s[S_XR][0], s[S_XR][1], s[S_DXR][0], s[S_DXR][1]
    t_prev = s[S_T][0]
    if not math.isnan(t_prev):  # the model (8) integrated over the interval, ẍ_r held
        dt = elapsed_since(g[G_PERIOD][0], state.t, t_prev)
        a = s[S_DDXR]
        xr0, xr1 = xr0 + dxr0 * dt + 0.5 * a[0] * dt * dt, xr1 + dxr1 * dt + 0.5 * a[1] * dt * dt
        dxr0, dxr1 = dxr0 + a[0] * dt, dxr1 + a[1] * dt
    fe, dxr = state.f_ext, (dxr0, dxr1)
    xr = (xr0, xr1)
    ddxr0, ddxr1 = impedance_acceleration(g, ref, xr, dxr, fe, 0), impedance_acceleration(g, ref, xr, dxr, fe, 1)
    hold = s[S_HOLD]
    if hold[2] != 0.0:
        # x_r = x + δ with ẋ_r = ẋ: u_p = ẍ_r(δ) + Kp δ = ẍ_r(0) + (Kp − Kd/Md) δ = u_hold,
        # per axis; no offset on an axis whose inner loop is not stiffer than the model.
        kp, k = g[G_KP], g[G_K]
        gain0, gain1 = kp[0] - k[0], kp[1] - k[1]
        delta0 = (hold[0] - ddxr0) / gain0 if gain0 > 0.0 else 0.0
        delta1 = (hold[1] - ddxr1) / gain1 if gain1 > 0.0 else 0.0
        xr = (xr0 + delta0, xr1 + delta1)
        ddxr0, ddxr1 = impedance_acceleration(g, ref, xr, dxr, fe, 0), impedance_acceleration(g, ref, xr, dxr, fe, 1)
        hold[2] = 0.0
    ddxr = (ddxr0, ddxr1)
    x, dx = state.x, state.dx
    u0 = inner_loop_acceleration(g, xr, dxr, ddxr, x, dx, 0)
    u1 = inner_loop_acceleration(g, xr, dxr, ddxr, x, dx, 1)
    s[S_XR][0], s[S_XR][1], s[S_DXR][0], s[S_DXR][1] = xr[0], xr[1], dxr0, dxr1
    s[S_DDXR][0], s[S_DDXR][1], s[S_T][0] = ddxr0, ddxr1, state.t
    return planar_model_based_torque(g[G_COEF], state, u0, u1)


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
        #: The kernel's state rows (S_*); `reset` starts them.
        self.state_rows: list[list[float]] = [[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [math.nan], [0.0, 0.0, 0.0]]

    @classmethod
    def gains_of(cls, config: LawConfig) -> InnerLoopGains:
        v = cls.parameter_values(config)
        return InnerLoopGains(pair(v["pb_ic.kp"]), pair(v["pb_ic.kv"]))

    @classmethod
    def gain_rows_of(cls, config: LawConfig, gains: InnerLoopGains) -> tuple[tuple[float, ...], ...]:
        return (*super().gain_rows_of(config, gains), gains.kp, gains.kv)

    def reset(self, state: ArmState, tau_prev: Axes, prev_state: ArmState | None = None) -> None:
        model = self.config.planar_model
        # The u_p that eq. (5) maps to τ_prev: u = J M̂⁻¹(τ − N̂ − Jᵀ F_e) + J̇q̇. The offset δ
        # that produces it needs the reference, so it is placed at the first update.
        q, dq, jac, fe = np.asarray(state.q), np.asarray(state.dq), np.asarray(state.jac), np.asarray(state.f_ext)
        rhs = np.asarray(tau_prev, dtype=float) - model.nonlinear_torque(q, dq) - jac.T @ fe
        u0, u1 = pair(jac @ solve2(model.mass_matrix(q), rhs) + np.asarray(state.jdot_qdot))
        self.state_rows = [list(state.x), list(state.dx), [0.0, 0.0], [math.nan], [u0, u1, 1.0]]

    def update(self, state: ArmState, ref: ReferencePoint) -> Pair:
        return pb_ic_step(self.gain_rows, self.state_rows, state, ref)
