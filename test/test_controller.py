"""The controller core: atomic parameter changes, law switches, saturation, faults."""

from __future__ import annotations

import math

import numpy as np
import pytest

from imcic_ros.core.controller import ImpedanceController
from imcic_ros.core.impedance import impedance_error
from imcic_ros.core.profiles import PAPER_CONTROLLER
from imcic_ros.errors import ParameterError, UnknownLawError, UnstableGainError


def test_defaults_build_the_proposed_law() -> None:
    ctl = ImpedanceController()
    assert ctl.law.name == "imc_tde"
    assert ctl.settings.law_config.period == 0.001


@pytest.mark.parametrize(
    ("changes", "error", "words"),
    [
        ({"law": "pid"}, UnknownLawError, "db_ic, pb_ic, im_ic, imc_tde"),
        ({"impedance.mass": [0.0, 20.0]}, ParameterError, r"impedance.mass\[0\] = 0.0 is out of range"),
        ({"impedance.damping": [900.0]}, ParameterError, "must have 2 values"),
        ({"pb_ic.kp": "high"}, ParameterError, "list of numbers"),
        ({"effort_limit": math.nan}, ParameterError, "finite"),
        # Beyond the stable range of every estimator (the defaults' observer allows up to 8.5 kg).
        ({"tde.mbar": [20.0, 20.0]}, UnstableGainError, "cannot be stable"),
        ({"trajectory.y": [0.25, 0.25, 0.9, 0.9, 0.9, 0.9, 0.25, 0.25]}, ParameterError, "out of reach"),
        ({"no.such": 1.0}, ParameterError, "has no parameter 'no.such'"),
    ],
)
def test_a_rejected_change_says_why_and_changes_nothing(changes: dict, error: type, words: str) -> None:
    ctl = ImpedanceController()
    before = dict(ctl.values)
    law = ctl.law
    with pytest.raises(error, match=words):
        ctl.set_parameters(changes)
    assert dict(ctl.values) == before
    assert ctl.law is law


def test_a_set_with_one_bad_value_is_rejected_whole() -> None:
    ctl = ImpedanceController()
    with pytest.raises(ParameterError):
        ctl.set_parameters({"law": "pb_ic", "impedance.stiffness": [-1.0, 400.0]})
    assert ctl.law.name == "imc_tde"
    assert ctl.values["impedance.stiffness"] == [400.0, 400.0]


def test_combination_that_is_only_valid_together_is_accepted_atomically() -> None:
    # 3 kg alone is unstable with the published estimate; with the filter (g = 1/3 at 500 rad/s)
    # it is 1 kg effective.
    ctl = ImpedanceController(PAPER_CONTROLLER)
    ctl.set_parameters({"tde.mbar": [3.0, 3.0], "tde.lpf_cutoff": 500.0})
    assert ctl.values["tde.mbar"] == [3.0, 3.0]
    with pytest.raises(UnstableGainError):
        ctl.set_parameters({"tde.lpf_cutoff": 0.0})
    assert ctl.values["tde.lpf_cutoff"] == 500.0


def test_gain_change_keeps_the_law_and_its_state_and_a_law_change_replaces_it() -> None:
    ctl = ImpedanceController({"law": "pb_ic"})
    state = ctl.measure(0.0, np.array([0.5, 1.5]), np.zeros(2), np.zeros(2))
    ctl.step(state)
    law = ctl.law
    ctl.set_parameters({"pb_ic.kp": [1000.0, 1000.0]})
    assert ctl.law is law and law.gains.kp == (1000.0, 1000.0)
    ctl.set_parameters({"law": "imc_tde"})
    assert ctl.law is not law and ctl.law.name == "imc_tde"


def test_non_finite_law_output_becomes_zero_torque_and_a_fault() -> None:
    # The tracking-error guard off: the zero torque must come from the fault, not from a breach
    # (the singular pose is far from the reference).
    ctl = ImpedanceController({"law": "db_ic", "safety.max_tracking_error": 0.0})
    # A normal start at a reachable pose ...
    assert ctl.step(ctl.measure(0.499, np.array([0.5, 1.5]), np.zeros(2), np.zeros(2))).breach is None
    assert ctl.faults == 0
    # ... then the fully stretched arm: J is singular, DB-IC's J⁻¹ does not exist.
    state = ctl.measure(0.5, np.array([0.3, 0.0]), np.array([0.1, 0.0]), np.zeros(2))
    out = ctl.step(state)
    assert out.tau == (0.0, 0.0)
    assert out.breach is None and ctl.breach is None
    assert ctl.faults == 1


