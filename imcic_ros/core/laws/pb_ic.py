"""PB-IC: position-based impedance control, eqs. (8)–(10)."""

from __future__ import annotations

import math
from typing import Any, NamedTuple

from imcic_ros.core.laws.base import G_K, G_OWN, G_PERIOD, ArmState, Axes, LawConfig, axes, elapsed_since
from imcic_ros.core.laws.db_ic import impedance_acceleration
from imcic_ros.core.laws.model_based import ModelBasedLaw, applied_acceleration
from imcic_ros.core.paramspec import double_array
from imcic_ros.core.trajectory import ReferencePoint

__all__ = ["G_KP", "G_KV", "InnerLoopGains", "PbIc", "inner_loop_acceleration", "pb_ic_acceleration"]

#: The gain rows of an inner loop (10) after the shared ones: Kp (1/s²), Kv (1/s) per axis.
G_KP, G_KV = G_OWN, G_OWN + 1
#: PB-IC's state rows, each one float per task axis (m): the model's x_r (m), ẋ_r (m/s), ẍ_r of
#: the last step (m/s², held until this one), [t of the last step] (s; NaN before the first),
#: and [u_hold per axis, pending]: the bumpless offset's target u_p (m/s²) and 1.0 until the
#: first step has placed it.
S_XR, S_DXR, S_DDXR, S_T, S_HOLD = 0, 1, 2, 3, 4


class InnerLoopGains(NamedTuple):
    """(Kp, Kv) of an inner loop (10), one per task axis: stiffness 1/s², damping 1/s."""

    kp: Axes
    kv: Axes


def inner_loop_acceleration(g: Any, i: int, xr: float, dxr: float, ddxr: float, x: float, dx: float) -> float:
    """u_p = ẍ_r + Kv(ẋ_r − ẋ) + Kp(x_r − x), eq. (10), m/s², on task axis i, for the reference
    (x_r, ẋ_r, ẍ_r) and the tool at (x, ẋ) on that axis; Kp, Kv from g's G_KP, G_KV rows."""
    return ddxr + g[G_KV][i] * (dxr - dx) + g[G_KP][i] * (xr - x)


def pb_ic_acceleration(g: Any, s: Any, state: ArmState, ref: ReferencePoint, u: Any) -> None:
    """u_k of PB-IC into u (one float per task axis): the kernel of `PbIc.acceleration`, its state
    rows s advanced in place."""
    xr, dxr, ddxr, hold = s[S_XR], s[S_DXR], s[S_DDXR], s[S_HOLD]
    x, dx, fe = state.x, state.dx, state.f_ext
    m = len(x)
    t_prev = s[S_T][0]
    if not math.isnan(t_prev):  # the model (8) integrated over the interval, ẍ_r held
        dt = elapsed_since(g[G_PERIOD][0], state.t, t_prev)
        for i in range(m):
            xr[i] = xr[i] + dxr[i] * dt + 0.5 * ddxr[i] * dt * dt
            dxr[i] = dxr[i] + ddxr[i] * dt
    pending = hold[m] != 0.0
    for i in range(m):
        a = impedance_acceleration(g, ref, xr, dxr, fe, i)
        if pending:
            # x_r = x + δ with ẋ_r = ẋ: u_p = ẍ_r(δ) + Kp δ = ẍ_r(0) + (Kp − Kd/Md) δ = u_hold,
            # per axis; no offset on an axis whose inner loop is not stiffer than the model.
            gain = g[G_KP][i] - g[G_K][i]
            xr[i] = xr[i] + ((hold[i] - a) / gain if gain > 0.0 else 0.0)
            a = impedance_acceleration(g, ref, xr, dxr, fe, i)
        ddxr[i] = a
        u[i] = inner_loop_acceleration(g, i, xr[i], dxr[i], a, x[i], dx[i])
    hold[m] = 0.0
    s[S_T][0] = state.t


class PbIc(ModelBasedLaw):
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
    title = "PB-IC"
    color = "tab:blue"
    per_axis = frozenset({"pb_ic.kp", "pb_ic.kv"})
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
        m = config.impedance.axes
        #: The kernel's state rows (S_*); `reset` starts them.
        self.state_rows: list[list[float]] = [[0.0] * m, [0.0] * m, [0.0] * m, [math.nan], [0.0] * (m + 1)]

    @classmethod
    def gains_of(cls, config: LawConfig) -> InnerLoopGains:
        v = cls.parameter_values(config)
        return InnerLoopGains(axes(v["pb_ic.kp"]), axes(v["pb_ic.kv"]))

    @classmethod
    def gain_rows_of(cls, config: LawConfig, gains: InnerLoopGains) -> tuple[tuple[float, ...], ...]:
        return (*super().gain_rows_of(config, gains), gains.kp, gains.kv)

    def reset(self, state: ArmState, tau_prev: Axes, prev_state: ArmState | None = None) -> None:
        # The u_p that eq. (5) maps to τ_prev (`applied_acceleration`). The offset δ that
        # produces it needs the reference, so it is placed at the first update.
        u_hold = applied_acceleration(self.config, state, tau_prev)
        m = len(state.x)
        self.state_rows = [list(state.x), list(state.dx), [0.0] * m, [math.nan], [*u_hold, 1.0]]

    def acceleration(self, state: ArmState, ref: ReferencePoint, u: list[float]) -> None:
        pb_ic_acceleration(self.gain_rows, self.state_rows, state, ref, u)
