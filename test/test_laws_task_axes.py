"""The laws on any number of task axes (core/laws): the proposed law on a 3-D task, checked
against the physics of a point mass pressed against a plane, and the Jacobian maps it uses
(τ = Jᵀ F, and F from τ on a square or a redundant J). On the planar arm's two axes the same
code is the one the paper's runs use (test_laws.py, test_compiled.py pin it there)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from imcic_ros.core.controller import ImpedanceController
from imcic_ros.core.impedance import Impedance, impedance_error
from imcic_ros.core.laws import DbIc, ImcTde, LawConfig
from imcic_ros.core.laws.base import ArmState, task_force, transpose_times
from imcic_ros.core.laws.imc_tde import stable_mass_ratios
from imcic_ros.core.profiles import PAPER_CONTROLLER
from imcic_ros.core.trajectory import ReferencePoint
from imcic_ros.errors import ParameterError, UnstableGainError

PERIOD = 1e-3  # s
MASS = 4.0  # kg, the point mass on every axis
WALL_STIFFNESS = 1.5e5  # N/m, the plane z = 0 (the tool below it presses it)
IMPEDANCE = Impedance((20.0,) * 3, (900.0,) * 3, (400.0,) * 3)
IDENTITY = tuple(tuple(float(i == j) for j in range(3)) for i in range(3))


def _config(mbar: float, axes: int = 3) -> LawConfig:
    paper = ImpedanceController(PAPER_CONTROLLER).settings.law_config
    imp = Impedance((20.0,) * axes, (900.0,) * axes, (400.0,) * axes)
    return LawConfig(imp, paper.model, PERIOD, (MASS, MASS), {**paper.gains, "tde.mbar": [mbar] * axes})


def _quintic(p0: np.ndarray, p1: np.ndarray, t0: float, t1: float, t: float) -> ReferencePoint:
    """Minimum-jerk from p0 to p1 over [t0, t1] (zero velocity and acceleration at both ends)."""
    T = t1 - t0
    s = min(max((t - t0) / T, 0.0), 1.0)
    d = p1 - p0
    pos = p0 + d * (10 * s**3 - 15 * s**4 + 6 * s**5)
    vel = d * (30 * s**2 - 60 * s**3 + 30 * s**4) / T if 0.0 < s < 1.0 else 0.0 * d
    acc = d * (60 * s - 180 * s**2 + 120 * s**3) / T**2 if 0.0 < s < 1.0 else 0.0 * d
    return ReferencePoint(tuple(pos), tuple(vel), tuple(acc))


def _reference(t: float) -> ReferencePoint:
    """Free motion 0-2 s, down through the plane to 0.03 m below it 2-4 s, hold to 6 s."""
    a, b, c = np.array([0.0, 0.0, 0.10]), np.array([0.20, 0.10, 0.10]), np.array([0.20, 0.10, -0.03])
    return _quintic(a, b, 0.0, 2.0, t) if t < 2.0 else _quintic(b, c, 2.0, 4.0, t)


def _run(law: ImcTde, seconds: float = 6.0) -> dict[str, np.ndarray]:
    """The law on a 3-D point mass (J = I) against the plane; ideal sensors, force held over L."""
    x, dx = np.array([0.0, 0.0, 0.10]), np.zeros(3)
    ts, xs, dxs, fes, refs = [], [], [], [], []
    for k in range(round(seconds / PERIOD) + 1):
        t = k * PERIOD
        fe = np.array([0.0, 0.0, WALL_STIFFNESS * x[2] if x[2] < 0.0 else 0.0])  # the tool on the plane
        state = ArmState(t, tuple(x), tuple(dx), tuple(fe), tuple(x), tuple(dx), IDENTITY, (0.0, 0.0, 0.0))
        if k == 0:
            law.reset(state, (0.0, 0.0, 0.0))
        ref = _reference(t)
        tau = np.array(law.update(state, ref))
        ts.append(t), xs.append(x.copy()), dxs.append(dx.copy()), fes.append(fe), refs.append(ref)
        # One period at this force, in 100 substeps (the contact force changes within it).
        for _ in range(100):
            h = PERIOD / 100
            f = np.array([0.0, 0.0, WALL_STIFFNESS * x[2] if x[2] < 0.0 else 0.0])
            a = (tau - f) / MASS
            x, dx = x + dx * h + 0.5 * a * h * h, dx + a * h
    out = {k: np.array(v) for k, v in (("t", ts), ("x", xs), ("dx", dxs), ("fe", fes))}
    out["xd"] = np.array([r.x for r in refs])
    out["dxd"] = np.array([r.dx for r in refs])
    out["ddxd"] = np.array([r.ddx for r in refs])
    return out


def test_the_proposed_law_realises_the_impedance_on_a_3d_task_in_free_space_and_against_a_plane() -> None:
    law = ImcTde(_config(mbar=3.0))
    run = _run(law)
    t, x, xd, fe = run["t"], run["x"], run["xd"], run["fe"]
    free = t < 2.9  # before the tool reaches the plane
    assert np.all(fe[free] == 0.0)
    deviation = np.linalg.norm(x[free] - xd[free], axis=1).max()
    assert deviation < 1e-4, f"free-space deviation {1e3 * deviation:.4f} mm"
    # At rest against the plane the impedance's equilibrium: Kd (x_d − x) = F_e, F_e = Ke z.
    rest = t > 5.5
    z_expected = 400.0 * -0.03 / (400.0 + WALL_STIFFNESS)
    np.testing.assert_allclose(fe[rest, 2], WALL_STIFFNESS * z_expected, rtol=1e-3)
    np.testing.assert_allclose(x[rest, :2], xd[rest, :2], atol=1e-6)
    # σ of eq. (46) on all three axes, with ẍ from the sampled velocity.
    ddx = np.gradient(run["dx"], PERIOD, axis=0)
    sigma = impedance_error(IMPEDANCE, xd, run["dxd"], run["ddxd"], x, run["dx"], ddx, fe)
    assert sigma.shape == (len(t), 3)
    assert np.abs(sigma[rest]).max() < 0.05 * abs(WALL_STIFFNESS * z_expected)


def test_the_stability_window_holds_per_task_axis() -> None:
    r_lo, r_hi = stable_mass_ratios(900.0 / 20.0, 400.0 / 20.0, PERIOD)
    ImcTde.check(_config(mbar=0.9 * r_hi * MASS))
    ImcTde.check(_config(mbar=1.1 * r_lo * MASS))
    for outside in (1.1 * r_hi * MASS, 0.9 * r_lo * MASS):
        with pytest.raises(UnstableGainError, match=r"tde\.mbar"):
            ImcTde.check(_config(mbar=outside))
    # One value per task axis: three on a 3-D task, refused with two.
    paper = ImcTde.gains_of(_config(mbar=3.0)).mbar
    assert paper == (3.0, 3.0, 3.0)
    bad = _config(mbar=3.0)
    bad = LawConfig(bad.impedance, bad.model, PERIOD, (MASS, MASS), {**bad.gains, "tde.mbar": [3.0, 3.0]})
    with pytest.raises(ParameterError, match=r"tde\.mbar"):
        ImcTde.check(bad)


def test_the_model_based_laws_say_they_run_on_the_planar_arms_two_axes() -> None:
    with pytest.raises(ParameterError, match=r"planar arm's 2 task axes.*use imc_tde"):
        DbIc.check(_config(mbar=3.0))


def test_joint_torques_and_task_forces_map_through_the_jacobian_of_any_shape() -> None:
    rng = np.random.default_rng(7)
    for m, n in ((2, 2), (3, 3), (3, 7), (6, 7)):
        jac = rng.normal(size=(m, n))
        f = rng.normal(size=m)
        rows = tuple(tuple(float(v) for v in row) for row in jac)
        tau = transpose_times(rows, tuple(f))
        np.testing.assert_allclose(tau, jac.T @ f, rtol=1e-12, atol=1e-12)
        # The force back from Jᵀ F: exact for square J, and for n > m the F whose Jᵀ F is τ.
        np.testing.assert_allclose(task_force(rows, tau), f, rtol=1e-9, atol=1e-9)
        # A torque with a null-space part: that part is left out (Jᵀ F is τ's projection).
        if n > m:
            null = np.linalg.svd(jac)[2][m:].T @ rng.normal(size=n - m)  # J null = 0
            back = np.array(task_force(rows, tuple(jac.T @ f + null)))
            np.testing.assert_allclose(back, f, rtol=1e-9, atol=1e-9)
    singular = ((1.0, 2.0, 3.0), (2.0, 4.0, 6.0), (0.0, 1.0, 0.0))
    assert all(math.isnan(v) for v in task_force(singular, (1.0, 0.0, 0.0)))
