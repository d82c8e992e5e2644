"""σ and the report figures from arrays, on signals whose answers are known: ideal and noisy
force, the task's windows from its knots, σ from the truth."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from imcic_ros.analysis import (
    DEFAULT_TASK_WINDOWS,
    PHASES,
    ByPhase,
    PhaseStats,
    Report,
    Samples,
    TaskWindows,
    analyze,
    contact_intervals,
    contact_threshold_from,
    default_contact_threshold,
    task_windows,
    task_windows_from,
)
from imcic_ros.core.impedance import Impedance, impedance_error
from imcic_ros.errors import AnalysisError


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
    r = replace(analyze(s, Impedance()), law="imc_tde", payload_mass=0.0)
    assert r.law == "imc_tde" and r.samples == len(t)
    assert r.first_contact_s == pytest.approx(4.0)
    assert r.max_free_deviation_mm == pytest.approx(2.0)
    assert r.impact_force_n == pytest.approx(80.0)
    assert r.contact_lost_s == pytest.approx(1.0, abs=2e-3)
    assert r.contact_intervals == (
        (pytest.approx(4.0), pytest.approx(8.999)),
        (pytest.approx(10.0), pytest.approx(15.999)),
    )
    assert r.sigma.free.max is not None and r.sigma.free.max[0] == pytest.approx(400.0 * 0.002)
    assert r.duration_s == pytest.approx(20.0)
    for phase in ("free", "impact", "contact"):
        rms = r.sigma[phase].rms
        assert rms is not None and len(rms) == 2


def test_run_without_contact_reports_none_for_contact_figures() -> None:
    t = np.arange(0.0, 1.0, 1e-3)
    x = np.zeros((len(t), 2))
    r = analyze(_samples(t, x, x.copy(), x.copy()), Impedance())
    assert r.first_contact_s is None and r.impact_force_n is None
    assert r.sigma.impact == PhaseStats(rms=None, max=None)
    assert r.to_json()["sigma"]["impact"] == {"rms": None, "max": None}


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


# --- realistic signals: noisy force, the task's own windows, the truth --------------------------

TASK = dict(
    times=(0.0, 1.0, 5.0, 6.0, 15.0, 16.0, 19.0, 20.0),
    xs=(0.30, 0.30, 0.30, 0.30, -0.10, -0.10, -0.10, -0.10),
    ys=(0.25, 0.25, 0.48, 0.48, 0.48, 0.48, 0.25, 0.25),
)


def _contact_run(seed: int, noise: float, resolution: float, t_on: float = 3.9) -> tuple[Samples, Samples]:
    """(measured, true): F_e,y rises at 7.5 N/ms from t_on to 20 N, is held to 17 s, then 0;
    the measurement adds Gaussian noise of std `noise` N and rounds to `resolution` N."""
    t = np.arange(0.0, 20.0, 1e-3)
    fy = np.clip(7500.0 * (t - t_on), 0.0, 20.0)
    fy[t >= 17.0] = 0.0
    f_true = np.column_stack([np.zeros_like(t), fy])
    rng = np.random.default_rng(seed)
    f_meas = f_true + rng.normal(0.0, noise, f_true.shape)
    if resolution > 0.0:
        f_meas = np.round(f_meas / resolution) * resolution
    x = np.zeros((len(t), 2))
    return _samples(t, x, x.copy(), f_meas), _samples(t, x, x.copy(), f_true)


def test_default_contact_threshold_is_five_noise_stds_plus_one_resolution_step() -> None:
    assert default_contact_threshold(0.0, 0.0) == 0.0
    assert default_contact_threshold(0.5, 0.125) == pytest.approx(2.625)
    assert contact_threshold_from({"noise.force": 0.5}) == pytest.approx(2.5)
    assert contact_threshold_from({"noise.force": 0.5, "sensors.force_resolution": 0.125}) == pytest.approx(2.625)
    with pytest.raises(AnalysisError, match="noise_force"):
        default_contact_threshold(-1.0, 0.0)


@pytest.mark.parametrize("seed", range(5))
def test_noisy_force_finds_the_real_first_contact_with_the_default_threshold(seed: int) -> None:
    measured, _ = _contact_run(seed, noise=0.5, resolution=0.125)
    threshold = default_contact_threshold(0.5, 0.125)
    r = analyze(measured, Impedance(), contact_threshold=threshold)
    assert r.contact_threshold_n == pytest.approx(2.625)
    assert r.first_contact_s == pytest.approx(3.9, abs=3e-3)
    assert len(r.contact_intervals) == 1 and r.contact_lost_s == 0.0
    naive = analyze(measured, Impedance(), contact_threshold=0.0)
    assert naive.first_contact_s is not None and naive.first_contact_s < 0.01  # noise taken for contact at once
    assert naive.contact_threshold_n == 0.0 and len(naive.contact_intervals) > 100


def test_ideal_force_keeps_todays_first_contact() -> None:
    _, true = _contact_run(0, noise=0.0, resolution=0.0, t_on=3.9004)
    r = analyze(true, Impedance(), contact_threshold=default_contact_threshold(0.0, 0.0))
    assert r.first_contact_s == pytest.approx(3.901)  # the first sample with F_e,y > 0


def test_task_windows_of_the_default_task() -> None:
    w = task_windows(TASK["times"], TASK["xs"], TASK["ys"], 0.45)
    assert w == TaskWindows(5.0, 6.0, 15.0, 16.0)
    assert w.rest == [(5.0, 6.0), (15.0, 16.0)] and w.slide == (6.0, 15.0)
    assert DEFAULT_TASK_WINDOWS == w  # from the parameter defaults


def test_task_windows_follow_shifted_knots_and_a_different_slide() -> None:
    shifted = [t + 2.0 for t in TASK["times"]]
    assert task_windows(shifted, TASK["xs"], TASK["ys"], 0.45) == TaskWindows(7.0, 8.0, 17.0, 18.0)
    # press at 2 s, slide 4-7 s, hold, slide 8-10 s, hold, leave at 11 s: one slide from 4 to 10 s
    times = (0.0, 2.0, 4.0, 7.0, 8.0, 10.0, 11.0, 14.0)
    xs = (0.3, 0.3, 0.3, 0.1, 0.1, -0.1, -0.1, -0.1)
    ys = (0.25, 0.48, 0.48, 0.48, 0.48, 0.48, 0.48, 0.25)
    assert task_windows(times, xs, ys, 0.45) == TaskWindows(2.0, 4.0, 10.0, 11.0)
    # a wall at 0.47: the knots at 0.48 are still beyond it; at 0.5 none is
    assert task_windows(times, xs, ys, 0.47) == TaskWindows(2.0, 4.0, 10.0, 11.0)
    assert task_windows(times, xs, ys, 0.5) is None
    # press and hold without sliding: all rest, an empty slide at the retract
    assert task_windows((0.0, 1.0, 2.0, 3.0), (0.3,) * 4, (0.25, 0.48, 0.48, 0.25), 0.45) == TaskWindows(
        1.0, 2.0, 2.0, 2.0
    )
    assert task_windows_from(
        {"trajectory.times": shifted, "trajectory.x": TASK["xs"], "trajectory.y": TASK["ys"]}, {"wall.y": 0.45}
    ) == TaskWindows(7.0, 8.0, 17.0, 18.0)
    with pytest.raises(AnalysisError, match="one length"):
        task_windows((0.0, 1.0), (0.3,), (0.25, 0.48), 0.45)
    with pytest.raises(AnalysisError, match="increasing"):
        task_windows((0.0, 0.0), (0.3, 0.3), (0.25, 0.48), 0.45)


def _region_run(windows: TaskWindows) -> tuple[Samples, float]:
    """A run in contact from 3 s to the end whose x error is 1 mm in the first rest window,
    2 mm in the slide, 3 mm in the second rest window and 0 elsewhere: σ_x = Kd·error tells
    which samples a phase holds."""
    t = np.arange(0.0, 20.0, 1e-3)
    err = np.zeros_like(t)
    err[(t >= windows.approach_end) & (t < windows.slide_start)] = 1e-3
    err[(t >= windows.slide_start) & (t < windows.slide_end)] = 2e-3
    err[(t >= windows.slide_end) & (t < windows.retract_start)] = 3e-3
    x = np.zeros((len(t), 2))
    xd = np.column_stack([err, np.zeros_like(t)])
    fy = np.where(t >= 3.0, 10.0, 0.0)
    return _samples(t, x, x.copy(), np.column_stack([np.zeros_like(t), fy]), xd), 3.0


@pytest.mark.parametrize(
    "windows", [TaskWindows(5.0, 6.0, 15.0, 16.0), TaskWindows(7.0, 8.0, 17.0, 18.0), TaskWindows(4.0, 6.5, 9.0, 12.0)]
)
def test_rest_and_slide_phases_hold_exactly_their_samples(windows: TaskWindows) -> None:
    s, t_c = _region_run(windows)
    r = analyze(s, Impedance(), windows=windows)
    kd = 400.0
    assert r.phases.rest == (
        (windows.approach_end, windows.slide_start),
        (windows.slide_end, windows.retract_start),
    )
    assert r.phases.slide == ((windows.slide_start, windows.slide_end),)
    assert r.phases.contact == ((pytest.approx(t_c + 0.5), windows.slide_end),)
    assert r.phases.free == ((0.0, t_c),) and r.phases.impact == ((t_c, t_c + 0.5),)
    # Slide: every sample at 2 mm and none other (one sample of 0 or 3 mm would move the RMS).
    slide, rest = r.sigma.slide, r.sigma.rest
    assert slide.rms is not None and slide.rms[0] == pytest.approx(kd * 2e-3, rel=1e-9)
    assert slide.max is not None and slide.max[0] == pytest.approx(kd * 2e-3, rel=1e-9)
    # Rest: the two windows' samples, 1 mm and 3 mm, in their exact numbers.
    n1 = round((windows.slide_start - windows.approach_end) * 1e3)
    n3 = round((windows.retract_start - windows.slide_end) * 1e3)
    rms = kd * np.sqrt((n1 * 1e-6 + n3 * 9e-6) / (n1 + n3))
    assert rest.rms is not None and rest.rms[0] == pytest.approx(rms, rel=1e-9)
    assert rest.max is not None and rest.max[0] == pytest.approx(kd * 3e-3, rel=1e-9)
    assert r.task_windows == windows
    assert r.to_json()["task_windows"] == {
        "approach_end": windows.approach_end,
        "slide_start": windows.slide_start,
        "slide_end": windows.slide_end,
        "retract_start": windows.retract_start,
    }
    assert r.to_json()["phases"]["slide"] == [[windows.slide_start, windows.slide_end]]
    assert tuple(r.sigma) == tuple(r.to_json()["sigma"]) == PHASES == ("free", "impact", "contact", "rest", "slide")


def test_contact_lost_is_measured_over_the_tasks_slide() -> None:
    t = np.arange(0.0, 20.0, 1e-3)
    fy = np.where((t >= 4.0) & ~((t >= 7.0) & (t < 7.5)) & ~((t >= 9.0) & (t < 9.25)), 10.0, 0.0)
    x = np.zeros((len(t), 2))
    s = _samples(t, x, x.copy(), np.column_stack([np.zeros_like(t), fy]))
    assert analyze(s, Impedance()).contact_lost_s == pytest.approx(0.75)  # slide 6–15 s
    assert analyze(s, Impedance(), windows=TaskWindows(5.0, 8.0, 12.0, 13.0)).contact_lost_s == pytest.approx(0.25)
    assert analyze(s, Impedance(), windows=TaskWindows(5.0, 10.0, 12.0, 13.0)).contact_lost_s == 0.0


def test_a_task_that_never_reaches_the_wall_has_no_rest_slide_or_contact_loss() -> None:
    t = np.arange(0.0, 10.0, 1e-3)
    x = np.zeros((len(t), 2))
    fy = np.where(t >= 4.0, 10.0, 0.0)
    r = analyze(_samples(t, x, x.copy(), np.column_stack([np.zeros_like(t), fy])), Impedance(), windows=None)
    assert r.task_windows is None and r.contact_lost_s is None
    assert r.phases.rest == () and r.phases.slide == ()
    assert r.sigma.rest == PhaseStats(rms=None, max=None) and r.sigma.slide == PhaseStats(rms=None, max=None)
    assert r.phases.contact == ((4.5, pytest.approx(10.0)),)  # to the end of the run
    assert r.sigma.contact.rms == pytest.approx((0.0, 10.0))
    d = r.to_json()
    assert d["task_windows"] is None and d["contact_lost_s"] is None and d["phases"]["rest"] == []


def _with_truth(measured: Samples, true: Samples) -> Samples:
    return Samples(
        measured.t,
        measured.x,
        measured.dx,
        measured.f_ext,
        measured.xd,
        measured.dxd,
        measured.ddxd,
        x_true=true.x.copy(),
        dx_true=true.dx.copy(),
        f_true=true.f_ext.copy(),
    )


def _moving_run() -> Samples:
    t = np.arange(0.0, 8.0, 1e-3)
    x = np.column_stack([0.3 + 0.01 * np.sin(t), 0.25 + 0.2 * (1.0 - np.cos(0.5 * t))])
    dx = np.column_stack([0.01 * np.cos(t), 0.1 * np.sin(0.5 * t)])
    fy = np.where(x[:, 1] > 0.45, 1.5e5 * (x[:, 1] - 0.45), 0.0)
    xd = x + 1e-3
    return Samples(t, x, dx, np.column_stack([np.zeros_like(t), fy]), xd, dx.copy(), np.zeros_like(x))


def test_sigma_true_equals_sigma_when_the_truth_is_the_measurement() -> None:
    s = _moving_run()
    both = _with_truth(s, s)
    assert both.has_truth and not s.has_truth
    np.testing.assert_array_equal(both.sigma_true(Impedance()), both.sigma(Impedance()))
    r = analyze(both, Impedance())
    assert r.sigma_true == r.sigma and r.sigma.contact.rms is not None
    assert analyze(s, Impedance()).sigma_true is None and "sigma_true" not in analyze(s, Impedance()).to_json()
    with pytest.raises(AnalysisError, match="no ground truth"):
        s.sigma_true(Impedance())


def test_sigma_true_differs_from_a_corrupted_measurement_and_equals_the_clean_sigma() -> None:
    true = _moving_run()
    rng = np.random.default_rng(1)
    noisy = Samples(
        true.t,
        true.x + rng.normal(0.0, 1e-4, true.x.shape),
        true.dx + rng.normal(0.0, 1e-3, true.dx.shape),
        np.round((true.f_ext + rng.normal(0.0, 0.5, true.f_ext.shape)) / 0.125) * 0.125,
        true.xd,
        true.dxd,
        true.ddxd,
    )
    both = _with_truth(noisy, true)
    thr = default_contact_threshold(0.5, 0.125)
    r, clean = analyze(both, Impedance(), contact_threshold=thr), analyze(true, Impedance(), contact_threshold=thr)
    assert r.first_contact_s == pytest.approx(clean.first_contact_s, abs=3e-3)
    assert r.sigma_true is not None
    for p in PHASES:
        clean_rms, true_rms, measured_rms = clean.sigma[p].rms, r.sigma_true[p].rms, r.sigma[p].rms
        if clean_rms is None:
            continue
        assert true_rms is not None and measured_rms is not None, p
        # σ_true is the clean σ (phases from the measured contact, within a few ms of the clean one) ...
        assert true_rms == pytest.approx(clean_rms, rel=0.05), p
        # ... and the measured σ is not: differentiated position noise dominates it.
        assert measured_rms[0] > 10.0 * true_rms[0], p


def test_truth_is_sliced_with_the_samples_and_missing_truth_is_left_out() -> None:
    s = _moving_run()
    both = _with_truth(s, s)
    part = both.slice(1.0, 2.0)
    assert part.has_truth and len(part.x_true) == len(part.t) == 1000
    np.testing.assert_array_equal(part.f_true, s.slice(1.0, 2.0).f_ext)
    assert not s.slice(1.0, 2.0).has_truth
    gaps = _with_truth(s, s)
    gaps.x_true[100:110] = np.nan  # samples whose truth was not recorded
    sig = gaps.sigma_true(Impedance())
    assert np.isnan(sig[100:110]).all() and np.isfinite(sig[:99]).all()
    r = analyze(gaps, Impedance())
    assert r.sigma_true is not None
    free_true = r.sigma_true.free
    assert free_true.rms is not None and np.isfinite(free_true.rms).all()
    assert free_true.max == pytest.approx(r.sigma.free.max)


def test_partial_or_misshapen_truth_is_refused() -> None:
    s = _moving_run()
    with pytest.raises(AnalysisError, match="the truth is all three"):
        Samples(s.t, s.x, s.dx, s.f_ext, s.xd, s.dxd, s.ddxd, x_true=s.x, dx_true=s.dx)
    with pytest.raises(AnalysisError, match=r"x_true has shape"):
        Samples(s.t, s.x, s.dx, s.f_ext, s.xd, s.dxd, s.ddxd, x_true=s.x[:10], dx_true=s.dx, f_true=s.f_ext)
    with pytest.raises(AnalysisError, match="contact threshold"):
        analyze(s, Impedance(), contact_threshold=-1.0)


# --- the typed report and its JSON -------------------------------------------------------------

#: docs/interface.md, "Reports": the keys of a run's report (profile and sigma_true where known).
INTERFACE_KEYS = {
    "law",
    "payload_mass",
    "impedance",
    "max_free_deviation_mm",
    "impact_force_n",
    "contact_lost_s",
    "sigma",
    "sigma_true",
    "profile",
    "samples",
    "duration_s",
}
#: The run's metadata and the pieces that `to_json` leaves out when they are not known.
OPTIONAL_KEYS = (
    "bag",
    "name",
    "segment",
    "t_start",
    "t_end",
    "group",
    "law",
    "payload_mass",
    "label",
    "profile",
    "notes",
    "sigma_true",
    "max_abs_torque_nm",
    "saturated_steps",
)


def _paper_report() -> Report:
    """A report as `imcic paper` makes it: with the truth and the run's metadata."""
    s = _moving_run()
    r = analyze(_with_truth(s, s), Impedance(damping=(1200.0, 1200.0)), contact_threshold=0.5)
    return replace(
        r,
        name="imc_tde_payload6",
        group="laws",
        law="imc_tde",
        payload_mass=6.0,
        label="Proposed (IMC+TDE)",
        profile="realistic",
        saturated_steps=0,
    )


