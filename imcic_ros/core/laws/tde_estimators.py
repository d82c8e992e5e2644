"""Variants of the proposed law's estimate for real sensors: `tde.estimator` of `imc_tde`.

Why the published law diverges on a real arm (measured: the `realistic` profile, docs/results.md). TDE (24)
reads Ĥ_k = F_{u,k−1} − M̄x ẍ_{k−1}: the force of the last period against the acceleration of
the last period. That holds only if the acceleration was *produced* by F_{u,k−1}. With an
actuation delay of d periods (a bus that writes the command one cycle after it read the
state) the arm accelerated over [t_{k−1}, t_k] under F_{u,k−1−d}, so (24) attributes to H the
difference F_{u,k−1} − F_{u,k−1−d}, i.e. the controller's own last change of command: the
increment of (33) is fed back with one period more delay than it was designed for. In the
linearised loop of one axis of a point mass (`loop_matrix` below with the published
estimator) no gain M̄x/m in (0, 2) is stable at d = 1, neither with the true velocity nor with
the differenced one. The internal-model correction (45) has the same flaw: it compares the
measured impedance output of the last period with v_{k−1}, while that output answers
v_{k−1−d}. Velocity by differencing adds a second mismatch: ẋ_k = (x_k − x_{k−1})/L, so
ẍ_{k−1} = (ẋ_k − ẋ_{k−1})/L = (x_k − 2x_{k−1} + x_{k−2})/L² is the mean of the accelerations
of the last *two* periods (the footnote of Section III-C), and with a 20-bit encoder it is also
a count of quantisation (≈ 4 m/s² per count at the tip) that (33) multiplies by M̄x and (45)
passes on to the force unfiltered.

The two variants (*assumed*: this project's design, not the paper's):

- `delay_aware` ("matched" TDE). Use for each quantity that is compared with a measured
  acceleration the value that produced it. With d = `tde.delay_steps` and W the averaging of
  the velocity model (`sampled`: the last period, W X = X_{k−1−d}; `difference`: the last two,
  W X = (X_{k−1−d} + X_{k−2−d})/2):
      ĥ_k = W F_u − M̄x ẍ_{k−1}                                   (24) with the force applied
      e_k = ẍ_{k−1} + Md⁻¹(Bd ẋ_{k−1} + Kd x_{k−1}) − W v         (45)'s IMC error x − x_m, (30)
      v_k = Md⁻¹(Md ẍ_d + Bd ẋ_d + Kd x_d − F_e)_k − e_k          (45)
      u_k = v_k − Md⁻¹(Bd ẋ_k + Kd x_k)                           (27)
      F_u,k = ĥ_k + M̄x u_k,  τ_k = Jᵀ F_u,k                       (33)
  For a point mass m = M̄x under a constant disturbance H, ĥ_k = H exactly for every k (with
  the published (24) it is off by F_{k−1} − F_{k−1−d}); with d = 0 and `sampled` the equations
  are (33), (45) rearranged, the published law.
- `observer`: `delay_aware` with low-passes Q on ĥ (cut-off `tde.observer_cutoff`) and on e
  (`tde.imc_cutoff`), each two equal first-order sections in cascade (backward Euler, as (42):
  y ← y + α(x − y), α = λL/(1 + λL)): Q(z) = [α/(1 − (1 − α)z⁻¹)]². Filtering ĥ filters the
  force and the acceleration of (24) alike, so the estimate stays consistent: for m = M̄x it
  is exactly Q H, the loop is a disturbance observer with Q as its filter, and stability no
  longer requires M̄x < 4/3 m (the linearised loop is stable for M̄x/m from ≈ 0.2 to beyond 2
  at λ ≈ 10 rad/s). Filtering e filters the measured impedance output and the internal
  model's alike: what remains of the TDE error is corrected by the IMC loop at the bandwidth
  of `tde.imc_cutoff`, where (40) corrects it after one period. Second order because the
  quantisation noise of ẍ_{k−1} (a second difference of encoder counts) grows as ω² up to
  the Nyquist frequency: one section leaves it flat there, two make it fall (measured under
  the `realistic` profile, no payload, M̄x = 3.5 kg, λ = 3 and 400 rad/s: the tuning's J
  3.99 against 6.21 N, true contact σ_x 2.0 against 5.5 N).
  With both cut-offs 0 it is `delay_aware`.

Friction-aware, for both variants (`tde.coulomb` ĉ per joint, N·m, 0 = off; *assumed*: the
arm's Coulomb friction identified beforehand, which none of the other laws is given): at a
reversal of a joint the friction torque jumps by 2c, and a slow estimate leaves the jump to
the IMC correction while the joint sticks (measured under `realistic` + 6 kg: the contact force
falls from 12 N to 0 in 0.1 s). The jump is known ahead from the reference, so it is commanded
at once and the estimate is left what it does not cover:
    τ_c,k = ĉ ⊙ tanh(q̇_d,k / v_c),  q̇_d = J⁻¹ẋ_d,  F_c,k = J⁻ᵀ τ_c,k
    F_u,k = ĥ_k + M̄x u_k + F_c,k,  with ĥ of (24) taken on the history of F_u − F_c
so that for m = M̄x the estimate converges to H − F_c: the sum is still H, the law stays
consistent, and with ĉ = 0 it is the variant without it.

The cost of the filters: the estimate lags its disturbance by ≈ 1/λ, so in the ideal case the
observer is not the published law (docs/results.md compares them); `delay_aware` at d = 0, `sampled` is,
to rounding.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from imcic_ros.core.laws.base import Axes
from imcic_ros.core.memo import memoized

__all__ = [
    "EDGE_STEPS",
    "ESTIMATORS",
    "VELOCITY_MODELS",
    "EstimatorSettings",
    "MatchedEstimator",
    "coulomb_force",
    "estimator_loop_matrix",
    "estimator_spectral_radius",
    "estimator_stable_ratios",
    "ratio_map",
]

#: `tde.estimator`'s choices: the published estimate, and this module's two variants.
ESTIMATORS = ("paper", "delay_aware", "observer")
#: `tde.velocity_model`'s choices: what the measured joint velocity is.
VELOCITY_MODELS = ("sampled", "difference")


class EstimatorSettings(NamedTuple):
    """delay_steps: d, periods between a measurement and the application of its command;
    difference: the velocity is the backward difference of the positions (W averages two
    periods); observer_gain, imc_gain: α of each section of the low-passes on ĥ and on e
    (1 = off)."""

    delay_steps: int
    difference: bool
    observer_gain: float
    imc_gain: float


def coulomb_force(jac: tuple[Axes, ...], dx_d: Axes, coulomb: Axes, velocity: float) -> Axes:
    """F_c = J⁻ᵀ (ĉ ⊙ tanh(J⁻¹ẋ_d / v_c)), N: the task-space force of the Coulomb friction that
    the reference's joint velocities meet (`jac` as rows, `dx_d` m/s, `coulomb` N·m per joint,
    `velocity` v_c rad/s); zero at a singular J. For a redundant arm J⁻¹ẋ_d is the
    least-norm joint velocity and J⁻ᵀ the least-squares force (*assumed*: the friction of the
    null-space motion is left to the posture)."""
    m, n = len(jac), len(jac[0])
    if m == n == 2:
        (j00, j01), (j10, j11) = jac
        det = j00 * j11 - j01 * j10
        if det == 0.0:
            return (0.0, 0.0)
        qd0, qd1 = (j11 * dx_d[0] - j01 * dx_d[1]) / det, (j00 * dx_d[1] - j10 * dx_d[0]) / det
        t0, t1 = coulomb[0] * math.tanh(qd0 / velocity), coulomb[1] * math.tanh(qd1 / velocity)
        return ((j11 * t0 - j10 * t1) / det, (j00 * t1 - j01 * t0) / det)  # solves Jᵀ F = τ
    j = np.asarray(jac, dtype=float)  # (m, n)
    if np.linalg.matrix_rank(j) < m:
        return (0.0,) * m
    qd = np.linalg.lstsq(j, np.asarray(dx_d, dtype=float), rcond=None)[0]
    tau = np.asarray(coulomb, dtype=float) * np.tanh(qd / velocity)
    return tuple(float(f) for f in np.linalg.lstsq(j.T, tau, rcond=None)[0])


def _matched(history: list[Axes], i: int, settings: EstimatorSettings) -> float:
    """W X on axis i: `history[j]` holds X_{k−1−j}."""
    d = settings.delay_steps
    if settings.difference:
        return 0.5 * (history[d][i] + history[d + 1][i])
    return history[d][i]


def _lowpass2(first: float, second: float, raw: float, alpha: float) -> tuple[float, float]:
    """Two first-order sections of gain α in cascade: (first, second) after input `raw`."""
    if alpha == 1.0:
        return raw, raw
    first += alpha * (raw - first)
    return first, second + alpha * (first - second)


class MatchedEstimator:
    """The state of the `delay_aware` / `observer` estimate: the commanded forces and internal
    model outputs of the last d + 2 periods, and the (filtered) ĥ and e of the last step with
    the first sections of their low-passes."""

    def __init__(self, settings: EstimatorSettings, f_prev: Axes, v_prev: Axes, h: Axes, e: Axes) -> None:
        """Start as if F_u had been `f_prev` and v `v_prev` for ever, with the estimate `h` (N)
        and the IMC error `e` (m/s²): the state the published law leaves (bumpless)."""
        self.settings = settings
        self.forces: list[Axes] = [f_prev] * (settings.delay_steps + 2)
        self.models: list[Axes] = [v_prev] * (settings.delay_steps + 2)
        self.h, self.e = h, e
        self.h1, self.e1 = list(h), list(e)  # the first sections of the low-passes

    def configure(self, settings: EstimatorSettings) -> None:
        """New settings from the next step; a longer history is padded with its oldest value."""
        n = settings.delay_steps + 2
        for hist in (self.forces, self.models):
            hist[:] = (hist + [hist[-1]] * n)[:n]
        self.settings = settings

    def estimate(self, a_prev: float, w_prev: float, mbar: float, i: int) -> tuple[float, float]:
        """(ĥ_k, e_k) on axis i for ẍ_{k−1} = `a_prev` (m/s²), Md⁻¹(Bd ẋ + Kd x)_{k−1} = `w_prev`
        and the TDE gain `mbar` (kg): the module docstring's equations, filtered."""
        s = self.settings
        h_raw = _matched(self.forces, i, s) - mbar * a_prev  # (24), the force that acted
        e_raw = a_prev + w_prev - _matched(self.models, i, s)  # x − x_m of (30), the model that acted
        self.h1[i], h = _lowpass2(self.h1[i], self.h[i], h_raw, s.observer_gain)
        self.e1[i], e = _lowpass2(self.e1[i], self.e[i], e_raw, s.imc_gain)
        return h, e

    def push(self, f_u: Axes, v: Axes, h: Axes, e: Axes) -> None:
        """Record step k: F_u,k, v_k and the estimate."""
        self.forces.insert(0, f_u)
        self.forces.pop()
        self.models.insert(0, v)
        self.models.pop()
        self.h, self.e = h, e

    def applied(self, f_u: Axes) -> None:
        """Saturation: the force really commanded at the last step (no wind-up)."""
        self.forces[0] = f_u


