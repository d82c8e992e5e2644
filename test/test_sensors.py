"""The sensor and actuator chain: quantisation, velocity estimates, noise, delays, and the world
that puts them between the plant and the controller."""

from __future__ import annotations

import math

import numpy as np
import pytest

from imcic_ros.core.force_sensor import tool_to_base
from imcic_ros.errors import ParameterError
from imcic_ros.sim.plant import Measurement
from imcic_ros.sim.sensors import ActuatorDelay, SensorChain, SensorParams
from imcic_ros.sim.world import world_from_parameters

L = 1e-3


def _truth(k: int, q: np.ndarray, dq: np.ndarray | None = None, f: np.ndarray | None = None) -> Measurement:
    return Measurement(k * L, q, np.zeros(2) if dq is None else dq, np.zeros(2), np.zeros(2) if f is None else f)


def _ramp(k: int) -> np.ndarray:
    """A smooth joint motion, rad, and its velocity below."""
    t = k * L
    return np.array([0.3 + 0.2 * math.sin(3.0 * t), 1.2 - 0.1 * t * t])


def _ramp_velocity(k: int) -> np.ndarray:
    t = k * L
    return np.array([0.6 * math.cos(3.0 * t), -0.2 * t])


def test_ideal_sensors_report_the_truth_itself() -> None:
    chain = SensorChain(SensorParams(), L)
    truth = _truth(0, _ramp(0), _ramp_velocity(0), np.array([0.0, 12.5]))
    assert chain.sense(truth) is truth


def test_encoder_reports_whole_counts_below_the_true_angle() -> None:
    chain = SensorChain(SensorParams(encoder_resolution=2**17), L)
    step = 2 * math.pi / 2**17
    for k in range(200):
        q = _ramp(k)
        got = np.asarray(chain.sense(_truth(k, q)).q)  # the chain reports float pairs
        counts = got / step
        np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)  # whole counts
        assert np.all(got <= q) and np.all(q - got < step)  # floor: within one count below


def test_differenced_velocity_is_the_backward_difference_of_the_reported_angles() -> None:
    chain = SensorChain(SensorParams(encoder_resolution=2**20, velocity="difference"), L)
    prev = None
    for k in range(300):
        m = chain.sense(_truth(k, _ramp(k), _ramp_velocity(k)))
        q, dq = np.asarray(m.q), np.asarray(m.dq)
        expected = np.zeros(2) if prev is None else (q - prev) / L
        np.testing.assert_allclose(dq, expected, rtol=0, atol=1e-9)
        prev = q
        if k > 10:  # and it follows the true velocity to within one count per period
            assert np.all(np.abs(dq - _ramp_velocity(k)) < 2 * (2 * math.pi / 2**20) / L + 1e-3)


def test_filtered_velocity_is_a_first_order_low_pass_of_the_difference() -> None:
    fc = 50.0
    chain = SensorChain(SensorParams(velocity="filtered", velocity_cutoff=fc), L)
    # A joint that starts to move at a constant 1 rad/s: the estimate rises as 1 − (1 − α)^k.
    alpha = 1.0 - math.exp(-2 * math.pi * fc * L)
    for k in range(100):
        q = np.array([max(k - 1, 0) * L, 0.0])  # moving from the first period on
        v = chain.sense(_truth(k, q)).dq[0]
        expected = 1.0 - (1.0 - alpha) ** (k - 1) if k >= 1 else 0.0
        assert v == pytest.approx(expected, abs=1e-12)


def test_delay_publishes_what_was_sensed_exactly_k_periods_earlier() -> None:
    k_delay = 3
    plain = SensorChain(SensorParams(encoder_resolution=2**20, velocity="difference"), L)
    late = SensorChain(SensorParams(encoder_resolution=2**20, velocity="difference", delay_steps=k_delay), L)
    sensed, published = [], []
    for k in range(50):
        truth = _truth(k, _ramp(k), f=np.array([0.0, float(k)]))
        sensed.append(plain.sense(truth))
        published.append(late.sense(truth))
    for k in range(50):
        src = sensed[max(k - k_delay, 0)]
        np.testing.assert_array_equal(published[k].q, src.q)
        np.testing.assert_array_equal(published[k].dq, src.dq)
        np.testing.assert_array_equal(published[k].f_ext, src.f_ext)
        assert published[k].t == k * L  # stamped when it becomes available


def test_force_noise_has_its_std_and_the_reading_its_resolution() -> None:
    chain = SensorChain(SensorParams(force_noise=0.5, force_resolution=0.125, seed=4), L)
    f = np.array([0.0, 20.0])
    readings = np.array([chain.sense(_truth(k, np.zeros(2), f=f)).f_ext for k in range(20000)])
    np.testing.assert_allclose(readings / 0.125, np.round(readings / 0.125), atol=1e-9)
    np.testing.assert_allclose(readings.mean(axis=0), f, atol=0.02)
    # Rounding adds a uniform error of variance res²/12 to the noise's.
    np.testing.assert_allclose(readings.std(axis=0), math.sqrt(0.5**2 + 0.125**2 / 12), rtol=0.03)


def test_noise_is_repeatable_from_its_seed_and_changes_with_it() -> None:
    def series(seed: int) -> np.ndarray:
        chain = SensorChain(SensorParams(position_noise=1e-4, force_noise=0.2, seed=seed), L)
        sensed = [chain.sense(_truth(k, _ramp(k))) for k in range(100)]
        return np.array([np.concatenate([m.q, m.f_ext]) for m in sensed])

    np.testing.assert_array_equal(series(7), series(7))
    assert not np.array_equal(series(7), series(8))


