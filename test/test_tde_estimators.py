"""The proposed law's estimators for real sensors (`tde.estimator`, core/laws/tde_estimators.py):
exact where the published estimate is exact, exact where it is not (a delayed actuator), the
published law in the ideal case, and better under the `realistic` profile."""

from __future__ import annotations

import numpy as np
import pytest

from imcic_ros.analysis import analyze, contact_threshold_from, task_windows_from
from imcic_ros.core.controller import ImpedanceController
from imcic_ros.core.laws import ImcTde
from imcic_ros.core.laws.imc_tde import loop_spectral_radius
from imcic_ros.core.laws.tde_estimators import (
    EstimatorSettings,
    MatchedEstimator,
    coulomb_force,
    estimator_loop_matrix,
    estimator_spectral_radius,
    estimator_stable_ratios,
)
from imcic_ros.core.profiles import PAPER_CONTROLLER, profile
from imcic_ros.errors import ParameterError, UnstableGainError
from imcic_ros.sim.simulation import Event, Run, simulate

L = 0.001
BETA, KAPPA = 45.0, 20.0  # Bd/Md, Kd/Md of the scenario
OBSERVER = profile("realistic").variants["imc_tde_observer"]


def _report(run: Run):  # type: ignore[no-untyped-def]
    imp = run.controller.settings.law_config.impedance
    return analyze(
        run.samples,
        imp,
        contact_threshold=contact_threshold_from(run.sim_values),
        windows=task_windows_from(run.controller.values, run.sim_values),
    )


# --- the estimate itself, on a point mass with a constant unknown force ----------------------


@pytest.mark.parametrize("difference", [False, True])
@pytest.mark.parametrize("delay", [0, 1, 3])
def test_matched_estimate_of_a_constant_disturbance_is_exact_with_any_delay(delay: int, difference: bool) -> None:
    """m ẍ = F_{k−d} − H over each period (exact integration, F held): with M̄x = m the matched
    estimate ĥ is H at every step, whatever the commands; the published (24) is off by the
    controller's own change of command over the delay."""
    m, big_h = 2.5, 7.0  # kg, N
    commands = np.random.default_rng(3).normal(0.0, 20.0, 60)
    zero = (0.0, 0.0)
    est = MatchedEstimator(EstimatorSettings(delay, difference, 1.0, 1.0), zero, zero, zero, zero)
    queue = [0.0] * delay  # the actuator: zero force before the first command
    x, dx, x_prev, dxm_prev = 0.0, 0.0, 0.0, 0.0
    errors, paper_errors = [], []
    for k, f_k in enumerate(commands):
        dxm = (x - x_prev) / L if difference else dx
        a_meas = (dxm - dxm_prev) / L
        if k >= 2:  # the differenced velocity needs two periods of the run's own positions
            h, _ = est.estimate(a_meas, 0.0, m, 0)
            errors.append(h - big_h)
            paper_errors.append(est.forces[0][0] - m * a_meas - big_h)  # (24) as published
        est.push((float(f_k), float(f_k)), (0.0, 0.0))
        queue.append(float(f_k))
        acc = (queue.pop(0) - big_h) / m  # held over the period: exact integration
        x_prev, dxm_prev = x, dxm
        x, dx = x + dx * L + 0.5 * acc * L * L, dx + acc * L
    np.testing.assert_allclose(errors, 0.0, atol=1e-6)  # N; float rounding of ẍ ≈ 1e5·ẋ
    if delay or difference:
        assert np.max(np.abs(paper_errors)) > 1.0


# --- the linearised loops ---------------------------------------------------------------------


def test_the_variant_loop_with_the_published_estimate_is_the_published_loop() -> None:
    """Cross-check of two models: `estimator_loop_matrix` with paper = True, no delay and the
    true velocity has the spectral radius of `imc_tde.loop_matrix`, free and in contact, and so
    has `delay_aware` without delay (it is the same law)."""
    ideal = EstimatorSettings(0, False, 1.0, 1.0)
    for r in (0.1, 0.5, 1.0, 1.3, 1.5):
        for contact, m_md in ((0.0, 0.0), (1.5e5 / 2.2, 2.2 / 20.0)):
            ref = loop_spectral_radius(r, BETA, KAPPA, L, contact, m_md)
            for paper in (True, False):
                a = estimator_loop_matrix(r, BETA, KAPPA, L, ideal, contact, m_md, paper=paper)
                assert np.max(np.abs(np.linalg.eigvals(a))) == pytest.approx(ref, rel=1e-9, abs=1e-12)


def test_one_period_of_delay_destabilises_the_published_estimate_at_every_gain_but_not_the_variants() -> None:
    ratios = np.linspace(0.02, 2.0, 100)
    for difference in (False, True):
        delayed = EstimatorSettings(1, difference, 1.0, 1.0)
        paper = [
            np.max(np.abs(np.linalg.eigvals(estimator_loop_matrix(r, BETA, KAPPA, L, delayed, paper=True))))
            for r in ratios
        ]
        assert min(paper) > 1.0, "the published estimate under one period of delay"
        lo, hi = estimator_stable_ratios(BETA, KAPPA, L, delayed)
        assert lo < 1.0 < hi, "delay_aware is stable at M̄x = m"
    observer = EstimatorSettings(1, True, 10.0 * L / (1 + 10.0 * L), 100.0 * L / (1 + 100.0 * L))
    lo, hi = estimator_stable_ratios(BETA, KAPPA, L, observer)
    assert lo < 0.2 and hi > 2.0, "the observer tolerates M̄x from a fifth to twice m"
    assert estimator_spectral_radius(1.0, BETA, KAPPA, L, observer) < 1.0


