"""σ and the report figures from arrays, on signals whose answers are known."""

from __future__ import annotations

import numpy as np
import pytest

from imcic_ros.analysis import Samples, analyze, contact_intervals
from imcic_ros.errors import AnalysisError
from imcic_ros.impedance import Impedance, impedance_error


def _samples(t: np.ndarray, x: np.ndarray, dx: np.ndarray, fe: np.ndarray, xd: np.ndarray | None = None) -> Samples:
    z = np.zeros_like(x)
    return Samples(t, x, dx, fe, x.copy() if xd is None else xd, z, z)


def test_sigma_vanishes_on_an_exact_mass_spring_damper_response() -> None:
    imp = Impedance()
    m, b, k = 20.0, 900.0, 400.0
    r1, r2 = np.roots([m, b, k])
    t = np.arange(0.0, 3.0, 1e-3)
    e = 0.01 * (r2 * np.exp(r1 * t) - r1 * np.exp(r2 * t)) / (r2 - r1)  # e = x_d − x, e(0) = 1 cm
    de = 0.01 * r1 * r2 * (np.exp(r1 * t) - np.exp(r2 * t)) / (r2 - r1)
    xd = np.column_stack([np.full_like(t, 0.3), np.full_like(t, 0.26)])
    x = xd - np.column_stack([np.zeros_like(t), e])
    dx = -np.column_stack([np.zeros_like(t), de])
    s = _samples(t, x, dx, np.zeros_like(x), xd)
    sigma = s.sigma(imp)
    assert np.max(np.abs(sigma[5:])) < 1e-3 * k * 0.01  # numerical differentiation only


def test_impedance_error_is_eq_46() -> None:
    imp = Impedance((2.0, 3.0), (5.0, 7.0), (11.0, 13.0))
    got = impedance_error(imp, [1, 1], [1, 1], [1, 1], [0, 0], [0, 0], [0, 0], [1, 2])
    np.testing.assert_allclose(got, [2 + 5 + 11 - 1, 3 + 7 + 13 - 2])


def test_report_finds_contact_phases_force_and_losses() -> None:
    t = np.arange(0.0, 20.0, 1e-3)
    contact = ((t >= 4.0) & (t < 9.0)) | ((t >= 10.0) & (t < 16.0))
    fy = np.where(contact, 12.0, 0.0)
    fy[(t >= 4.0) & (t < 4.1)] = 80.0
    x = np.zeros((len(t), 2))
    xd = x.copy()
    xd[t < 4.0, 0] = 0.002  # 2 mm off in free space
    s = _samples(t, x, np.zeros_like(x), np.column_stack([np.zeros_like(t), fy]), xd)
    r = analyze(s, Impedance(), {"law": "imc_tde", "payload_mass": 0.0})
    assert r["law"] == "imc_tde" and r["samples"] == len(t)
    assert r["first_contact_s"] == pytest.approx(4.0)
    assert r["max_free_deviation_mm"] == pytest.approx(2.0)
    assert r["impact_force_n"] == pytest.approx(80.0)
    assert r["contact_lost_s"] == pytest.approx(1.0, abs=2e-3)
    assert r["contact_intervals"] == [
        (pytest.approx(4.0), pytest.approx(8.999)),
        (pytest.approx(10.0), pytest.approx(15.999)),
    ]
    assert r["sigma"]["free"]["max"][0] == pytest.approx(400.0 * 0.002)
    assert r["duration_s"] == pytest.approx(20.0)
    for phase in ("free", "impact", "contact"):
        assert len(r["sigma"][phase]["rms"]) == 2


def test_run_without_contact_reports_none_for_contact_figures() -> None:
    t = np.arange(0.0, 1.0, 1e-3)
    x = np.zeros((len(t), 2))
    r = analyze(_samples(t, x, x.copy(), x.copy()), Impedance())
    assert r["first_contact_s"] is None and r["impact_force_n"] is None
    assert r["sigma"]["impact"] == {"rms": None, "max": None}


def test_contact_intervals_of_a_mask() -> None:
    t = np.arange(10.0)
    mask = np.array([0, 1, 1, 0, 0, 1, 0, 1, 1, 1], dtype=bool)
    assert contact_intervals(t, mask) == [(1.0, 2.0), (5.0, 5.0), (7.0, 9.0)]


def test_malformed_samples_raise_analysis_error() -> None:
    t = np.arange(0.0, 1.0, 0.1)
    x = np.zeros((len(t), 2))
    with pytest.raises(AnalysisError, match="shape"):
        _samples(t, x[:, :1], x, x)
    with pytest.raises(AnalysisError, match="at least 3"):
        _samples(t[:2], x[:2], x[:2], x[:2])
    with pytest.raises(AnalysisError, match="increasing"):
        _samples(t[::-1].copy(), x, x, x)