def test_report_json_has_the_interface_keys_and_round_trips_through_from_json() -> None:
    r = _paper_report()
    d = r.to_json()
    assert INTERFACE_KEYS <= set(d)
    assert d["impedance"] == {"mass": [20.0, 20.0], "damping": [1200.0, 1200.0], "stiffness": [400.0, 400.0]}
    for key in ("sigma", "sigma_true"):
        assert tuple(d[key]) == PHASES
        for p in PHASES:
            assert set(d[key][p]) == {"rms", "max"}
            assert d[key][p]["rms"] is None or len(d[key][p]["rms"]) == 2, (key, p)
    assert d["sigma"]["contact"]["rms"] == list(r.sigma.contact.rms or ())
    assert d["law"] == "imc_tde" and d["payload_mass"] == 6.0 and d["profile"] == "realistic"
    assert d["saturated_steps"] == 0 and d["samples"] == 8000
    text = json.dumps(d, allow_nan=False)  # plain JSON: no numpy scalars, no NaN
    back = Report.from_json(json.loads(text))
    assert back == r
    assert back.to_json() == d and list(back.to_json()) == list(d)  # the same keys in the same order
    with pytest.raises(AttributeError):
        r.law = "pb_ic"  # type: ignore[misc]


def test_report_json_leaves_out_what_the_run_does_not_know_and_keeps_a_segments_metadata() -> None:
    plain = analyze(_moving_run(), Impedance())
    d = plain.to_json()
    for key in OPTIONAL_KEYS:
        assert key not in d, key
    assert d["first_contact_s"] is not None and d["task_windows"] is not None
    assert d["max_free_deviation_mm"] is not None and "impact_force_n" in d
    segment = replace(
        plain,
        bag="/runs/a/bag",
        name="a#1",
        segment=1,
        t_start=6.5,
        t_end=8.0,
        group="bag",
        law="pb_ic",
        payload_mass=6.0,
        label="pb_ic",
        notes=("recovered from a killed recording",),
        max_abs_torque_nm=(3.0, 4.0),
    )
    d = segment.to_json()
    assert list(d)[:11] == [
        "bag",
        "name",
        "segment",
        "t_start",
        "t_end",
        "group",
        "law",
        "payload_mass",
        "label",
        "notes",
        "impedance",
    ]
    assert d["notes"] == ["recovered from a killed recording"] and d["max_abs_torque_nm"] == [3.0, 4.0]
    assert Report.from_json(json.loads(json.dumps(d))) == segment