def estimator_loop_matrix(
    ratio: float,
    beta: float,
    kappa: float,
    period: float,
    settings: EstimatorSettings,
    contact: float = 0.0,
    mass_over_md: float = 0.0,
    paper: bool = False,
) -> np.ndarray:
    """The one-step map z_{k+1} = A z_k of `imc_tde` with this estimate on one axis of a point
    mass m whose sensors and actuator are what `settings` assume (d periods of actuation delay;
    the differenced or the true velocity); `paper` = the published estimate (33), (45) on the
    same arm. ratio = M̄x/m; beta = Bd/Md (1/s), kappa = Kd/Md (1/s²), contact = Ke/m (1/s²)
    of a wall at x = 0 pressed from the start, mass_over_md = m/Md (as `imc_tde.loop_matrix`).

    z = [x, ẋ, x_{k−1}, ẋ^m_{k−1}, ĥ′, ĥ, e′, e, F_{k−1} … F_{k−n}, v_{k−1} … v_{k−n}] with
    forces per unit mass, ′ the first sections of the low-passes and n = d + 2; returns an
    (8 + 2n, 8 + 2n) matrix.
    """
    d, n = settings.delay_steps, settings.delay_steps + 2
    size = 8 + 2 * n
    L = period
    # The map is linear: its image of every basis vector at once, one row of A per component
    # (the same arithmetic, element for element, as one basis vector at a time).
    z = np.eye(size)
    x, dx, x_prev, dxm_prev, h1, h, e1, e = (row.copy() for row in z[:8])
    forces, models = z[8 : 8 + n], z[8 + n :]
    dxm = (x - x_prev) / L if settings.difference else dx
    a_prev = (dxm - dxm_prev) / L
    w_prev = beta * dxm_prev + kappa * x_prev
    v_d = -contact * mass_over_md * x  # the reference at 0: −Md⁻¹F_e only
    if paper:
        h1 = h = forces[0] - ratio * a_prev
        e1 = e = a_prev + w_prev - models[0]
    else:
        fw = 0.5 * (forces[d] + forces[d + 1]) if settings.difference else forces[d]
        vw = 0.5 * (models[d] + models[d + 1]) if settings.difference else models[d]
        h1, h = _lowpass2(h1, h, fw - ratio * a_prev, settings.observer_gain)
        e1, e = _lowpass2(e1, e, a_prev + w_prev - vw, settings.imc_gain)
    v = v_d - e
    f = h + ratio * (v - beta * dxm - kappa * x)
    applied = f if d == 0 else forces[d - 1]
    acc = applied - contact * x
    rows = [x + dx * L + 0.5 * acc * L * L, dx + acc * L, x, dxm, h1, h, e1, e, f, *forces[:-1], v, *models[:-1]]
    return np.array(rows)