def test_a_start_out_of_reach_is_a_reference_breach_before_the_law_runs() -> None:
    ctl = ImpedanceController({"law": "db_ic"})
    # Activated at the fully stretched arm: the approach to the first knot starts out of reach.
    out = ctl.step(ctl.measure(0.5, np.array([0.3, 0.0]), np.array([0.1, 0.0]), np.zeros(2)))
    assert out.tau == (0.0, 0.0)
    assert out.breach is not None and out.breach.limit == "reference" and "out of reach" in out.breach.text
    assert ctl.breach == out.breach and ctl.faults == 0  # the law never ran
    # Stopped, also at a reachable pose (until activated again: test_safety).
    assert ctl.step(ctl.measure(0.501, np.array([0.5, 1.5]), np.zeros(2), np.zeros(2))).tau == (0.0, 0.0)
    assert ctl.breach is not None and ctl.faults == 0


def test_live_sigma_is_the_impedance_error_of_the_step_just_taken() -> None:
    ctl = ImpedanceController()
    q = np.array([0.5, 1.5])
    s0 = ctl.measure(0.0, q, np.zeros(2), np.zeros(2))
    out = ctl.step(s0)
    sigma = ctl.live_sigma(s0, out.reference)
    imp = ctl.settings.law_config.impedance
    np.testing.assert_allclose(sigma, imp.stiffness * np.subtract(out.reference.x, s0.x))
    # ... and, on later steps with every term non-zero, impedance_error's own bits.
    rng = np.random.default_rng(5)
    prev = s0
    for k in range(1, 50):
        state = ctl.measure(k * 1e-3, q + rng.normal(0, 1e-3, 2), rng.normal(0, 0.1, 2), rng.normal(0, 5, 2))
        out = ctl.step(state)
        ddx = (np.asarray(state.dx) - np.asarray(prev.dx)) / (state.t - prev.t)
        r = out.reference
        want = impedance_error(imp, r.x, r.dx, r.ddx, state.x, state.dx, ddx, state.f_ext)
        assert ctl.live_sigma(state, r).tolist() == want.tolist()
        prev = state


def _stalled_run(resync: bool, stall_at: float = 7.0, zero_steps: int = 5) -> tuple[float, float]:
    """The lockstep loop in-process with the controller stalled for `zero_steps` periods at
    `stall_at` (the simulator applies zero torque); (first-command jump, typical step before), N·m."""
    from imcic_ros.core.sim_time import from_stamp, to_stamp
    from imcic_ros.sim.world import world_from_parameters

    # The paper's settings: no rate limit, which would bound the jump this measures.
    ctl, world = ImpedanceController(PAPER_CONTROLLER), world_from_parameters({})
    taus: list[tuple[float, float]] = []
    resume = stall_at + zero_steps * 1e-3
    while world.t < resume + 0.01:
        m = world.measurement()
        t = from_stamp(*to_stamp(m.t))
        if stall_at <= t < resume - 1e-9:
            taus.append((0.0, 0.0))
            world.step((0.0, 0.0))
            continue
        if resync and abs(t - resume) < 1e-9:
            ctl.resync((float(m.tau[0]), float(m.tau[1])))
        out = ctl.step(ctl.measure(t, m.q, m.dq, m.f_ext))
        taus.append(out.tau)
        world.step(out.tau)
    tau = np.array(taus)
    k, k0 = round(resume * 1000), round(stall_at * 1000)
    return float(np.max(np.abs(tau[k] - tau[k - 1]))), float(np.max(np.abs(np.diff(tau[k0 - 500 : k0], axis=0))))


def test_after_a_stall_the_law_starts_again_from_the_applied_torque() -> None:
    # Continuing the pre-stall state jumps by 11.5 N*m at the resume; starting again from the
    # zero torque the simulator applied, by 0.74 N*m (the law's own answer to the deviation).
    continued, typical = _stalled_run(resync=False)
    restarted, _ = _stalled_run(resync=True)
    assert continued > 5.0
    assert restarted < max(0.05, 5 * typical) and restarted < continued / 5
