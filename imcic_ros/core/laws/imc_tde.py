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

from typing import NamedTuple

import numpy as np

from imcic_ros.core.laws.base import ArmState, Axes, ControlLaw, LawConfig, axes, elapsed, task_force, transpose_times
from imcic_ros.core.laws.tde_estimators import (
    EDGE_STEPS,
    ESTIMATORS,
    VELOCITY_MODELS,
    EstimatorSettings,
    MatchedEstimator,
    coulomb_force,
    estimator_stable_ratios,
    ratio_map,
)
from imcic_ros.core.memo import memoized
from imcic_ros.core.paramspec import ParamSpec, double, double_array
from imcic_ros.core.trajectory import ReferencePoint
from imcic_ros.errors import UnstableGainError

__all__ = ["ImcTde", "TdeGains", "filter_gain", "loop_matrix", "loop_spectral_radius", "stable_mass_ratios"]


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
            "TDE gain M-bar_x of (33), diagonal [x, y], tuned (imcic tune; the paper profile's 2.485 under ideal "
            "sensors); "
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
        self.v_prev: Axes = (0.0,) * m
        self.x_prev: Axes = (0.0,) * m
        self.dx_prev: Axes = (0.0,) * m
        self.f_prev: Axes = (0.0,) * m
        self.t_prev: float | None = None
        self.jac: tuple[Axes, ...] = tuple(tuple(float(i == j) for j in range(m)) for i in range(m))
        # The variants' state (None while `paper` runs), and the estimate (ĥ, e) of the last step
        # of `paper`, from which a switch to a variant starts.
        self.matched: MatchedEstimator | None = None
        self.last_estimate: tuple[Axes, Axes] = ((0.0,) * m, (0.0,) * m)
        self.f_coulomb: Axes = (0.0,) * m  # F_c of the last step (tde.coulomb)

    @classmethod
    def stable_range(cls, config: LawConfig) -> tuple[float, float]:
        """(lowest, highest) effective g·M̄x, kg, that the controller's model shows stable:
        r_min·max eig(M_x) and r_max·min eig(M_x) along the task, r from the linearised loop of
        the configured estimator (`stable_mass_ratios` for `paper`)."""
        imp = config.impedance
        gains = cls.gains_of(config)
        ratios = []
        for i in range(imp.axes):
            beta, kappa = float(imp.damping[i] / imp.mass[i]), float(imp.stiffness[i] / imp.mass[i])
            if gains.estimator == "paper":
                ratios.append(stable_mass_ratios(beta, kappa, config.period))
            else:
                ratios.append(estimator_stable_ratios(beta, kappa, config.period, gains.settings))
        m_lo, m_hi = config.operational_inertia
        return (max(r[0] for r in ratios) * m_hi, min(r[1] for r in ratios) * m_lo)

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
    def check(cls, config: LawConfig) -> None:
        """Refuse an M̄x (with its filter) outside `stable_range`: UnstableGainError gives the range."""
        gains = cls.gains_of(config)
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
        axis = range(len(state.x))
        if prev_state is None:
            x_p, dx_p, a_prev = state.x, state.dx, (0.0,) * len(axis)
            self.t_prev = state.t - cfg.period
        else:
            x_p, dx_p, self.t_prev = prev_state.x, prev_state.dx, prev_state.t
            dt = elapsed(cfg, state.t, prev_state.t)
            a_prev = tuple((state.dx[i] - dx_p[i]) / dt for i in axis)
        b, k = cfg.damping_over_mass, cfg.stiffness_over_mass
        self.x_prev, self.dx_prev = x_p, dx_p
        self.v_prev = tuple(a_prev[i] + b[i] * dx_p[i] + k[i] * x_p[i] for i in axis)
        self.jac = state.jac
        self.matched = None
        self.applied(tau_prev)
        gm, f = self.gains.effective_mbar, self.f_prev
        # ĥ of (24) for the last period, e = 0: the internal model at the measured state.
        self.last_estimate = (tuple(f[i] - gm[i] * a_prev[i] for i in axis), (0.0,) * len(axis))
        if self.gains.estimator != "paper":
            self._start_matched()

    def _start_matched(self) -> None:
        """The variant's state as the published law leaves it: F_u and v held, (ĥ, e) its last."""
        h, e = self.last_estimate
        self.matched = MatchedEstimator(self.gains.settings, self.f_prev, self.v_prev, h, e)

    def configure(self, config: LawConfig) -> None:
        """New gains from the next step; a change of `tde.estimator` is bumpless (the new estimate
        starts from the forces, the internal model and the estimate that the old one leaves)."""
        super().configure(config)
        if not hasattr(self, "matched"):  # from __init__: reset() starts the state
            return
        if self.gains.estimator == "paper":
            if self.matched is not None:
                self.last_estimate = (self.matched.h, self.matched.e)
            self.matched = None
        elif self.matched is None:
            self._start_matched()
        else:
            self.matched.configure(self.gains.settings)

    def update(self, state: ArmState, ref: ReferencePoint) -> Axes:
        if self.matched is not None:
            return self._update_matched(state, ref, self.matched)
        cfg = self.config
        b, k, im, gm = cfg.damping_over_mass, cfg.stiffness_over_mass, cfg.inverse_mass, self.gains.effective_mbar
        xd, dxd, ddxd = ref
        x, dx, fe = state.x, state.dx, state.f_ext
        x_p, dx_p, v_p, f_p = self.x_prev, self.dx_prev, self.v_prev, self.f_prev
        dt = elapsed(cfg, state.t, self.t_prev)
        m = len(x)
        v, f_u, h, e = [0.0] * m, [0.0] * m, [0.0] * m, [0.0] * m
        for i in range(m):  # Md, Bd, Kd and M̄x are diagonal: the axes are independent
            a_prev = (dx[i] - dx_p[i]) / dt
            # Md⁻¹(Bd ẋ + Kd x) at k−1 and at k: the internal-model terms of (45) and (27).
            w_prev = b[i] * dx_p[i] + k[i] * x_p[i]
            w = b[i] * dx[i] + k[i] * x[i]
            v[i] = ddxd[i] + b[i] * dxd[i] + k[i] * xd[i] - im[i] * fe[i] - (a_prev + w_prev) + v_p[i]  # (45)
            u = v[i] - w  # (27)
            f_u[i] = f_p[i] + gm[i] * (u - a_prev)  # (33), (43)
            # ĥ of (24) and the IMC error of (45), kept only for a switch to a variant estimator
            h[i], e[i] = f_p[i] - gm[i] * a_prev, a_prev + w_prev - v_p[i]
        self.last_estimate = (tuple(h), tuple(e))
        self.v_prev, self.f_prev = tuple(v), tuple(f_u)
        self.x_prev, self.dx_prev, self.t_prev, self.jac = x, dx, state.t, state.jac
        return transpose_times(state.jac, self.f_prev)  # τ = Jᵀ F_u

    def _update_matched(self, state: ArmState, ref: ReferencePoint, est: MatchedEstimator) -> Axes:
        """`delay_aware` and `observer` (tde_estimators.py): (24), (45), (27), (33) with the force
        and the internal model that produced the measured acceleration, ĥ and e low-passed.

        The histories advance one entry per step: after skipped states (realtime) the delay is
        counted in steps, not in time (*assumed*; lockstep runs never skip)."""
        cfg = self.config
        b, k, im, gm = cfg.damping_over_mass, cfg.stiffness_over_mass, cfg.inverse_mass, self.gains.effective_mbar
        xd, dxd, ddxd = ref
        x, dx, fe = state.x, state.dx, state.f_ext
        x_p, dx_p = self.x_prev, self.dx_prev
        dt = elapsed(cfg, state.t, self.t_prev)
        c = self.gains.coulomb
        m = len(x)
        fc = coulomb_force(state.jac, dxd, c, self.gains.coulomb_velocity) if any(c) else (0.0,) * m
        v, f_u, h, e = [0.0] * m, [0.0] * m, [0.0] * m, [0.0] * m
        for i in range(m):
            a_prev = (dx[i] - dx_p[i]) / dt
            w_prev = b[i] * dx_p[i] + k[i] * x_p[i]
            h[i], e[i] = est.estimate(a_prev, w_prev, gm[i], i)
            v[i] = ddxd[i] + b[i] * dxd[i] + k[i] * xd[i] - im[i] * fe[i] - e[i]  # (45)
            u = v[i] - (b[i] * dx[i] + k[i] * x[i])  # (27)
            f_u[i] = h[i] + gm[i] * u  # (33)
        self.v_prev = tuple(v)
        est.push(tuple(f_u), self.v_prev, tuple(h), tuple(e))  # the estimate's F_u − F_c
        self.f_prev, self.f_coulomb = tuple(f_u[i] + fc[i] for i in range(m)), fc  # F_c at once
        self.x_prev, self.dx_prev, self.t_prev, self.jac = x, dx, state.t, state.jac
        return transpose_times(state.jac, self.f_prev)  # τ = Jᵀ F_u

    def applied(self, tau: Axes) -> None:
        """Saturation: TDE must remember the force really applied (Jᵀ F_u = τ) or it winds up."""
        self.f_prev = task_force(self.jac, tau)
        if self.matched is not None:
            fc = self.f_coulomb
            self.matched.applied(tuple(f - c for f, c in zip(self.f_prev, fc)))