# --- the law in the ideal case: the published law ---------------------------------------------


def test_delay_aware_without_delay_is_the_published_law_with_ideal_sensors() -> None:
    """`paper` profile (ideal sensors, no delay), 6 kg payload, 20 s through contact and the
    slide: `delay_aware` with tde.delay_steps = 0 and the sampled velocity commands the
    published law's torques to 1e-6 N·m (measured 1e-8: rounding, the same equations
    rearranged), the arm's path to 1e-12 m, and every figure of the report to 1e-9."""
    sim = {"payload_mass": 6.0}
    paper = simulate({**PAPER_CONTROLLER, "law": "imc_tde"}, sim)
    variant = simulate({**PAPER_CONTROLLER, "law": "imc_tde", "tde.estimator": "delay_aware"}, sim)
    assert np.max(np.abs(variant.samples.tau - paper.samples.tau)) < 1e-6
    assert np.max(np.abs(variant.samples.x_true - paper.samples.x_true)) < 1e-12
    a, b = _report(paper), _report(variant)
    assert b.contact_lost_s == a.contact_lost_s == 0.0
    for phase in ("free", "contact", "rest", "slide"):
        np.testing.assert_allclose(b.sigma_true[phase].rms, a.sigma_true[phase].rms, rtol=1e-9)
    # The observer with both cut-offs 0 is delay_aware, step for step.
    off = simulate({**PAPER_CONTROLLER, "law": "imc_tde", "tde.estimator": "observer"}, sim, duration=6.0)
    np.testing.assert_array_equal(off.samples.tau, variant.samples.slice(0.0, 6.0 - 1e-9).tau)


# --- the law under real sensors ---------------------------------------------------------------


def test_the_observer_beats_tuned_pb_ic_under_the_realistic_profile_with_the_payload() -> None:
    """`realistic` profile, 6 kg payload: the published estimate diverges; the observer with
    its tuned gains has a smaller true σ in contact than PB-IC tuned under the same profile on
    both axes (measured 0.59 / 1.22 against 4.1 / 8.4 N), a smaller measured σ too, no ringing
    at rest (true σ < 1 N: 0.39 / 0.75), and loses the wall for a fraction of PB-IC's time
    (0.023 against 1.75 s: at a reversal of joint 2, docs/results.md)."""
    prof = profile("realistic")
    sim = {**prof.sim, "payload_mass": 6.0}
    pb = _report(simulate({**prof.controller, "law": "pb_ic"}, sim))
    paper = simulate({**prof.controller, "law": "imc_tde"}, sim, duration=8.0)
    observer = _report(simulate({**prof.controller, "law": "imc_tde", **OBSERVER}, sim))
    assert paper.controller.saturated_steps > 100, "the published estimate under one period of delay"
    assert observer.sigma_true is not None and pb.sigma_true is not None
    for axis in (0, 1):
        assert observer.sigma_true.contact.rms[axis] < 0.5 * pb.sigma_true.contact.rms[axis]
        assert observer.sigma.contact.rms[axis] < pb.sigma.contact.rms[axis]
        assert observer.sigma_true.rest.rms[axis] < min(1.0, 0.5 * pb.sigma_true.rest.rms[axis])
    assert observer.contact_lost_s is not None and pb.contact_lost_s is not None
    assert observer.contact_lost_s < 0.1 * pb.contact_lost_s


def test_an_observer_set_meets_all_three_goals_of_issue_12_with_the_payload() -> None:
    """realistic + 6 kg, M̄x = 5 kg, 10 / 400 rad/s (18th of the tuning grid's 64 without payload):
    contact σ below tuned PB-IC's on both axes (measured 16.9 / 11.6 N, true 4.1 / 8.4 N), no
    contact lost, true σ at rest below 1 N (measured 0.19 / 0.66 N)."""
    prof = profile("realistic")
    sim = {**prof.sim, "payload_mass": 6.0}
    gains = {"tde.mbar": [5.0, 5.0], "tde.observer_cutoff": 10.0, "tde.imc_cutoff": 400.0}
    report = _report(simulate({**prof.controller, "law": "imc_tde", **OBSERVER, **gains}, sim))
    assert report.contact_lost_s == 0.0
    assert report.sigma_true is not None
    for axis, (measured, true) in enumerate(((16.9, 4.08), (11.6, 8.43))):
        assert report.sigma.contact.rms[axis] < measured
        assert report.sigma_true.contact.rms[axis] < true
    assert max(report.sigma_true.rest.rms) < 1.0


# --- parameters: validated, switchable at runtime ---------------------------------------------


