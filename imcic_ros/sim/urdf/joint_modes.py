"""The joint modes of stick–slip friction and their algebra, compiled with numba
(`integration.PlantDynamics` calls them; pinocchio gives M and h).

In a mode (each joint stuck, sliding forwards or backwards, or free when c = 0) a stuck joint
has q̈ = 0 and needs a holding torque, the others move:

    M_ff q̈_f = r_f − f_f,    hold_s = r_s − M_sf q̈_f

M (n, n) is the arm's mass matrix, r = u − h(q, q̇) every generalised force but the Coulomb
torque, f the sliding joints' Coulomb torques ±c (0 for the others), f the moving joints and
s the stuck ones; M_ff, symmetric positive definite, is solved by Cholesky. `rest_modes` finds
the modes of the joints at rest, the solution of the set-valued Coulomb law (a box
complementarity problem, unique for a positive definite M), by an active-set search with the
planar plant's enumeration as the fallback. On numpy's small arrays the numpy calls of these
lines cost about ten times their arithmetic, and they run four to six times per millisecond
in a mode with a stuck joint. Each function runs uncompiled through `.py_func` (the tests
cross-check them against numpy).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = [
    "BWD",
    "FREE",
    "FWD",
    "STUCK",
    "initial_modes",
    "rest_modes",
    "sliding_stopped",
    "slipping",
    "stuck_mode_dynamics",
]

Vec = NDArray[np.float64]
Ints = NDArray[np.int64]
Bools = NDArray[np.bool_]

#: Joint modes: sliding forwards / backwards (the sign of the Coulomb torque), stuck, or
#: free (a joint without Coulomb friction never sticks).
FWD, BWD, STUCK, FREE = 1, -1, 0, 2


@njit(cache=True)
def sliding_stopped(s: Ints, w: Vec) -> bool:  # pragma: no cover - compiled
    """Has a sliding joint of the modes s reached or passed zero velocity?"""
    for i in range(s.shape[0]):
        if (s[i] == FWD or s[i] == BWD) and s[i] * w[i] <= 0.0:
            return True
    return False


@njit(cache=True)
def slipping(s: Ints, hold: Vec, c: Vec) -> bool:  # pragma: no cover - compiled
    """Does a stuck joint of the modes s need more than its c to stay stuck?"""
    for i in range(s.shape[0]):
        if s[i] == STUCK and abs(hold[i]) > c[i]:
            return True
    return False


@njit(cache=True)
def _solve_spd(a: Vec, x: Vec) -> None:  # pragma: no cover - compiled; see .py_func
    """x ← a⁻¹ x for a symmetric positive definite a (k, k), its lower triangle overwritten by
    its Cholesky factor."""
    k = x.shape[0]
    for j in range(k):
        d = a[j, j]
        for p in range(j):
            d -= a[j, p] * a[j, p]
        d = math.sqrt(d)
        a[j, j] = d
        for i in range(j + 1, k):
            s = a[i, j]
            for p in range(j):
                s -= a[i, p] * a[j, p]
            a[i, j] = s / d
    for i in range(k):  # L y = x
        s = x[i]
        for p in range(i):
            s -= a[i, p] * x[p]
        x[i] = s / a[i, i]
    for i in range(k - 1, -1, -1):  # Lᵀ q̈ = y
        s = x[i]
        for p in range(i + 1, k):
            s -= a[p, i] * x[p]
        x[i] = s / a[i, i]


@njit(cache=True)
def stuck_mode_dynamics(m: Vec, r: Vec, f: Vec, move: Ints, stuck: Ints) -> tuple[Vec, Vec]:  # pragma: no cover
    """(q̈ (n,), holding torque (n,), N·m) of the mode whose moving joints are `move` and stuck
    ones `stuck` (indices); each zero where it does not apply."""
    n, k = r.shape[0], move.shape[0]
    acc, hold = np.zeros(n), np.zeros(n)
    if k == 1:
        i = move[0]
        acc[i] = (r[i] - f[i]) / m[i, i]
    elif k > 1:
        a, x = np.empty((k, k)), np.empty(k)
        for i in range(k):
            x[i] = r[move[i]] - f[move[i]]
            for j in range(i + 1):
                a[i, j] = m[move[i], move[j]]
        _solve_spd(a, x)
        for i in range(k):
            acc[move[i]] = x[i]
    for s_i in stuck:
        h = r[s_i]
        for j in move:
            h -= m[s_i, j] * acc[j]
        hold[s_i] = h
    return acc, hold


@njit(cache=True)
def _modes_dynamics(m: Vec, r: Vec, c: Vec, s: Ints) -> tuple[Vec, Vec]:  # pragma: no cover
    """`stuck_mode_dynamics` of the modes s (n,), coulomb c (n,)."""
    n = s.shape[0]
    f = np.zeros(n)
    n_stuck = 0
    for i in range(n):
        if s[i] == FWD or s[i] == BWD:
            f[i] = c[i] * s[i]
        elif s[i] == STUCK:
            n_stuck += 1
    move, stuck = np.empty(n - n_stuck, np.int64), np.empty(n_stuck, np.int64)
    a = b = 0
    for i in range(n):
        if s[i] == STUCK:
            stuck[b] = i
            b += 1
        else:
            move[a] = i
            a += 1
    return stuck_mode_dynamics(m, r, f, move, stuck)


@njit(cache=True)
def _consistent(s: Ints, c: Vec, acc: Vec, hold: Vec, rest: Bools) -> bool:  # pragma: no cover
    """Does every joint at rest's mode agree with the set-valued Coulomb law?"""
    for i in range(s.shape[0]):
        if rest[i] and not (abs(hold[i]) <= c[i] if s[i] == STUCK else s[i] * acc[i] > 0.0):
            return False
    return True


