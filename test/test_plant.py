"""The plant against physics: its compiled dynamics against the arm model, energy balance,
dissipation, convergence of the integrator, the wall."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from imcic_ros.arm import ArmModel
from imcic_ros.errors import ParameterError
from sim_node.plant import Friction, Plant, PlantParams, joint_acceleration, plant_from_parameters
from sim_node.wall import Wall

RNG = np.random.default_rng(3)
NO_FRICTION = Friction((0.0, 0.0), (0.0, 0.0))


def test_compiled_dynamics_equal_the_arm_model_with_friction_and_wall() -> None:
    params = PlantParams(arm=ArmModel(payload_mass=2.0, gravity=9.81), wall=Wall(0.45, 1.5e5, 300.0))
    plant = Plant(params, np.zeros(2))
    arm, fr, wall = params.arm, params.friction, params.wall
    for _ in range(50):
        q = np.array([RNG.uniform(0.5, 2.0), RNG.uniform(0.2, 2.5)])
        dq, tau = RNG.uniform(-1, 1, 2), RNG.uniform(-20, 20, 2)
        x, jac = arm.forward_kinematics(q), arm.jacobian(q)
        fe = np.array([0.0, wall.normal_force(float(x[1]), float(jac[1] @ dq))])
        rhs = tau - arm.coriolis(q, dq) - arm.gravity_torque(q) - fr.torque(dq) - jac.T @ fe
        expected = np.linalg.solve(arm.mass_matrix(q), rhs)
        for fn in (joint_acceleration, joint_acceleration.py_func):
            got = fn(plant._c, q[0], q[1], dq[0], dq[1], tau[0], tau[1])
            np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-9)


def _bounce_plant(substeps: int = 4, friction: Friction = NO_FRICTION) -> Plant:
    """The arm just below the wall, moving up into it, no input."""
    params = PlantParams(friction=friction, substeps=substeps)
    q0 = params.arm.inverse_kinematics(np.array([0.25, 0.44]))
    dq0 = np.linalg.solve(params.arm.jacobian(q0), np.array([0.05, 0.3]))
    return Plant(params, q0, dq0)


def test_energy_is_conserved_without_friction_and_input_through_wall_contact() -> None:
    plant = _bounce_plant()
    e0 = plant.energy()
    touched = False
    for _ in range(1000):
        plant.step(np.zeros(2))
        touched |= plant.contact_force()[1] > 0
        assert abs(plant.energy() - e0) < 1e-4 * e0
    assert touched, "the test must pass through the wall contact"


def test_friction_only_dissipates_energy() -> None:
    plant = _bounce_plant(friction=Friction())
    energies = [plant.energy()]
    for _ in range(500):
        plant.step(np.zeros(2))
        energies.append(plant.energy())
    assert np.all(np.diff(energies) <= 1e-9)
    assert energies[-1] < 0.5 * energies[0]


def test_integrator_converges_at_high_order_as_the_step_shrinks() -> None:
    def final(substeps: int) -> np.ndarray:
        plant = _bounce_plant(substeps, Friction())
        for _ in range(200):
            plant.step(np.array([3.0, -1.0]))
        return np.concatenate([plant.q, plant.dq])

    ref = final(64)
    errors = [np.max(np.abs(final(n) - ref)) for n in (2, 4, 8)]
    assert errors[0] > errors[1] > errors[2]
    # Fourth order would give a factor 16 per halving; the kink of the wall force at contact
    # costs some of it. A first-order scheme would give 2.
    assert errors[0] / errors[1] > 6 and errors[1] / errors[2] > 6


def test_wall_pushes_only_while_penetrated_and_never_pulls() -> None:
    wall = Wall(0.45, 1.5e5, 500.0)
    assert wall.normal_force(0.44, 1.0) == 0.0
    assert wall.normal_force(0.451, 0.0) == pytest.approx(150.0)
    assert wall.normal_force(0.451, -10.0) == 0.0  # the damper would pull: clipped
    with pytest.raises(ParameterError):
        Wall(0.45, -1.0)


def test_payload_change_takes_effect_from_the_next_step() -> None:
    a, b = plant_from_parameters({}), plant_from_parameters({})
    b.set_payload(6.0)
    tau = np.array([5.0, 2.0])
    a.step(tau)
    b.step(tau)
    assert np.linalg.norm(b.dq) < np.linalg.norm(a.dq)


def test_non_finite_torque_is_refused() -> None:
    plant = plant_from_parameters({})
    with pytest.raises(ParameterError, match="non-finite"):
        plant.step(np.array([math.nan, 0.0]))


def test_initial_state_is_at_rest_at_the_initial_position() -> None:
    plant = plant_from_parameters({"initial_position": [0.2, 0.3]})
    np.testing.assert_allclose(plant.params.arm.forward_kinematics(plant.q), [0.2, 0.3], atol=1e-12)
    assert plant.q[1] > 0 and np.all(plant.dq == 0)


def test_sensor_noise_is_added_to_measurements_only_and_is_repeatable() -> None:
    noisy = {"noise.position": 1e-3, "noise.force": 0.5, "noise.seed": 11}
    a, b, clean = plant_from_parameters(noisy), plant_from_parameters(noisy), plant_from_parameters({})
    ma, mb = a.measure(), b.measure()
    np.testing.assert_array_equal(ma.q, mb.q)
    assert not np.allclose(ma.q, clean.measure().q)
    np.testing.assert_array_equal(a.q, clean.q)


def test_bad_plant_parameters_raise() -> None:
    with pytest.raises(ParameterError):
        replace(PlantParams(), substeps=0)
    with pytest.raises(ParameterError):
        Friction(smoothing_velocity=0.0)
