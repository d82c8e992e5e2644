"""The controller's per-step maths compiled with numba, for the compiled runner (`compiled.py`).

A SECOND IMPLEMENTATION, kept beside the first on purpose: the maths of record is in
imcic_ros/core (arm.py `task_kinematics` / `inverse_dynamics_floats`, trajectory.py
`MinimumJerkTrajectory.__call__`, laws/db_ic.py, laws/pb_ic.py, laws/im_ic.py, laws/imc_tde.py,
laws/tde_estimators.py), which the ROS nodes and the single-run runner use and which imports
numpy and the standard library only. Here each function is that code's arithmetic, operation for
operation in the same order (numba keeps IEEE semantics: no fast-math, no contraction into FMA),
so that a compiled run is the single-run runner's to the last bit; test/test_compiled.py pins the
two together on a spread of configurations. A change to a law's maths there must be made here too
(the test fails until it is).

What is not here stays in Python: validation, gains derived from parameters (`gains_of`), the
bumpless resets (step 0 of a compiled run is taken by the Python controller; a run that needs a
reset later, after a non-finite torque, is handed back to the single-run runner).

Law state and gains travel as float64 arrays indexed by the constants below (numba compiles one
signature for every law).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = [
    "DB_IC",
    "IMC_TDE",
    "IMC_TDE_MATCHED",
    "IM_IC",
    "PB_IC",
    "law_update",
    "reference",
    "task_kinematics",
]

# Law codes (`law_update`'s `law`): imc_tde's `paper` estimate and its two variants
# (delay_aware, observer: `MatchedEstimator`) are two code paths.
DB_IC, PB_IC, IM_IC, IMC_TDE, IMC_TDE_MATCHED = 0, 1, 2, 3, 4

# Gains `g` (float64 array): what every law reads from LawConfig, then each law's own.
G_L1, G_L2 = 0, 1  # the controller model's link lengths, m
G_A1, G_A2, G_A3, G_G1, G_G2 = 2, 3, 4, 5, 6  # its ArmModel.coefficients
G_B0, G_B1, G_K0, G_K1, G_IM0, G_IM1 = 7, 8, 9, 10, 11, 12  # Md⁻¹Bd, Md⁻¹Kd, Md⁻¹
G_PERIOD = 13  # control period L, s
G_KP0, G_KP1, G_KV0, G_KV1 = 14, 15, 16, 17  # pb_ic / im_ic inner loop
G_GM0, G_GM1 = 18, 19  # imc_tde effective g·M̄x
G_DELAY, G_DIFF, G_OBS, G_IMC = 20, 21, 22, 23  # EstimatorSettings
G_C0, G_C1, G_CV = 24, 25, 26  # tde.coulomb, tde.coulomb_velocity
N_GAINS = 27

# Law state `s` (float64 array): pb_ic's model; imc_tde's previous step; the matched estimate's
# low-passes and histories (forces then models, (d + 2) pairs each, newest first).
S_XR0, S_XR1, S_DXR0, S_DXR1, S_DDXR0, S_DDXR1, S_TPREV = 0, 1, 2, 3, 4, 5, 6
S_VP0, S_VP1, S_XP0, S_XP1, S_DXP0, S_DXP1, S_FP0, S_FP1 = 7, 8, 9, 10, 11, 12, 13, 14
S_J00, S_J01, S_J10, S_J11 = 15, 16, 17, 18
S_H0, S_H1, S_E0, S_E1, S_H10, S_H11, S_E10, S_E11 = 19, 20, 21, 22, 23, 24, 25, 26
S_FC0, S_FC1 = 27, 28
S_HIST = 29  # forces: S_HIST + 2j + i, models: S_HIST + 2(d + 2) + 2j + i


def state_size(delay_steps: int) -> int:
    """Length of the law state array for `tde.delay_steps` = d."""
    return S_HIST + 4 * (delay_steps + 2)


@njit(cache=True)
def task_kinematics(
    l1: float, l2: float, q1: float, q2: float, w1: float, w2: float
) -> tuple[float, float, float, float, float, float, float, float, float, float]:
    """`ArmModel.task_kinematics`: (x0, x1, ẋ0, ẋ1, j00, j01, j10, j11, J̇q̇0, J̇q̇1)."""
    q12, w12 = q1 + q2, w1 + w2
    c1, s1, c12, s12 = math.cos(q1), math.sin(q1), math.cos(q12), math.sin(q12)
    return (
        l1 * c1 + l2 * c12,
        l1 * s1 + l2 * s12,
        -l1 * s1 * w1 - l2 * s12 * w12,
        l1 * c1 * w1 + l2 * c12 * w12,
        -l1 * s1 - l2 * s12,
        -l2 * s12,
        l1 * c1 + l2 * c12,
        l2 * c12,
        -l1 * c1 * w1 * w1 - l2 * c12 * w12 * w12,
        -l1 * s1 * w1 * w1 - l2 * s12 * w12 * w12,
    )


@njit(cache=True)
def reference(times: np.ndarray, segments: np.ndarray, ends: np.ndarray, t: float, out: np.ndarray) -> None:
    """`MinimumJerkTrajectory.__call__` into out = (x_d, ẋ_d, ẍ_d) as 6 floats; `segments`
    (n − 1, 6) rows (t0, T, x0, y0, Δx, Δy), `ends` (x0, y0, x_end, y_end)."""
    n = times.shape[0]
    out[2:6] = 0.0
    if t <= times[0] or n == 1:
        out[0], out[1] = ends[0], ends[1]
        return
    if t >= times[n - 1]:
        out[0], out[1] = ends[2], ends[3]
        return
    i = 0  # bisect_right(times, t) − 1
    while i + 1 < n and times[i + 1] <= t:
        i += 1
    t0, T, x0, y0, ddx, ddy = (
        segments[i, 0],
        segments[i, 1],
        segments[i, 2],
        segments[i, 3],
        segments[i, 4],
        segments[i, 5],
    )
    tau = (t - t0) / T
    s = tau * tau * tau * (10.0 + tau * (-15.0 + 6.0 * tau))
    ds = 30.0 * tau * tau * (1.0 - tau) * (1.0 - tau) / T
    dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / (T * T)
    out[0], out[1] = x0 + s * ddx, y0 + s * ddy
    out[2], out[3] = ds * ddx, ds * ddy
    out[4], out[5] = dds * ddx, dds * ddy


@njit(cache=True)
def _model_based_torque(g: np.ndarray, m: np.ndarray, u0: float, u1: float) -> tuple[float, float]:
    """`laws.base.model_based_torque` with `ArmModel.inverse_dynamics_floats`; m is the
    measurement row (t, q, q̇, F_e, x, ẋ, J, J̇q̇) of `compiled.measure`."""
    j00, j01, j10, j11 = m[11], m[12], m[13], m[14]
    r0, r1 = u0 - m[15], u1 - m[16]
    det = j00 * j11 - j01 * j10
    if det == 0.0:
        return (math.nan, math.nan)
    qdd0, qdd1 = (j11 * r0 - j01 * r1) / det, (j00 * r1 - j10 * r0) / det
    q1, q2, w1, w2, f0, f1 = m[1], m[2], m[3], m[4], m[5], m[6]
    a1, a2, a3, g1, g2 = g[G_A1], g[G_A2], g[G_A3], g[G_G1], g[G_G2]
    c2, h = math.cos(q2), a3 * math.sin(q2)
    m12 = a2 + a3 * c2
    gc12 = g2 * math.cos(q1 + q2)
    t0 = (a1 + a2 + 2.0 * a3 * c2) * qdd0 + m12 * qdd1 - h * w2 * (2.0 * w1 + w2) + g1 * math.cos(q1) + gc12
    t1 = m12 * qdd0 + a2 * qdd1 + h * w1 * w1 + gc12
    return (t0 + f0 * j00 + f1 * j10, t1 + f0 * j01 + f1 * j11)


@njit(cache=True)
def _impedance_acceleration(
    g: np.ndarray, xd0: float, xd1: float, dxd0: float, dxd1: float, ddxd0: float, ddxd1: float,
    x0: float, x1: float, dx0: float, dx1: float, f0: float, f1: float,
) -> tuple[float, float]:  # fmt: skip
    """`db_ic.impedance_acceleration`, eq. (6)."""
    b0, b1, k0, k1, im0, im1 = g[G_B0], g[G_B1], g[G_K0], g[G_K1], g[G_IM0], g[G_IM1]
    return (
        ddxd0 + b0 * (dxd0 - dx0) + k0 * (xd0 - x0) - im0 * f0,
        ddxd1 + b1 * (dxd1 - dx1) + k1 * (xd1 - x1) - im1 * f1,
    )


@njit(cache=True)
def _elapsed(period: float, t: float, t_prev: float) -> float:
    """`laws.base.elapsed` (t_prev is never None after step 0)."""
    dt = t - t_prev
    return dt if dt > 0.0 and math.isfinite(dt) else period


@njit(cache=True)
def _lowpass2(first: float, second: float, raw: float, alpha: float) -> tuple[float, float]:
    """`tde_estimators._lowpass2`."""
    if alpha == 1.0:
        return raw, raw
    first += alpha * (raw - first)
    return first, second + alpha * (first - second)


@njit(cache=True)
def _coulomb_force(
    j00: float, j01: float, j10: float, j11: float, dxd0: float, dxd1: float, c0: float, c1: float, v: float
) -> tuple[float, float]:
    """`tde_estimators.coulomb_force`."""
    det = j00 * j11 - j01 * j10
    if det == 0.0:
        return (0.0, 0.0)
    qd0, qd1 = (j11 * dxd0 - j01 * dxd1) / det, (j00 * dxd1 - j10 * dxd0) / det
    t0, t1 = c0 * math.tanh(qd0 / v), c1 * math.tanh(qd1 / v)
    return ((j11 * t0 - j10 * t1) / det, (j00 * t1 - j01 * t0) / det)


@njit(cache=True)
def law_update(law: int, g: np.ndarray, s: np.ndarray, m: np.ndarray, r: np.ndarray) -> tuple[float, float]:
    """τ_k of the law's `update` for measurement row m and reference r (`reference`), its state s
    advanced in place."""
    xd0, xd1, dxd0, dxd1, ddxd0, ddxd1 = r[0], r[1], r[2], r[3], r[4], r[5]
    x0, x1, dx0, dx1, f0, f1 = m[7], m[8], m[9], m[10], m[5], m[6]
    if law == DB_IC:
        u0, u1 = _impedance_acceleration(g, xd0, xd1, dxd0, dxd1, ddxd0, ddxd1, x0, x1, dx0, dx1, f0, f1)
        return _model_based_torque(g, m, u0, u1)
    if law == IM_IC:
        L = g[G_PERIOD]
        a0, a1 = _impedance_acceleration(g, xd0, xd1, dxd0, dxd1, ddxd0, ddxd1, x0, x1, dx0, dx1, f0, f1)
        dxr0, dxr1 = dx0 + a0 * L, dx1 + a1 * L
        xr0, xr1 = x0 + dx0 * L + 0.5 * a0 * L * L, x1 + dx1 * L + 0.5 * a1 * L * L
        u0 = a0 + g[G_KV0] * (dxr0 - dx0) + g[G_KP0] * (xr0 - x0)  # pb_ic.inner_loop_acceleration
        u1 = a1 + g[G_KV1] * (dxr1 - dx1) + g[G_KP1] * (xr1 - x1)
        return _model_based_torque(g, m, u0, u1)
    t = m[0]
    if law == PB_IC:  # after its first update (taken in Python): no bumpless offset left
        xr0, xr1, dxr0, dxr1 = s[S_XR0], s[S_XR1], s[S_DXR0], s[S_DXR1]
        dt = _elapsed(g[G_PERIOD], t, s[S_TPREV])
        a0, a1 = s[S_DDXR0], s[S_DDXR1]
        xr0, xr1 = xr0 + dxr0 * dt + 0.5 * a0 * dt * dt, xr1 + dxr1 * dt + 0.5 * a1 * dt * dt
        dxr0, dxr1 = dxr0 + a0 * dt, dxr1 + a1 * dt
        ddxr0, ddxr1 = _impedance_acceleration(g, xd0, xd1, dxd0, dxd1, ddxd0, ddxd1, xr0, xr1, dxr0, dxr1, f0, f1)
        u0 = ddxr0 + g[G_KV0] * (dxr0 - dx0) + g[G_KP0] * (xr0 - x0)
        u1 = ddxr1 + g[G_KV1] * (dxr1 - dx1) + g[G_KP1] * (xr1 - x1)
        s[S_XR0], s[S_XR1], s[S_DXR0], s[S_DXR1] = xr0, xr1, dxr0, dxr1
        s[S_DDXR0], s[S_DDXR1], s[S_TPREV] = ddxr0, ddxr1, t
        return _model_based_torque(g, m, u0, u1)
    # imc_tde
    b = (g[G_B0], g[G_B1])
    k = (g[G_K0], g[G_K1])
    im = (g[G_IM0], g[G_IM1])
    gm = (g[G_GM0], g[G_GM1])
    xd, dxd, ddxd = (xd0, xd1), (dxd0, dxd1), (ddxd0, ddxd1)
    x, dx, fe = (x0, x1), (dx0, dx1), (f0, f1)
    x_p = (s[S_XP0], s[S_XP1])
    dx_p = (s[S_DXP0], s[S_DXP1])
    dt = _elapsed(g[G_PERIOD], t, s[S_TPREV])
    fu = np.empty(2)
    v = np.empty(2)
    if law == IMC_TDE:
        v_p = (s[S_VP0], s[S_VP1])
        f_p = (s[S_FP0], s[S_FP1])
        for i in range(2):
            a_prev = (dx[i] - dx_p[i]) / dt
            w_prev = b[i] * dx_p[i] + k[i] * x_p[i]
            w = b[i] * dx[i] + k[i] * x[i]
            v[i] = ddxd[i] + b[i] * dxd[i] + k[i] * xd[i] - im[i] * fe[i] - (a_prev + w_prev) + v_p[i]  # (45)
            u = v[i] - w  # (27)
            fu[i] = f_p[i] + gm[i] * (u - a_prev)  # (33), (43)
            # (the estimate ĥ, e kept for a switch of estimator: a compiled run never switches)
        s[S_VP0], s[S_VP1], s[S_FP0], s[S_FP1] = v[0], v[1], fu[0], fu[1]
    else:  # delay_aware / observer: `ImcTde._update_matched` with `MatchedEstimator`
        d = int(g[G_DELAY])
        diff = g[G_DIFF] != 0.0
        nh = d + 2
        models = S_HIST + 2 * nh
        c0, c1 = g[G_C0], g[G_C1]
        fc0, fc1 = 0.0, 0.0
        if c0 or c1:
            fc0, fc1 = _coulomb_force(m[11], m[12], m[13], m[14], dxd0, dxd1, c0, c1, g[G_CV])
        h = np.empty(2)
        e = np.empty(2)
        for i in range(2):
            a_prev = (dx[i] - dx_p[i]) / dt
            w_prev = b[i] * dx_p[i] + k[i] * x_p[i]
            if diff:
                fw = 0.5 * (s[S_HIST + 2 * d + i] + s[S_HIST + 2 * (d + 1) + i])
                vw = 0.5 * (s[models + 2 * d + i] + s[models + 2 * (d + 1) + i])
            else:
                fw = s[S_HIST + 2 * d + i]
                vw = s[models + 2 * d + i]
            h_raw = fw - gm[i] * a_prev  # (24), the force that acted
            e_raw = a_prev + w_prev - vw  # x − x_m of (30), the model that acted
            s[S_H10 + i], h[i] = _lowpass2(s[S_H10 + i], s[S_H0 + i], h_raw, g[G_OBS])
            s[S_E10 + i], e[i] = _lowpass2(s[S_E10 + i], s[S_E0 + i], e_raw, g[G_IMC])
            v[i] = ddxd[i] + b[i] * dxd[i] + k[i] * xd[i] - im[i] * fe[i] - e[i]  # (45)
            u = v[i] - (b[i] * dx[i] + k[i] * x[i])  # (27)
            fu[i] = h[i] + gm[i] * u  # (33)
        for j in range(nh - 1, 0, -1):  # push: newest first
            for i in range(2):
                s[S_HIST + 2 * j + i] = s[S_HIST + 2 * (j - 1) + i]
                s[models + 2 * j + i] = s[models + 2 * (j - 1) + i]
        for i in range(2):
            s[S_HIST + i], s[models + i] = fu[i], v[i]
            s[S_H0 + i], s[S_E0 + i] = h[i], e[i]
            s[S_VP0 + i] = v[i]
        fu[0], fu[1] = fu[0] + fc0, fu[1] + fc1
        s[S_FP0], s[S_FP1], s[S_FC0], s[S_FC1] = fu[0], fu[1], fc0, fc1
    s[S_XP0], s[S_XP1], s[S_DXP0], s[S_DXP1], s[S_TPREV] = x0, x1, dx0, dx1, t
    s[S_J00], s[S_J01], s[S_J10], s[S_J11] = m[11], m[12], m[13], m[14]
    j00, j01, j10, j11 = m[11], m[12], m[13], m[14]
    return (j00 * fu[0] + j10 * fu[1], j01 * fu[0] + j11 * fu[1])  # τ = Jᵀ F_u


@njit(cache=True)
def law_applied(law: int, g: np.ndarray, s: np.ndarray, t0: float, t1: float) -> None:
    """The law's `applied` (saturation): imc_tde keeps F_u = J⁻ᵀ τ (`arm.solve2`); the others
    keep nothing."""
    if law != IMC_TDE and law != IMC_TDE_MATCHED:
        return
    a00, a01, a10, a11 = s[S_J00], s[S_J10], s[S_J01], s[S_J11]  # Jᵀ
    det = a00 * a11 - a01 * a10
    if det == 0.0:
        f0, f1 = math.nan, math.nan
    else:
        f0, f1 = (a11 * t0 - a01 * t1) / det, (a00 * t1 - a10 * t0) / det
    s[S_FP0], s[S_FP1] = f0, f1
    if law == IMC_TDE_MATCHED:
        s[S_HIST], s[S_HIST + 1] = f0 - s[S_FC0], f1 - s[S_FC1]
