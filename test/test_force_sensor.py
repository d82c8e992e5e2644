"""The F/T chain: offset, tare, tool frame and the second-order low-pass."""

from __future__ import annotations

import math

import numpy as np
import pytest

from imcic_ros.core.force_sensor import ForceSensorChain, LowPass2, TareError, WrenchChain, tool_to_base, wrench_offset
from imcic_ros.errors import ParameterError


def test_the_low_pass_has_unit_dc_gain_and_minus_3_db_at_its_cutoff() -> None:
    period, fc = 1e-3, 20.0
    for f_hz, gain in ((0.01, 1.0), (fc, 1.0 / math.sqrt(2.0))):
        lp = LowPass2(fc, period)
        n = 20_000
        t = np.arange(n) * period
        u = np.sin(2 * math.pi * f_hz * t) if f_hz > 0.1 else np.ones(n)
        y = np.array([lp((float(v), 0.0))[0] for v in u])
        amp = np.max(np.abs(y[n // 2:])) if f_hz > 0.1 else y[-1]
        assert amp == pytest.approx(gain, rel=2e-3)


def test_the_low_pass_starts_at_its_first_sample_without_a_transient() -> None:
    lp = LowPass2(5.0, 1e-3)
    outs = [lp((4.0, -2.0)) for _ in range(50)]
    np.testing.assert_allclose(outs, [(4.0, -2.0)] * 50, rtol=1e-12)


@pytest.mark.parametrize("cutoff", [-1.0, 500.0, 800.0])
def test_a_cutoff_at_or_above_nyquist_is_refused(cutoff: float) -> None:
    with pytest.raises(ParameterError, match="Nyquist"):
        LowPass2(cutoff, 1e-3)


def test_tool_frame_forces_are_rotated_by_q1_plus_q2() -> None:
    np.testing.assert_allclose(tool_to_base((1.0, 0.0), 0.3, math.pi / 2 - 0.3), (0.0, 1.0), atol=1e-15)
    chain = ForceSensorChain((0.0, 0.0), "tool", 0.0, 1e-3, 10)
    np.testing.assert_allclose(chain((0.0, 2.0), (math.pi, 0.0)), (0.0, -2.0), atol=1e-12)


def test_a_tare_at_rest_takes_the_bias_and_leaves_under_a_tenth_of_a_newton() -> None:
    rng = np.random.default_rng(1)
    chain = ForceSensorChain((0.0, 0.0), "base", 0.0, 1e-3, 200)
    bias = (5.0, -3.0)
    for _ in range(300):
        chain((bias[0] + rng.normal(0, 0.3), bias[1] + rng.normal(0, 0.3)), (0.1, 0.2))
    offset = chain.tare(max_force=10.0)
    chain = chain.continued_by(ForceSensorChain(offset, "base", 0.0, 1e-3, 200))
    after = np.array(
        [chain((bias[0] + rng.normal(0, 0.3), bias[1] + rng.normal(0, 0.3)), (0.1, 0.2)) for _ in range(500)]
    )
    assert np.hypot(*after.mean(axis=0)) < 0.1


def test_a_tare_in_contact_or_with_too_few_samples_is_refused_and_changes_nothing() -> None:
    chain = ForceSensorChain((1.0, 0.0), "base", 0.0, 1e-3, 50)
    for _ in range(10):
        chain((0.0, 40.0), (0.1, 0.2))
    with pytest.raises(TareError, match="needs 50"):
        chain.tare(10.0)
    for _ in range(50):
        chain((0.0, 40.0), (0.1, 0.2))
    with pytest.raises(TareError, match="in contact"):
        chain.tare(10.0)
    assert chain.offset == (1.0, 0.0)


def test_an_unknown_frame_or_a_nan_offset_is_refused() -> None:
    with pytest.raises(ParameterError, match=r"wrench\.frame 'sensor'"):
        ForceSensorChain((0.0, 0.0), "sensor", 0.0, 1e-3, 10)
    with pytest.raises(ParameterError, match="finite"):
        ForceSensorChain((math.nan, 0.0), "base", 0.0, 1e-3, 10)


def _turn(angle: float) -> np.ndarray:
    """The rotation about z by `angle` (rad)."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def test_a_urdf_arms_wrench_is_taken_less_its_offset_and_turned_into_the_base_frame() -> None:
    rotation = _turn(math.pi / 2)
    chain = WrenchChain([1.0, 2.0, 3.0, 0.1, 0.2, 0.3], "tool", 10)
    w = chain([2.0, 2.0, 3.0, 0.1, 0.2, 1.3], rotation)
    np.testing.assert_allclose(w, [0.0, 1.0, 0.0, 0.0, 0.0, 1.0], atol=1e-12)  # force and moment turned alike
    np.testing.assert_allclose(chain([2.0, 2.0, 3.0], rotation), [0.0, 1.0, 0.0], atol=1e-12)  # a force alone
    base = WrenchChain([1.0, 2.0], "base", 10)
    np.testing.assert_allclose(base([2.0, 2.0, 3.0], rotation), [1.0, 0.0, 3.0], atol=1e-12)


@pytest.mark.parametrize("given, six", [([0.0, 0.0], (0.0,) * 6), ([1.0, -2.0], (1.0, -2.0, 0.0, 0.0, 0.0, 0.0)),
                                        ([1.0, 2.0, 3.0], (1.0, 2.0, 3.0, 0.0, 0.0, 0.0)),
                                        ([1.0] * 6, (1.0,) * 6)])
def test_a_urdf_arms_offset_takes_two_three_or_six_values_the_rest_zero(given: list[float],
                                                                        six: tuple[float, ...]) -> None:
    assert wrench_offset(given) == six


@pytest.mark.parametrize("given, reason", [([1.0], "ft.offset has 1 values"), ([0.0] * 4, "has 4 values"),
                                           ([0.0, math.inf, 0.0], "must be finite")])
def test_a_urdf_arms_offset_of_another_size_or_not_finite_is_refused(given: list[float], reason: str) -> None:
    with pytest.raises(ParameterError, match=reason):
        WrenchChain(given, "tool", 10)


def test_a_tare_on_a_urdf_arm_takes_the_six_axis_bias_and_keeps_an_unmeasured_moment() -> None:
    rng = np.random.default_rng(2)
    bias = np.array([5.0, -3.0, 2.0, 0.2, -0.1, 0.05])
    rotation = _turn(0.3)
    chain = WrenchChain([0.0, 0.0], "tool", 200)
    for _ in range(300):
        chain(bias + rng.normal(0.0, 0.3, 6), rotation)
    offset = chain.tare(max_force=10.0)
    assert len(offset) == 6 and np.allclose(offset, bias, atol=0.05), offset
    tared = chain.continued_by(WrenchChain(offset, "tool", 200))
    after = np.array([tared(bias + rng.normal(0.0, 0.3, 6), rotation) for _ in range(500)])
    assert np.linalg.norm(after.mean(axis=0)[:3]) < 0.1 and np.linalg.norm(after.mean(axis=0)[3:]) < 0.1
    # Force samples alone (a bag of a position task): the moment's offset stays the present one.
    forces = WrenchChain([0.0, 0.0, 0.0, 0.4, 0.5, 0.6], "tool", 5)
    for _ in range(5):
        forces(bias[:3], rotation)
    np.testing.assert_allclose(forces.tare(10.0), [*bias[:3], 0.4, 0.5, 0.6], atol=1e-12)


def test_a_tare_on_a_urdf_arm_in_contact_or_with_too_few_samples_is_refused_and_changes_nothing() -> None:
    chain = WrenchChain([0.0, 0.0, 1.0], "base", 50)
    for _ in range(10):
        chain([0.0, 0.0, 40.0, 0.0, 0.0, 0.0], np.eye(3))
    with pytest.raises(TareError, match="needs 50"):
        chain.tare(10.0)
    for _ in range(50):
        chain([0.0, 0.0, 40.0, 0.0, 0.0, 0.0], np.eye(3))
    with pytest.raises(TareError, match=r"39\.00 N after the present offset"):
        chain.tare(10.0)
    assert chain.offset == (0.0, 0.0, 1.0, 0.0, 0.0, 0.0)


def test_a_urdf_arms_low_pass_runs_on_each_base_axis_after_the_turn_and_keeps_its_state_over_a_tare() -> None:
    """`ft.filter_cutoff` on a URDF arm: the planar arm's LowPass2 on each base-frame axis of the
    wrench turned out of the tool frame; a new offset (a tare) keeps the filter's state."""
    rotation = _turn(math.pi / 2)
    chain = WrenchChain([0.0, 0.0], "tool", 10, cutoff_hz=20.0, period=1e-3)
    reference = LowPass2(20.0, 1e-3)
    rng = np.random.default_rng(3)
    for _ in range(200):
        w = rng.normal(0.0, 1.0, 6) + np.array([4.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        turned = np.concatenate((rotation @ w[:3], rotation @ w[3:]))
        np.testing.assert_allclose(chain(w, rotation), reference(turned.tolist()), atol=1e-12)
    # At rest the filter passes a constant at unit gain; a tare's new offset is no step of its state.
    steady = WrenchChain([0.0, 0.0], "base", 10, cutoff_hz=20.0, period=1e-3)
    for _ in range(2000):
        out = steady([1.0, 2.0, 3.0], np.eye(3))
    np.testing.assert_allclose(out, [1.0, 2.0, 3.0], atol=1e-9)
    tared = steady.continued_by(WrenchChain([1.0, 2.0, 3.0], "base", 10, cutoff_hz=20.0, period=1e-3))
    assert tared.filter is steady.filter
    first = tared([1.0, 2.0, 3.0], np.eye(3))
    assert np.all(np.abs(first) < np.array([1.0, 2.0, 3.0])) and np.all(first > 0.9 * np.array([1.0, 2.0, 3.0]))
    with pytest.raises(ParameterError, match="Nyquist"):
        WrenchChain([0.0, 0.0], "base", 10, cutoff_hz=600.0, period=1e-3)