def test_estimator_parameters_are_validated_and_the_observers_range_is_its_own() -> None:
    ctl = ImpedanceController(PAPER_CONTROLLER)  # from the published estimate
    with pytest.raises(ParameterError, match="paper, delay_aware, observer"):
        ctl.set_parameters({"tde.estimator": "kalman"})
    with pytest.raises(ParameterError, match="sampled, difference"):
        ctl.set_parameters({"tde.velocity_model": "filtered"})
    with pytest.raises(ParameterError, match="out of range"):
        ctl.set_parameters({"tde.delay_steps": -1})
    # 8 kg is far outside the published law's range, inside the observer's.
    with pytest.raises(UnstableGainError, match=r"must lie in \(0\.\d+, 2\.6\d*\) kg"):
        ctl.set_parameters({"tde.mbar": [8.0, 8.0]})
    ctl.set_parameters(dict(OBSERVER))
    lo, hi = ImcTde.stable_range(ctl.settings.law_config)
    assert lo < OBSERVER["tde.mbar"][0] < hi and hi > 2.62
    with pytest.raises(UnstableGainError, match=r"tde\.estimator = observer"):
        ctl.set_parameters({"tde.mbar": [hi * 1.05, hi * 1.05]})
    assert ctl.values["tde.mbar"] == OBSERVER["tde.mbar"], "a refused set changes nothing"


@pytest.mark.parametrize(("before", "after"), [("paper", "delay_aware"), ("delay_aware", "paper")])
def test_switching_the_estimator_mid_contact_is_bumpless(before: str, after: str) -> None:
    run = simulate(
        {**PAPER_CONTROLLER, "law": "imc_tde", "tde.estimator": before},
        {},
        duration=10.5,
        events=[Event(10.0, "controller", {"tde.estimator": after})],
    )
    tau = run.samples.tau
    k = int(np.argmax(run.samples.t >= 10.0 - 1e-9))
    assert run.samples.f_ext[k, 1] > 0 and run.controller.law.gains.estimator == after
    jump = np.max(np.abs(tau[k] - tau[k - 1]))
    typical = np.max(np.abs(np.diff(tau[k - 500 : k], axis=0)))
    assert jump < max(0.05, 5 * typical), f"torque jump {jump} N·m at the switch"


def test_switching_to_the_observer_under_real_sensors_rescues_the_published_law() -> None:
    """realistic profile, 6 kg payload: the published law, then at 0.3 s (it has begun to
    diverge) the observer's whole set at once; from there on the arm is held, it reaches the
    wall and stays on it through the slide (above 99 % of the time, as the observer from the
    start: it leaves the wall for 23 ms in the whole slide)."""
    prof = profile("realistic")
    sim = {**prof.sim, "payload_mass": 6.0}
    run = simulate(
        {**prof.controller, "law": "imc_tde"},
        sim,
        duration=12.0,
        events=[Event(0.3, "controller", dict(OBSERVER))],
    )
    assert run.controller.law.gains.estimator == "observer"
    contact = run.samples.slice(6.0, 12.0)
    assert np.mean(contact.f_ext[:, 1] > contact_threshold_from(sim)) > 0.99
    assert np.max(np.abs(run.samples.slice(1.0, 12.0).tau)) < 100.0


# --- friction-aware: the Coulomb friction of the reference's joint velocities ----------------


def test_coulomb_force_is_the_task_force_of_the_joint_friction_the_reference_meets() -> None:
    jac = ((-0.3, -0.1), (0.4, 0.25))  # rows of J
    qd = np.array([0.004, -0.007])  # rad/s, inside the tanh's transition
    dx_d = (float(np.array(jac)[0] @ qd), float(np.array(jac)[1] @ qd))
    force = coulomb_force(jac, dx_d, (2.0, 3.08), 0.01)
    np.testing.assert_allclose(np.array(jac).T @ force, np.array([2.0, 3.08]) * np.tanh(qd / 0.01), rtol=1e-12)
    assert coulomb_force(((1.0, 2.0), (2.0, 4.0)), dx_d, (2.0, 3.08), 0.01) == (0.0, 0.0)  # singular


def test_friction_aware_observer_keeps_the_wall_where_joint_2_reverses() -> None:
    """realistic + 6 kg: without compensation the observer leaves the wall when joint 2 reverses
    in the slide (t ≈ 11.9 s); with the plant's Coulomb friction commanded ahead (tde.coulomb) it
    does not, and its contact σ stays below tuned PB-IC's (4.1 / 8.4 N)."""
    prof = profile("realistic")
    sim = {**prof.sim, "payload_mass": 6.0}
    ctl = {**prof.controller, "law": "imc_tde", **OBSERVER}
    plain = _report(simulate(ctl, sim, duration=13.0))  # the slide's reversal is at 11.9 s
    aware = _report(simulate({**ctl, "tde.coulomb": [2.0, 3.08]}, sim, duration=13.0))
    assert plain.contact_lost_s is not None and plain.contact_lost_s > 0.01
    assert aware.contact_lost_s == 0.0
    assert aware.sigma_true is not None and max(aware.sigma_true.contact.rms) < 2.0
