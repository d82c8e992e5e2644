"""The proposed law: IMC structure + time-delay estimation, eqs. (27), (33), (41)–(43), (45).

Per step k, with a_{k−1} = (ẋ_k − ẋ_{k−1})/L the acceleration measured over the last period
(the period over which F_{u,k−1} acted; over the real interval if states were skipped):
    v_k   = Md⁻¹(Md ẍ_d + Bd ẋ_d + Kd x_d − F_e)_k − Md⁻¹(Md a_{k−1} + Bd ẋ_{k−1} + Kd x_{k−1}) + v_{k−1}   (45)
    u_k   = v_k − Md⁻¹(Bd ẋ_k + Kd x_k)                                                            (27)
    F_u,k = F_u,k−1 + g M̄x (u_k − a_{k−1}),  g = λL/(1 + λL), g = 1 without the filter        (33), (43)
    τ_k   = Jᵀ F_u,k
(45) is (28) + (36) with the internal model x_m eliminated: the law keeps no model state; in
(28) read v_new = ẍ_δ + Md⁻¹(Bd ẋ_δ + Kd x_δ − F_e), as (31) shows. Only the kinematics (x, J).

Stability of TDE: with a_{k−1} from velocity differences and the torque held over L, this law's
loop around a point mass m is stable only for r_min < g·M̄x/m < r_max (r_max ≈ 4/3 at L = 1 ms,
r_min ≈ (Bd/Md)·L: `stable_mass_ratios`), so M̄x is checked against r_max times the smallest and
r_min times the largest eigenvalue of the operational inertia M_x along the task.

`tde.estimator` = `paper` (the `paper` profile's) is the law above, unchanged. `delay_aware` and
`observer` (the default, with one period of delay: stable beside a real arm's driver) replace
the estimate of (24) and the correction of (45) by the variants of `tde_estimators.py` (an
actuation delay of `tde.delay_steps` periods, the velocity model `tde.velocity_model`,
low-passes `tde.observer_cutoff`, `tde.imc_cutoff`), stable and accurate under real sensors,
with the stable range of M̄x of their own linearised loop. All can change at runtime; a new
estimator starts from the state the old one leaves (bumpless).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

from imcic_ros.core.laws import imc_tde_stability
from imcic_ros.core.laws.base import (
    G_B,
    G_IM,
    G_K,
    G_PERIOD,
    ArmState,
    Axes,
    ControlLaw,
    LawConfig,
    axes,
    elapsed,
    elapsed_since,
    joint_torques,
    task_force,
)
from imcic_ros.core.laws.imc_tde_stability import loop_matrix, loop_spectral_radius, stable_mass_ratios
from imcic_ros.core.laws.tde_estimators import (
    ESTIMATORS,
    G_GM,
    G_MATCHED,
    S_DX,
    S_E,
    S_E1,
    S_F,
    S_FC,
    S_H,
    S_H1,
    S_HEAD,
    S_HIST,
    S_T,
    S_V,
    S_X,
    VELOCITY_MODELS,
    EstimatorSettings,
    coulomb_force,
    estimator_stable_ratios,
    matched_step,
    resize_histories,
    start_histories,
)
from imcic_ros.core.paramspec import ParamSpec, double, double_array
from imcic_ros.core.trajectory import ReferencePoint
from imcic_ros.errors import UnstableGainError

__all__ = [
    "ImcTde",
    "TdeGains",
    "filter_gain",
    "imc_tde_applied",
    "imc_tde_step",
    "loop_matrix",
    "loop_spectral_radius",
    "stable_mass_ratios",
]


def filter_gain(lpf_cutoff: float, period: float) -> float:
    """g = λL/(1 + λL) of eq. (43) for λ = `lpf_cutoff` rad/s and L = `period` s; 1 without
    the filter (λ = 0)."""
    lam_l = lpf_cutoff * period
    return 1.0 if lpf_cutoff == 0.0 else lam_l / (1.0 + lam_l)


class TdeGains(NamedTuple):
    """mbar: M̄x of (33), kg, diagonal [x, y]; lpf_cutoff: λ of (41)–(42), rad/s, 0 = off;
    filter_gain: g of (43); effective_mbar: g·M̄x, kg, the gain that (33) applies;
    estimator: `tde.estimator`; settings: the variant's (`tde_estimators.EstimatorSettings`,
    unused by `paper`); coulomb: ĉ per joint, N·m, and coulomb_velocity: v_c, rad/s, of the
    variants' friction compensation (`tde_estimators.coulomb_force`)."""

    mbar: Axes
    lpf_cutoff: float
    filter_gain: float
    effective_mbar: Axes
    estimator: str = "paper"
    settings: EstimatorSettings = EstimatorSettings(0, False, 1.0, 1.0)
    coulomb: Axes = (0.0, 0.0)
    coulomb_velocity: float = 0.01


