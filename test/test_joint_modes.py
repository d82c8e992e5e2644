"""The compiled algebra of stick–slip joint modes (imcic_ros/sim/urdf/joint_modes.py) and of
RK4's stages (imcic_ros/sim/urdf/joint_vectors.py), compiled and uncompiled, against numpy."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from imcic_ros.sim.urdf import joint_modes, joint_vectors
from imcic_ros.sim.urdf.joint_modes import BWD, FREE, FWD, STUCK


def spd(rng: np.random.Generator, n: int) -> np.ndarray:
    a = rng.normal(size=(n, n))
    return a @ a.T + n * np.eye(n)


@pytest.mark.parametrize("compiled", [True, False])
def test_a_mode_with_stuck_joints_solves_the_moving_block(compiled: bool) -> None:
    f = joint_modes.stuck_mode_dynamics if compiled else joint_modes.stuck_mode_dynamics.py_func
    rng = np.random.default_rng(0)
    for n in (1, 2, 6, 7):
        for stuck_count in range(n + 1):
            m, r, c = spd(rng, n), rng.normal(size=n) * 5.0, rng.normal(size=n)
            stuck = np.sort(rng.choice(n, stuck_count, replace=False)).astype(np.int64)
            move = np.setdiff1d(np.arange(n), stuck).astype(np.int64)
            acc, hold = f(m, r, c, move, stuck)
            want = np.zeros(n)
            if len(move):
                want[move] = np.linalg.solve(m[np.ix_(move, move)], r[move] - c[move])
            np.testing.assert_allclose(acc, want, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(hold[stuck], r[stuck] - m[np.ix_(stuck, move)] @ want[move], atol=1e-11)
            assert not hold[move].any() and not acc[stuck].any()
            # the moving joints' equations hold: M_ff q̈_f + M_fs·0 = r_f − c_f
            np.testing.assert_allclose((m @ acc)[move], (r - c)[move], atol=1e-11)


def consistent(m: np.ndarray, r: np.ndarray, c: np.ndarray, s: np.ndarray, rest: np.ndarray) -> bool:
    f = np.where((s == FWD) | (s == BWD), c * s, 0.0)
    move = np.flatnonzero(s != STUCK)
    acc = np.zeros(len(s))
    if len(move):
        acc[move] = np.linalg.solve(m[np.ix_(move, move)], (r - f)[move])
    hold = r - m @ acc
    return bool(np.all(np.where(s == STUCK, np.abs(hold) <= c, s * acc > 0.0) | ~rest))


@pytest.mark.parametrize("compiled", [True, False])
def test_the_modes_at_rest_are_the_consistent_combination(compiled: bool) -> None:
    """Brute force over every combination: `rest_modes` finds a consistent one whenever one
    exists (the unique one, for a positive definite M), from `initial_modes`' start."""
    initial = joint_modes.initial_modes if compiled else joint_modes.initial_modes.py_func
    search = joint_modes.rest_modes if compiled else joint_modes.rest_modes.py_func
    rng = np.random.default_rng(1)
    found = 0
    for _ in range(60):
        n = int(rng.integers(2, 6))
        m, c = spd(rng, n), rng.uniform(0.0, 3.0, n) * (rng.random(n) > 0.2)
        w = np.where(rng.random(n) < 0.6, 0.0, rng.normal(size=n))
        r = rng.normal(size=n) * 4.0
        s, rest, any_rest = initial(w, c > 0.0)
        np.testing.assert_array_equal(s, np.where(c == 0.0, FREE, np.where(w > 0, FWD, np.where(w < 0, BWD, STUCK))))
        np.testing.assert_array_equal(rest, (c > 0.0) & (w == 0.0))
        assert any_rest == bool(rest.any())
        if not any_rest:
            continue
        modes, acc, ok = search(m, r, c, s, rest)
        idx = np.flatnonzero(rest)
        options = []
        for combo in itertools.product((STUCK, FWD, BWD), repeat=len(idx)):
            trial = s.copy()
            trial[idx] = combo
            if consistent(m, r, c, trial, rest):
                options.append(tuple(trial))
        assert ok == bool(options)
        if ok:
            found += 1
            assert tuple(modes) in options and len(options) == 1
            np.testing.assert_array_equal(modes[~rest], s[~rest])
            want = joint_modes.stuck_mode_dynamics.py_func(
                m, r, np.where((modes == FWD) | (modes == BWD), c * modes, 0.0),
                np.flatnonzero(modes != STUCK), np.flatnonzero(modes == STUCK))[0]
            np.testing.assert_allclose(acc, want, rtol=1e-12, atol=1e-12)
    assert found > 20


@pytest.mark.parametrize("compiled", [True, False])
def test_the_joint_vector_arithmetic_is_numpys_to_the_bit(compiled: bool) -> None:
    """RK4's stages and end, the applied torque and the residual: numpy's expressions exactly."""
    f = {name: getattr(joint_vectors, name) for name in ("stage", "combine", "applied_torque", "residual")}
    if not compiled:
        f = {name: g.py_func for name, g in f.items()}
    rng = np.random.default_rng(2)
    for _ in range(200):
        q, w, v2, v3, v4, k1, k2, k3, k4, b, h_nl = (rng.normal(size=7) * 10.0 ** rng.uniform(-3, 3)
                                                     for _ in range(11))
        h = float(rng.uniform(1e-5, 1e-2))
        hh = 0.5 * h
        for got, want in zip(f["stage"](q, w, v2, k1, hh), (q + hh * v2, w + hh * k1)):
            np.testing.assert_array_equal(got, want)
        want_end = (q + h / 6.0 * (w + 2.0 * v2 + 2.0 * v3 + v4), w + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4))
        for got, want in zip(f["combine"](q, w, v2, v3, v4, k1, k2, k3, k4, h), want_end):
            np.testing.assert_array_equal(got, want)
        jp, fw = rng.normal(size=(6, 7))[:3], rng.normal(size=3) * 100.0
        u = (k1 - b * w) - jp.T @ fw
        np.testing.assert_array_equal(f["applied_torque"](k1, b, w, jp, fw), u)
        np.testing.assert_array_equal(f["residual"](k1, b, w, jp, fw, h_nl), u - h_nl)