def estimator_spectral_radius(
    ratio: float, beta: float, kappa: float, period: float, settings: EstimatorSettings
) -> float:
    """max |eig| of the free-space `estimator_loop_matrix`: < 1 is stable."""
    return float(np.max(np.abs(np.linalg.eigvals(estimator_loop_matrix(ratio, beta, kappa, period, settings)))))


#: The largest M̄x/m searched for: beyond it the range is reported as open.
RATIO_CAP = 64.0
#: Bisection steps for an edge of a stable range: the edge to 2⁻²⁸ of its bracket (on a log
#: scale for `estimator_stable_ratios`: about 1e-7 of the ratio), far finer than any use of it.
EDGE_STEPS = 28


def ratio_map(build: Callable[[float], np.ndarray]) -> Callable[[float], np.ndarray]:
    """A loop matrix of the ratio r, `build(r)`, as A₀ + r·A₁ from two builds: every entry of
    these maps is affine in r (it scales the estimate's correction once), so a bisection over r
    builds the matrix twice, not at every step (equal to `build(r)` to rounding)."""
    a0 = build(0.0)
    a1 = build(1.0) - a0
    return lambda r: a0 + r * a1


@memoized(maxsize=64)
def estimator_stable_ratios(
    beta: float, kappa: float, period: float, settings: EstimatorSettings
) -> tuple[float, float]:
    """(r_min, r_max): the linearised free-space loop with this estimate is stable for
    r_min < M̄x/m < r_max (r_max = RATIO_CAP when it is stable up to it). Found by bisection
    from the stable ratio nearest 1 of a logarithmic scan; (1, 1) when none is stable."""

    at = ratio_map(lambda r: estimator_loop_matrix(r, beta, kappa, period, settings))

    def stable(r: float) -> bool:
        return float(np.max(np.abs(np.linalg.eigvals(at(r))))) < 1.0

    scan = sorted(np.geomspace(1e-3, RATIO_CAP, 61), key=lambda r: abs(math.log(r)))
    start = next((float(r) for r in scan if stable(float(r))), None)
    if start is None:
        return (1.0, 1.0)

    def edge(inside: float, outside: float) -> float:
        for _ in range(EDGE_STEPS):
            mid = math.sqrt(inside * outside)
            inside, outside = (mid, outside) if stable(mid) else (inside, mid)
        return inside

    top = RATIO_CAP if stable(RATIO_CAP) else edge(start, RATIO_CAP)
    return (edge(start, 1e-9), top)