def imc_tde_step(g: Any, s: Any, state: ArmState, ref: ReferencePoint, f_c: Any, out: Any) -> None:
    """τ_k = Jᵀ F_u,k into out (one float per joint): the kernel of `ImcTde.update`, its state
    rows s advanced in place; the published estimate, or a variant's (`matched_step`) when g
    says so, with F_c = `f_c` (N per task axis, `tde_estimators.coulomb_force`; zeros without
    tde.coulomb)."""
    b, k, im, gm = g[G_B], g[G_K], g[G_IM], g[G_GM]
    xd, dxd, ddxd = ref.x, ref.dx, ref.ddx
    x, dx, fe = state.x, state.dx, state.f_ext
    x_p, dx_p, v_p, f_p = s[S_X], s[S_DX], s[S_V], s[S_F]
    dt = elapsed_since(g[G_PERIOD][0], state.t, s[S_T][0])
    m = len(x)
    if g[G_MATCHED][0] != 0.0:
        matched_step(g, s, state, ref, f_c, dt)
    else:
        h, e = s[S_H], s[S_E]
        for i in range(m):  # Md, Bd, Kd and M̄x are diagonal: the axes are independent
            a_prev = (dx[i] - dx_p[i]) / dt
            # Md⁻¹(Bd ẋ + Kd x) at k−1 and at k: the internal-model terms of (45) and (27).
            w_prev = b[i] * dx_p[i] + k[i] * x_p[i]
            w = b[i] * dx[i] + k[i] * x[i]
            v = ddxd[i] + b[i] * dxd[i] + k[i] * xd[i] - im[i] * fe[i] - (a_prev + w_prev) + v_p[i]  # (45)
            u = v - w  # (27)
            f_u = f_p[i] + gm[i] * (u - a_prev)  # (33), (43)
            # ĥ of (24) and the IMC error of (45), kept only for a switch to a variant estimator
            h[i], e[i] = f_p[i] - gm[i] * a_prev, a_prev + w_prev - v_p[i]
            v_p[i], f_p[i] = v, f_u
    for i in range(m):
        x_p[i], dx_p[i] = x[i], dx[i]
    s[S_T][0] = state.t
    joint_torques(state.jac, f_p, out)  # τ = Jᵀ F_u


def imc_tde_applied(g: Any, s: Any, f: Any) -> None:
    """Saturation (the kernel of `ImcTde.applied`): F_u = `f`, the force really applied
    (Jᵀ F_u = τ), into the state rows s, and into a variant's history as F_u − F_c."""
    f_p = s[S_F]
    m = len(f)
    for i in range(m):
        f_p[i] = f[i]
    if g[G_MATCHED][0] != 0.0:
        newest, fc = s[S_HIST + int(s[S_HEAD][0])], s[S_FC]
        for i in range(m):
            newest[i] = f[i] - fc[i]


