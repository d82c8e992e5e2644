"""IM-IC: instantaneous-model impedance control (Valency & Zacksenhouse 2003).

*Assumed* (docs/scenario.md): the paper does not give IM-IC's equations. This project's reading:
at every step the impedance model is re-started from the measured state, so the command is
one step of (8) from (x, ẋ):
    a_r = u_d of (6),  ẋ_r = ẋ + a_r L,  x_r = x + ẋ L + a_r L²/2,
and the PB-IC inner loop (10) tracks (x_r, ẋ_r, a_r) through the compensation (5), with gains
of its own (`im_ic.kp`, `im_ic.kv`). The inner loop then only adds Kv a_r L + Kp (ẋ L + a_r L²/2)
to u_d, which is why IM-IC behaves almost like DB-IC (Table 1: 55.97 mm against 56.04 mm).
Note the term Kp L ẋ: positive velocity feedback, so IM-IC is unstable once Kp L exceeds
about Bd/Md; PB-IC's large Kp cannot be reused here.
"""

from __future__ import annotations

from typing import Any

from imcic_ros.core.laws.base import G_PERIOD, ArmState, Axes, LawConfig, axes
from imcic_ros.core.laws.db_ic import impedance_acceleration
from imcic_ros.core.laws.model_based import ModelBasedLaw
from imcic_ros.core.laws.pb_ic import InnerLoopGains, inner_loop_acceleration
from imcic_ros.core.paramspec import double_array
from imcic_ros.core.trajectory import ReferencePoint

__all__ = ["ImIc", "im_ic_acceleration"]


def im_ic_acceleration(g: Any, state: ArmState, ref: ReferencePoint, u: Any) -> None:
    """u_k of IM-IC into u (one float per task axis; the kernel of `ImIc.acceleration`): one step
    of (8) from the measured state, tracked by the inner loop (10); gain rows as PB-IC's (G_KP,
    G_KV)."""
    L = g[G_PERIOD][0]
    x, dx, fe = state.x, state.dx, state.f_ext
    for i in range(len(x)):
        a = impedance_acceleration(g, ref, x, dx, fe, i)
        dxr = dx[i] + a * L
        xr = x[i] + dx[i] * L + 0.5 * a * L * L
        u[i] = inner_loop_acceleration(g, i, xr, dxr, a, x[i], dx[i])


class ImIc(ModelBasedLaw):
    """PB-IC whose impedance model restarts from the measured state at every step."""

    name = "im_ic"
    summary = "instantaneous-model impedance control (assumed reading of Valency & Zacksenhouse)"
    title = "IM-IC"
    color = "tab:orange"
    per_axis = frozenset({"im_ic.kp", "im_ic.kv"})
    parameters = (
        double_array(
            "im_ic.kp",
            (30000.0, 30000.0),
            "1/s^2",
            "IM-IC inner-loop stiffness Kp of (10), tuned (imcic tune)",
            0.0,
            1e8,
            True,
        ),
        double_array(
            "im_ic.kv",
            (1000.0, 1000.0),
            "1/s",
            "IM-IC inner-loop damping Kv of (10), tuned (imcic tune)",
            0.0,
            1e5,
            True,
        ),
    )
    gains: InnerLoopGains

    @classmethod
    def gains_of(cls, config: LawConfig) -> InnerLoopGains:
        v = cls.parameter_values(config)
        return InnerLoopGains(axes(v["im_ic.kp"]), axes(v["im_ic.kv"]))

    @classmethod
    def gain_rows_of(cls, config: LawConfig, gains: InnerLoopGains) -> tuple[tuple[float, ...], ...]:
        return (*super().gain_rows_of(config, gains), gains.kp, gains.kv)

    def reset(self, state: ArmState, tau_prev: Axes, prev_state: ArmState | None = None) -> None:
        """The model is re-started from the measurement at every step: nothing to keep."""

    def acceleration(self, state: ArmState, ref: ReferencePoint, u: list[float]) -> None:
        im_ic_acceleration(self.gain_rows, state, ref, u)