@njit(cache=True)
def initial_modes(w: Vec, sticky: Bools) -> tuple[Ints, Bools, bool]:  # pragma: no cover
    """(s, rest, any at rest): sliding joints keep their direction, joints without Coulomb
    friction are free, those at rest (q̇ = 0 exactly, with friction) are stuck for a start."""
    n = w.shape[0]
    s, rest = np.empty(n, np.int64), np.zeros(n, np.bool_)
    any_rest = False
    for i in range(n):
        if not sticky[i]:
            s[i] = FREE
        elif w[i] > 0.0:
            s[i] = FWD
        elif w[i] < 0.0:
            s[i] = BWD
        else:
            s[i] = STUCK
            rest[i] = True
            any_rest = True
    return s, rest, any_rest


@njit(cache=True)
def rest_modes(m: Vec, r: Vec, c: Vec, s: Ints, rest: Bools) -> tuple[Ints, Vec, bool]:  # pragma: no cover
    """(modes, q̈, found) for the joints at rest (`rest`) from the `initial_modes` s: from every
    joint at rest stuck, the worst violation flipped until none is left; else every combination
    of stuck / forwards / backwards in turn (the last joint at rest fastest). found: a
    consistent combination, whose q̈ is returned; False only at a boundary, by rounding: then
    each joint at rest is released towards its unbalanced torque r."""
    n = s.shape[0]
    trial = s.copy()
    n_rest = 0
    for i in range(n):
        n_rest += rest[i]
    for _ in range(3 * n_rest + 3):
        acc, hold = _modes_dynamics(m, r, c, trial)
        if _consistent(trial, c, acc, hold, rest):
            return trial, acc, True
        k, worst = -1, -np.inf
        for i in range(n):
            if rest[i]:
                e = abs(hold[i]) - c[i] if trial[i] == STUCK else -trial[i] * acc[i]
                if e > worst or k < 0:
                    k, worst = i, e
        if trial[k] == STUCK:
            trial[k] = FWD if hold[k] > 0.0 else BWD
        else:
            trial[k] = STUCK
    idx = np.flatnonzero(rest)
    choices = (STUCK, FWD, BWD)
    digits = np.zeros(idx.shape[0], np.int64)
    for _ in range(3 ** idx.shape[0]):
        for j in range(idx.shape[0]):
            trial[idx[j]] = choices[digits[j]]
        acc, hold = _modes_dynamics(m, r, c, trial)
        if _consistent(trial, c, acc, hold, rest):
            return trial, acc, True
        j = idx.shape[0] - 1
        while j >= 0:
            digits[j] += 1
            if digits[j] < 3:
                break
            digits[j] = 0
            j -= 1
    out = s.copy()
    for i in range(n):
        if rest[i] and abs(r[i]) > c[i]:
            out[i] = FWD if r[i] > 0.0 else BWD
    return out, np.zeros(n), False
