"""The arithmetic on joint vectors of one period, compiled with numba: the generalised forces
on the arm and the stages of a classical RK4 step. Between them `integration.PlantDynamics`
calls pinocchio, and on numpy's small arrays these lines (some forty numpy operations a
period) cost about as much as the dynamics. Each is numpy's expression, operation for
operation in the same order (no fused multiply–add), so the results are numpy's to the bit;
the functions run uncompiled through `.py_func`.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = ["applied_torque", "combine", "residual", "stage"]

Vec = NDArray[np.float64]


@njit(cache=True)
def applied_torque(tau: Vec, b: Vec, w: Vec, jp: Vec, fw: Vec) -> Vec:  # pragma: no cover - compiled
    """u = τ − b·q̇ − J_pᵀ F_e (n,), N·m: τ the command, b the viscous friction (n,), J_p (3, n)
    the tool's position Jacobian, F_e (3,) N the tool's force on the wall (numpy's
    `(tau - b * w) - jp.T @ fw`)."""
    n = tau.shape[0]
    u = np.empty(n)
    for i in range(n):
        u[i] = (tau[i] - b[i] * w[i]) - (jp[0, i] * fw[0] + jp[1, i] * fw[1] + jp[2, i] * fw[2])
    return u


@njit(cache=True)
def residual(tau: Vec, b: Vec, w: Vec, jp: Vec, fw: Vec, h: Vec) -> Vec:  # pragma: no cover - compiled
    """r = u − h (n,): `applied_torque` less h = C q̇ + g, every generalised force but the
    Coulomb torque."""
    n = tau.shape[0]
    r = np.empty(n)
    for i in range(n):
        r[i] = ((tau[i] - b[i] * w[i]) - (jp[0, i] * fw[0] + jp[1, i] * fw[1] + jp[2, i] * fw[2])) - h[i]
    return r


@njit(cache=True)
def stage(q: Vec, w: Vec, v: Vec, k: Vec, a: float) -> tuple[Vec, Vec]:  # pragma: no cover - compiled
    """(q + a·v, q̇ + a·k): the state at which RK4 evaluates its next stage."""
    n = q.shape[0]
    q_s, w_s = np.empty(n), np.empty(n)
    for i in range(n):
        q_s[i] = q[i] + a * v[i]
        w_s[i] = w[i] + a * k[i]
    return q_s, w_s


@njit(cache=True)
def combine(
    q: Vec, w: Vec, v2: Vec, v3: Vec, v4: Vec, k1: Vec, k2: Vec, k3: Vec, k4: Vec, h: float
) -> tuple[Vec, Vec]:  # pragma: no cover - compiled
    """The step's end (q, q̇): q + h/6 (q̇ + 2 v₂ + 2 v₃ + v₄), q̇ + h/6 (k₁ + 2 k₂ + 2 k₃ + k₄)."""
    n = q.shape[0]
    h6 = h / 6.0
    q_n, w_n = np.empty(n), np.empty(n)
    for i in range(n):
        q_n[i] = q[i] + h6 * (w[i] + 2.0 * v2[i] + 2.0 * v3[i] + v4[i])
        w_n[i] = w[i] + h6 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    return q_n, w_n