def test_report_from_json_refuses_what_is_not_a_report() -> None:
    d = _paper_report().to_json()
    with pytest.raises(AnalysisError, match=r"missing \['sigma'\]"):
        Report.from_json({k: v for k, v in d.items() if k != "sigma"})
    with pytest.raises(AnalysisError, match=r"unknown keys \['colour'\]"):
        Report.from_json({**d, "colour": "red"})
    with pytest.raises(AnalysisError, match=r"contact_intervals must be a pair"):
        Report.from_json({**d, "contact_intervals": [[1.0]]})
    with pytest.raises(AnalysisError, match="not a report"):
        Report.from_json({**d, "sigma": {"free": {"rms": None, "max": None}}})  # four phases missing


def test_the_dict_access_of_the_untyped_reports_reads_the_json() -> None:
    r = _paper_report()
    assert r["sigma"]["contact"]["rms"] == list(r.sigma.contact.rms or ())
    assert r["law"] == r.law and r["task_windows"] == r.to_json()["task_windows"]
    assert r.get("bag") is None and r.get("bag", "none") == "none"
    assert "bag" not in r and "sigma_true" in r
    with pytest.raises(KeyError):
        r["bag"]


def test_by_phase_holds_one_value_per_phase_in_their_order() -> None:
    by = ByPhase.of(str.upper)
    assert by.contact == by["contact"] == "CONTACT"
    assert list(by) == list(PHASES) and dict(by) == {p: p.upper() for p in PHASES} and len(by) == 5
    with pytest.raises(KeyError, match="the phases are free, impact, contact, rest, slide"):
        by["approach"]
    assert by.get("approach") is None