class ImcTde(ControlLaw):
    """IMC feedback corrects the TDE error step by step (40): x_r − x = Z_d⁻¹Md(1 − e^{−Ls})η_T."""

    name = "imc_tde"
    summary = "proposed: IMC structure + time-delay estimation, eqs. (27), (33), (41)-(45)"
    title = "Proposed (IMC+TDE)"
    color = "tab:green"
    per_axis = frozenset({"tde.mbar"})
    parameters = (
        double_array(
            "tde.mbar",
            (3.5, 3.5),
            "kg",
            "TDE gain M-bar_x of (33), diagonal [x, y] (a URDF arm: one, or one per task axis), tuned (imcic tune; "
            "the paper profile's 2.485 under ideal sensors); "
            "must stay below the stability limit (4/3 of the smallest operational inertia; "
            "tde.estimator delay_aware and observer: the range of their own loop)",
            0.0,
            100.0,
            True,
        ),
        double(
            "tde.lpf_cutoff", 0.0, "rad/s", "cut-off lambda of the TDE low-pass filter (41)-(43); 0 = off", 0.0, 1e6
        ),
        ParamSpec(
            "tde.estimator",
            "string",
            "observer",
            "-",
            "TDE estimate and IMC correction: paper ((24), (45) as published), delay_aware (the force and "
            "internal model that produced the measured acceleration, tde.delay_steps, tde.velocity_model), "
            "observer (delay_aware low-passed at tde.observer_cutoff and tde.imc_cutoff)",
            choices=ESTIMATORS,
        ),
        ParamSpec(
            "tde.delay_steps",
            "integer",
            1,
            "periods",
            "periods from a measurement to the application of the command answering it, as delay_aware "
            "and observer assume (the arm's actuator.delay_steps + sensors.delay_steps)",
            0,
            20,
        ),
        ParamSpec(
            "tde.velocity_model",
            "string",
            "difference",
            "-",
            "what delay_aware and observer take the measured velocity for: sampled (the velocity at the "
            "sample) or difference (the backward difference of the angles over L)",
            choices=VELOCITY_MODELS,
        ),
        double(
            "tde.observer_cutoff",
            1.0,
            "rad/s",
            "observer: cut-off of the second-order low-pass on the TDE estimate (force and acceleration "
            "alike); 0 = off",
            0.0,
            1e6,
        ),
        double(
            "tde.imc_cutoff",
            400.0,
            "rad/s",
            "observer: cut-off of the second-order low-pass on the IMC correction of (45); 0 = off",
            0.0,
            1e6,
        ),
        double_array(
            "tde.coulomb",
            (0.0, 0.0),
            "N*m",
            "delay_aware and observer: Coulomb friction per joint commanded ahead of the reference's joint "
            "velocity, c*tanh(qdot_d/tde.coulomb_velocity) (friction-aware TDE, assumed identified); 0 = off",
            0.0,
            1e3,
        ),
        double(
            "tde.coulomb_velocity",
            0.01,
            "rad/s",
            "joint velocity over which tde.coulomb's compensation changes sign",
            0.0,
            10.0,
            True,
        ),
    )
    gains: TdeGains

    def __init__(self, config: LawConfig) -> None:
        super().__init__(config)
        m = config.impedance.axes
        #: The kernel's state rows (tde_estimators.S_*); `reset` starts them.
        self.state_rows: list[list[float]] = [[math.nan], *([0.0] * m for _ in range(S_HEAD - 1)), [0.0]]
        #: The entries of each of the variants' histories in the rows (0 while `paper` runs).
        self.history = 0
        self.jac: tuple[Axes, ...] = tuple(tuple(float(i == j) for j in range(m)) for i in range(m))

    @classmethod
    def stable_range(cls, config: LawConfig) -> tuple[float, float]:
        """(lowest, highest) effective g·M̄x, kg, that the controller's model shows stable:
        r_min·max eig(M_x) and r_max·min eig(M_x) along the task, r from the linearised loop of
        the configured estimator (`stable_mass_ratios` for `paper`)."""
        ratios = cls.axis_ratios(config)
        m_lo, m_hi = config.operational_inertia
        return (max(r[0] for r in ratios) * m_hi, min(r[1] for r in ratios) * m_lo)

    @classmethod
    def axis_ratios(cls, config: LawConfig) -> list[tuple[float, float]]:
        """(r_min, r_max) of g·M̄/m per task axis, from that axis's Md⁻¹Bd and Md⁻¹Kd and the
        configured estimator's linearised loop."""
        imp = config.impedance
        gains = cls.derived(config)
        ratios = []
        for i in range(imp.axes):
            beta, kappa = float(imp.damping[i] / imp.mass[i]), float(imp.stiffness[i] / imp.mass[i])
            if gains.estimator == "paper":
                ratios.append(stable_mass_ratios(beta, kappa, config.period))
            else:
                ratios.append(estimator_stable_ratios(beta, kappa, config.period, gains.settings))
        return ratios

    @classmethod
    def gains_of(cls, config: LawConfig) -> TdeGains:
        v = cls.parameter_values(config)
        mbar, cutoff = axes(v["tde.mbar"]), v["tde.lpf_cutoff"]
        g = filter_gain(cutoff, config.period)
        estimator = v["tde.estimator"]
        observer = estimator == "observer"
        settings = EstimatorSettings(
            int(v["tde.delay_steps"]),
            v["tde.velocity_model"] == "difference",
            filter_gain(v["tde.observer_cutoff"], config.period) if observer else 1.0,
            filter_gain(v["tde.imc_cutoff"], config.period) if observer else 1.0,
        )
        coulomb = axes(v["tde.coulomb"]) if estimator != "paper" else (0.0, 0.0)
        effective = tuple(g * b for b in mbar)
        return TdeGains(mbar, cutoff, g, effective, estimator, settings, coulomb, v["tde.coulomb_velocity"])

    @classmethod
    def gain_rows_of(cls, config: LawConfig, gains: TdeGains) -> tuple[tuple[float, ...], ...]:
        matched = (1.0 if gains.estimator != "paper" else 0.0,)
        own = (gains.effective_mbar, matched, *gains.settings.gain_rows(), gains.coulomb, (gains.coulomb_velocity,))
        return (*super().gain_rows_of(config, gains), *own)

    @classmethod
    def check(cls, config: LawConfig) -> None:
        """Refuse an M̄x (with its filter) outside `stable_range`: UnstableGainError gives the range."""
        gains = cls.derived(config)
        if config.task_inertia is not None:  # a pose: per axis group, and their coupling
            imc_tde_stability.check_axis_groups(config.task_inertia, gains, cls.axis_ratios(config))
            return
        g = gains.filter_gain
        lo_eff, hi_eff = g * min(gains.mbar), g * max(gains.mbar)
        lo, hi = cls.stable_range(config)
        if lo_eff > lo and hi_eff < hi:
            return
        m_lo, m_hi = config.operational_inertia
        filt = f", g = λL/(1+λL) = {g:.3f} with tde.lpf_cutoff = {gains.lpf_cutoff:g} rad/s" if g < 1.0 else ""
        if gains.estimator != "paper":
            s = gains.settings
            raise UnstableGainError(
                f"tde.mbar = {list(gains.mbar)} kg cannot be stable with tde.estimator = {gains.estimator} "
                f"(tde.delay_steps = {s.delay_steps}, tde.velocity_model = "
                f"{'difference' if s.difference else 'sampled'}): the effective g·M̄x{filt} must lie in "
                f"({lo:.3g}, {hi:.3g}) kg, the range in which its linearised loop is stable for every "
                f"operational-space inertia of the arm along the task ({m_lo:.3g} … {m_hi:.3g} kg). "
                "Choose tde.mbar inside that range, or change the estimator's settings."
            )
        raise UnstableGainError(
            f"tde.mbar = {list(gains.mbar)} kg cannot be stable: the effective g·M̄x{filt} must lie in "
            f"({lo:.3g}, {hi:.3g}) kg. Above {hi:.3g} kg ({hi / m_lo:.3f} × the smallest operational-space inertia "
            f"{m_lo:.3g} kg of the arm along the task) time-delay estimation diverges; below {lo:.3g} kg "
            f"({lo / m_hi:.3f} × the largest, {m_hi:.3g} kg) the IMC recursion outruns the estimate. "
            "Choose tde.mbar (and tde.lpf_cutoff) inside that range."
        )

    def reset(self, state: ArmState, tau_prev: Axes, prev_state: ArmState | None = None) -> None:
        """Start with the internal model at the measured state, F_u continuing τ_prev.

        With v_{k−1} = a_{k−1} + Md⁻¹(Bd ẋ_{k−1} + Kd x_{k−1}) the first u_k equals DB-IC's u_d,
        and F_{u,k−1} = J⁻ᵀ τ_prev makes the first command continue the applied torque.
        """
        cfg = self.config
        m = len(state.x)
        if prev_state is None:
            x_p, dx_p, a_prev = state.x, state.dx, (0.0,) * m
            t_prev = state.t - cfg.period
        else:
            x_p, dx_p, t_prev = prev_state.x, prev_state.dx, prev_state.t
            dt = elapsed(cfg, state.t, prev_state.t)
            a_prev = tuple((state.dx[i] - dx_p[i]) / dt for i in range(m))
        b, k = cfg.damping_over_mass, cfg.stiffness_over_mass
        v = [a_prev[i] + b[i] * dx_p[i] + k[i] * x_p[i] for i in range(m)]
        self.jac = state.jac
        f = task_force(state.jac, tau_prev)
        gm = self.gains.effective_mbar
        # ĥ of (24) for the last period, e = 0: the internal model at the measured state.
        h = [f[i] - gm[i] * a_prev[i] for i in range(m)]
        zero = [0.0] * m
        self.state_rows = [[t_prev], list(x_p), list(dx_p), v, list(f), zero, h, list(zero), list(zero)]
        self.state_rows += [list(zero), [0.0]]
        self.history = 0
        if self.gains.estimator != "paper":
            self._start_matched()

    def _start_matched(self) -> None:
        """The variant's state as the published law leaves it: F_u and v held, (ĥ, e) its last."""
        s = self.state_rows
        s[S_H1], s[S_E1] = list(s[S_H]), list(s[S_E])
        self.history = self.gains.settings.delay_steps + 2
        start_histories(s, self.history, tuple(s[S_F]), tuple(s[S_V]))

    def configure(self, config: LawConfig) -> None:
        """New gains from the next step; a change of `tde.estimator` is bumpless (the new estimate
        starts from the forces, the internal model and the estimate that the old one leaves)."""
        super().configure(config)
        if not hasattr(self, "state_rows"):  # from __init__: reset() starts the state
            return
        if self.gains.estimator == "paper":  # ĥ and e in the rows: the last estimate
            del self.state_rows[S_HIST:]
            self.history = 0
        elif self.history == 0:
            self._start_matched()
        else:
            n = self.gains.settings.delay_steps + 2
            resize_histories(self.state_rows, self.history, n)
            self.history = n

    def update(self, state: ArmState, ref: ReferencePoint) -> Axes:
        tg = self.gains
        c = tg.coulomb
        f_c = coulomb_force(state.jac, ref.dx, c, tg.coulomb_velocity) if any(c) else (0.0,) * len(state.x)
        out = [0.0] * len(state.q)
        imc_tde_step(self.gain_rows, self.state_rows, state, ref, f_c, out)
        self.jac = state.jac
        return tuple(out)

    def applied(self, tau: Axes) -> None:
        """Saturation: TDE must remember the force really applied (Jᵀ F_u = τ) or it winds up."""
        imc_tde_applied(self.gain_rows, self.state_rows, task_force(self.jac, tau))