def test_actuator_applies_each_command_exactly_k_periods_later() -> None:
    delay = ActuatorDelay(2)
    applied = [delay.apply((float(k), -float(k))) for k in range(6)]
    assert applied == [(0.0, 0.0), (0.0, 0.0), (0.0, 0.0), (1.0, -1.0), (2.0, -2.0), (3.0, -3.0)]
    assert ActuatorDelay(0).apply((4.0, 5.0)) == (4.0, 5.0)


def test_bad_sensor_parameters_raise() -> None:
    with pytest.raises(ParameterError, match="one of ideal, difference, filtered"):
        SensorParams(velocity="kalman")
    with pytest.raises(ParameterError):
        SensorParams(force_noise=-1.0)
    with pytest.raises(ParameterError):
        ActuatorDelay(-1)


def test_world_samples_once_per_period_and_keeps_the_truth_apart() -> None:
    noisy = {"noise.force": 1.0, "sensors.encoder_resolution": 2**16, "noise.seed": 3}
    a, b = world_from_parameters(noisy), world_from_parameters(noisy)
    # Asking twice in one period (a simulator re-offering state 0) draws no new noise.
    first = a.measurement()
    assert a.measurement() is first
    for _ in range(20):
        a.measurement()
        a.step((1.0, 0.5))
        b.step((1.0, 0.5))  # never read: the sensors sample all the same
    np.testing.assert_array_equal(a.measurement().f_ext, b.measurement().f_ext)
    np.testing.assert_array_equal(a.truth().q, a.plant.q)
    assert not np.array_equal(a.measurement().q, a.truth().q)


def test_world_applies_commands_through_the_actuator_delay() -> None:
    late, now = world_from_parameters({"actuator.delay_steps": 1}), world_from_parameters({})
    late.step((10.0, 5.0))
    assert np.all(late.plant.dq == 0.0)  # the first period gets the zero torque before any command
    late.step((0.0, 0.0))
    now.step((10.0, 5.0))
    np.testing.assert_array_equal(late.truth().tau, [10.0, 5.0])
    assert np.linalg.norm(late.plant.dq) > 0.0
    np.testing.assert_allclose(late.plant.dq, now.plant.dq, rtol=1e-12)


def test_a_tool_frame_sensor_reports_the_force_rotated_by_the_arm_plus_its_bias() -> None:
    chain = SensorChain(SensorParams(wrench_frame="tool", force_bias=(1.5, -2.0)), L)
    q = np.array([0.4, 1.1])
    f = np.array([3.0, 40.0])
    sensed = chain.sense(_truth(0, q, f=f))
    c, s = math.cos(q[0] + q[1]), math.sin(q[0] + q[1])
    # R(−(q1 + q2)) F_e + bias; the controller's tool_to_base of (reading − offset) gives F_e back.
    np.testing.assert_allclose(sensed.f_ext, [c * 3.0 + s * 40.0 + 1.5, -s * 3.0 + c * 40.0 - 2.0], rtol=1e-12)
    back = tool_to_base((sensed.f_ext[0] - 1.5, sensed.f_ext[1] + 2.0), q[0], q[1])
    np.testing.assert_allclose(back, f, rtol=1e-12)
    np.testing.assert_array_equal(sensed.q, q)  # nothing else of an ideal chain changes
    assert not SensorParams(force_bias=(0.0, 0.1)).ideal and not SensorParams(wrench_frame="tool").ideal


def test_a_measured_effort_is_the_applied_torque_plus_its_noise() -> None:
    chain = SensorChain(SensorParams(effort="measured", effort_noise=0.05, force_noise=0.2, seed=2), L)
    tau = (4.0, -1.5)
    truth = [Measurement(k * L, (0.1, 0.2), (0.0, 0.0), tau, (0.0, 0.0)) for k in range(20000)]
    sensed = [chain.sense(m) for m in truth]
    err = np.array([m.tau for m in sensed]) - tau
    np.testing.assert_allclose(err.mean(axis=0), [0.0, 0.0], atol=2e-3)
    np.testing.assert_allclose(err.std(axis=0), [0.05, 0.05], rtol=0.03)
    # Each period draws the force's two normals, then the effort's, from the one stream.
    z = np.random.default_rng(2).standard_normal((3, 4))
    np.testing.assert_array_equal([m.f_ext for m in sensed[:3]], 0.0 + 0.2 * z[:, :2])
    np.testing.assert_array_equal([m.tau for m in sensed[:3]], tau + (0.0 + 0.05 * z[:, 2:]))
    # noise.effort applies to a measured effort only; an applied one is the torque itself.
    assert SensorParams(effort_noise=0.05).ideal
    assert SensorChain(SensorParams(effort="measured"), L).sense(truth[0]) is truth[0]


def test_bad_driver_sensor_parameters_raise() -> None:
    with pytest.raises(ParameterError, match="one of base, tool"):
        SensorParams(wrench_frame="world")
    with pytest.raises(ParameterError, match="one of applied, measured"):
        SensorParams(effort="estimated")
    with pytest.raises(ParameterError, match="force_bias"):
        SensorParams(force_bias=(math.nan, 0.0))


def test_a_bias_set_while_running_is_in_the_next_period_and_the_payload_with_it() -> None:
    world = world_from_parameters({"sensors.force_bias": [0.0, 0.0]})
    assert world.measurement().f_ext == (0.0, 0.0)
    values = {"payload_mass": 2.0, "sensors.force_bias": [0.5, -0.25]}
    world.set_runtime(values)
    assert world.measurement().f_ext == (0.0, 0.0)  # this period was sensed already
    world.step((0.0, 0.0))
    assert world.measurement().f_ext == (0.5, -0.25)
    assert world.plant.params.arm.payload_mass == 2.0
