"""The four laws against what the paper proves, the registry, and what a law class carries."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.colors import is_color_like

from imcic_ros.analysis import analyze
from imcic_ros.core.controller import ImpedanceController
from imcic_ros.core.impedance import Impedance
from imcic_ros.core.laws import LAWS, DbIc, ImcTde, ImIc, LawConfig, PbIc, law_class, registry
from imcic_ros.core.laws.imc_tde import loop_spectral_radius, stable_mass_ratios
from imcic_ros.core.laws.pb_ic import InnerLoopGains
from imcic_ros.core.profiles import PAPER_CONTROLLER
from imcic_ros.errors import ImcicError, ParameterError, UnknownLawError, UnstableGainError
from imcic_ros.sim.simulation import Event, simulate

PERFECT_MODEL = {"model.link_masses": [11.17, 6.82]}
NO_FRICTION = {"friction.coulomb": [0.0, 0.0], "friction.viscous": [0.0, 0.0]}


def test_registry_holds_the_four_laws_by_their_parameter_names() -> None:
    assert set(LAWS) == {"db_ic", "pb_ic", "im_ic", "imc_tde"}
    for name, cls in LAWS.items():
        assert cls.name == name


def test_unknown_law_lists_the_known_ones() -> None:
    with pytest.raises(UnknownLawError, match="db_ic, pb_ic, im_ic, imc_tde"):
        law_class("pid")


def test_every_law_carries_its_title_colour_and_its_own_prefixed_parameters() -> None:
    assert {n: (c.title, c.color) for n, c in LAWS.items()} == {
        "db_ic": ("DB-IC", "tab:red"),
        "pb_ic": ("PB-IC", "tab:blue"),
        "im_ic": ("IM-IC", "tab:orange"),
        "imc_tde": ("Proposed (IMC+TDE)", "tab:green"),
    }
    assert {n: [s.name for s in c.parameters] for n, c in LAWS.items()} == {
        "db_ic": [],
        "pb_ic": ["pb_ic.kp", "pb_ic.kv"],
        "im_ic": ["im_ic.kp", "im_ic.kv"],
        "imc_tde": [
            "tde.mbar",
            "tde.lpf_cutoff",
            "tde.estimator",
            "tde.delay_steps",
            "tde.velocity_model",
            "tde.observer_cutoff",
            "tde.imc_cutoff",
            "tde.coulomb",
            "tde.coulomb_velocity",
        ],
    }
    for cls in LAWS.values():
        assert cls.summary and is_color_like(cls.color)


def test_registry_refuses_two_laws_with_one_name_or_one_parameter() -> None:
    class Copy(PbIc):
        pass

    class Shadow(DbIc):
        name = "shadow"
        parameters = PbIc.parameters[:1]

    with pytest.raises(ImcicError, match="two laws are named 'pb_ic'"):
        registry(DbIc, PbIc, Copy)
    with pytest.raises(ImcicError, match=r"laws pb_ic and shadow both declare the parameter 'pb_ic\.kp'"):
        registry(PbIc, Shadow)
    assert list(registry(ImcTde, DbIc)) == ["imc_tde", "db_ic"]  # the order given


def _config(**gains: object) -> LawConfig:
    base = ImpedanceController().settings.law_config
    return LawConfig(base.impedance, base.model, base.period, base.operational_inertia, {**base.gains, **gains})


def test_each_law_derives_its_gains_from_its_own_parameter_values_once_per_configuration() -> None:
    law = PbIc(_config(**{"pb_ic.kp": [4.0, 9.0], "pb_ic.kv": [2, 3]}))
    assert law.gains == InnerLoopGains((4.0, 9.0), (2.0, 3.0))
    assert ImIc(_config(**{"im_ic.kp": [5.0, 6.0]})).gains.kp == (5.0, 6.0)
    law.configure(_config(**{"pb_ic.kp": [1.0, 1.0]}))
    assert law.gains.kp == (1.0, 1.0)
    # g = λL/(1 + λL) of (43) with λ = 1000 rad/s, L = 1 ms: 1/2, so 2 kg act as 1 kg.
    tde = ImcTde.gains_of(_config(**{"tde.mbar": [2.0, 2.0], "tde.lpf_cutoff": 1000.0}))
    assert tde.filter_gain == pytest.approx(0.5) and tde.effective_mbar == pytest.approx((1.0, 1.0))
    assert ImcTde.gains_of(_config()).filter_gain == 1.0  # no filter
    assert DbIc(_config()).gains == {}


def test_a_law_config_without_or_with_a_bad_law_parameter_is_refused_by_name() -> None:
    base = ImpedanceController().settings.law_config
    bare = LawConfig(base.impedance, base.model, base.period, base.operational_inertia)
    DbIc(bare)  # a law without parameters needs none
    with pytest.raises(ParameterError, match=r"pb_ic needs its parameter 'pb_ic\.kp'"):
        PbIc(bare)
    with pytest.raises(ParameterError, match=r"pb_ic.kp\[1\] = -1.0 is out of range"):
        PbIc(_config(**{"pb_ic.kp": [1.0, -1.0]}))


@pytest.mark.parametrize("law", sorted(LAWS))
def test_every_law_realises_the_impedance_with_a_perfect_model_and_no_friction(law: str) -> None:
    # IM-IC's inner loop adds (Kv L + Kp L²/2) a_r + Kp L ẋ to u_d, a distortion of the impedance
    # even with a perfect model; its tuned gains trade that for friction rejection. With small
    # gains it is DB-IC plus a vanishing term, and must then realise the impedance too.
    gains = {"im_ic.kp": [1.0, 1.0], "im_ic.kv": [1.0, 1.0]} if law == "im_ic" else {}
    run = simulate({"law": law, **PERFECT_MODEL, **gains}, NO_FRICTION, duration=8.0)
    report = analyze(run.samples, Impedance())
    assert report["first_contact_s"] is not None
    assert report["max_free_deviation_mm"] < 1.0
    assert max(report["sigma"]["contact"]["rms"]) < 1.0
    assert run.controller.saturated_steps == 0


def test_db_ic_with_a_perfect_model_follows_the_closed_form_mass_spring_damper() -> None:
    # x_d holds at 1 cm above the start: the tip must obey Md ë + Bd ė + Kd e = 0, e(0) = 1 cm.
    # A step: no approach (reference.approach_tolerance 1 m), the reference is at the knot at once.
    ctl = {"law": "db_ic", **PERFECT_MODEL, "trajectory.times": [0.0], "trajectory.x": [0.30], "trajectory.y": [0.26],
           "reference.approach_tolerance": 1.0}
    run = simulate(ctl, {**NO_FRICTION, "initial_position": [0.30, 0.25]}, duration=2.0)
    m, b, k = 20.0, 900.0, 400.0
    r1, r2 = np.roots([m, b, k])
    t = run.samples.t
    e = 0.01 * (r2 * np.exp(r1 * t) - r1 * np.exp(r2 * t)) / (r2 - r1)
    np.testing.assert_allclose(run.samples.xd[:, 1] - run.samples.x[:, 1], e, atol=2e-5)
    np.testing.assert_allclose(run.samples.x[:, 0], 0.30, atol=1e-9)


def test_db_ic_sigma_is_near_zero_with_a_perfect_model() -> None:
    run = simulate({"law": "db_ic", **PERFECT_MODEL}, NO_FRICTION, duration=10.0)
    report = analyze(run.samples, Impedance())
    assert max(report["sigma"]["free"]["max"]) < 0.05
    assert max(report["sigma"]["contact"]["rms"]) < 0.05


@pytest.mark.parametrize("payload", [0.0, 6.0])
def test_proposed_law_keeps_sigma_small_under_model_error_and_payload(payload: float) -> None:
    run = simulate({**PAPER_CONTROLLER, "law": "imc_tde"}, {"payload_mass": payload})
    report = analyze(run.samples, Impedance())
    assert report["max_free_deviation_mm"] < 0.01
    assert report["contact_lost_s"] == 0.0
    # With stiction the arm sticks and slips: tenths of a newton in free space, about one in
    # contact (a smoothed friction with too large a v_s gives 0.005 N: a damper that TDE cancels).
    assert max(report["sigma"]["free"]["rms"]) < 0.2
    assert max(report["sigma"]["contact"]["rms"]) < 2.0


def test_model_error_and_friction_ruin_db_ic_but_not_the_proposed_law() -> None:
    db = analyze(simulate({**PAPER_CONTROLLER, "law": "db_ic"}, {}, duration=5.0).samples, Impedance())
    tde = analyze(simulate({**PAPER_CONTROLLER, "law": "imc_tde"}, {}, duration=5.0).samples, Impedance())
    assert db["max_free_deviation_mm"] > 10.0
    assert tde["max_free_deviation_mm"] < 1e-3 * db["max_free_deviation_mm"]


def test_tde_stable_range_is_four_thirds_at_the_top_and_bl_at_the_bottom() -> None:
    lo, hi = stable_mass_ratios(45.0, 20.0, 0.001)
    assert 1.30 < hi < 4.0 / 3.0
    assert 0.8 * 45.0 * 0.001 < lo < 1.2 * 45.0 * 0.001


def test_tde_gain_outside_the_stable_range_is_rejected_with_the_range() -> None:
    # The range of the published estimate (24), (45): the paper's settings, not the defaults'
    # observer for one period of delay.
    ctl = ImpedanceController(PAPER_CONTROLLER)
    with pytest.raises(UnstableGainError, match=r"must lie in \(0\.\d+, 2\.6\d*\) kg"):
        ctl.set_parameters({"tde.mbar": [3.0, 3.0]})
    with pytest.raises(UnstableGainError, match="outruns"):
        ctl.set_parameters({"tde.mbar": [0.1, 0.1]})
    # The low-pass filter lowers the effective gain (43): 3 kg with λ = 500 rad/s is 1 kg.
    ctl.set_parameters({"tde.mbar": [3.0, 3.0], "tde.lpf_cutoff": 500.0})
    assert ctl.law.gains.effective_mbar[0] == pytest.approx(1.0)


def test_tde_above_its_limit_really_diverges_and_below_it_does_not() -> None:
    # Cross-check of the linear analysis against the nonlinear plant: bypass the check with a
    # fake inertia range and run the true arm in free space.
    def peak_torque(mbar: float) -> float:
        ctl = {
            **PAPER_CONTROLLER,
            "law": "imc_tde",
            "tde.mbar": [mbar, mbar],
            "trajectory.times": [0.0, 1.0],
            "trajectory.x": [0.30, 0.30],
            "trajectory.y": [0.25, 0.30],
            "effort_limit": [1e4, 1e4],
        }
        original = ImcTde.check
        try:
            ImcTde.check = classmethod(lambda cls, config: None)  # type: ignore[method-assign]
            run = simulate(ctl, {}, duration=1.0)
        finally:
            ImcTde.check = original  # type: ignore[method-assign]
        return float(np.max(np.abs(run.samples.tau)))

    true_limit = 4.0 / 3.0 * 2.196  # true arm's smallest operational inertia
    assert peak_torque(0.8 * true_limit) < 100.0
    assert peak_torque(1.3 * true_limit) > 1000.0


def _switch(before: str, after: str) -> tuple[np.ndarray, int, object]:
    run = simulate({"law": before}, {}, duration=10.5, events=[Event(10.0, "controller", {"law": after})])
    k = int(np.argmax(run.samples.t >= 10.0 - 1e-9))
    assert run.samples.f_ext[k, 1] > 0, "the switch must happen in contact"
    assert run.controller.law.name == after
    return run.samples.tau, k, run


@pytest.mark.parametrize(("before", "after"), [("imc_tde", "pb_ic"), ("pb_ic", "imc_tde")])
def test_switch_to_a_law_with_state_mid_contact_is_bumpless(before: str, after: str) -> None:
    tau, k, _ = _switch(before, after)
    jump = np.max(np.abs(tau[k] - tau[k - 1]))
    typical = np.max(np.abs(np.diff(tau[k - 500 : k], axis=0)))
    assert jump < max(0.05, 5 * typical), f"torque jump {jump} N·m at the switch"


def test_switch_to_a_static_law_commands_exactly_what_that_law_commands() -> None:
    # DB-IC has no state to initialise: the switch must add nothing to its own command.
    tau, k, run = _switch("imc_tde", "db_ic")
    ctl = run.controller
    fresh = law_class("db_ic")(ctl.settings.law_config)
    state = ctl.measure(run.samples.t[k], run.q[k], run.dq[k], run.samples.f_ext[k])
    np.testing.assert_allclose(tau[k], fresh.update(state, ctl.settings.trajectory(state.t)), rtol=1e-12)


def test_effort_limit_saturates_and_is_counted_and_tde_does_not_wind_up() -> None:
    run = simulate({**PAPER_CONTROLLER, "law": "imc_tde", "effort_limit": [8.0, 8.0]}, {}, duration=8.0)
    free = simulate({**PAPER_CONTROLLER, "law": "imc_tde"}, {}, duration=8.0)
    assert np.max(np.abs(run.samples.tau)) <= 8.0
    assert run.controller.saturated_steps > 0
    assert np.max(np.abs(run.samples.slice(0.0, 3.9).tau)) < 8.0  # only the impact saturates
    # Recovered in contact, sliding as well as the run that never saturated: no wind-up of F_u.
    sigma = run.samples.slice(6.5, 8.0).sigma(Impedance())
    unlimited = free.samples.slice(6.5, 8.0).sigma(Impedance())
    assert np.sqrt(np.mean(sigma**2)) < 1.5 * np.sqrt(np.mean(unlimited**2)) + 0.05


def test_linear_loop_has_no_pole_outside_the_unit_circle_in_contact_for_the_tuned_gain() -> None:
    # The stiff wall does not move the stability boundary of the tuned M̄x (2.485 kg, m = 2.2 kg).
    assert loop_spectral_radius(2.485 / 2.196, 45.0, 20.0, 0.001, contact=1.5e5 / 2.196, mass_over_md=2.196 / 20) < 1.0
