"""The plant against physics: its compiled dynamics against the arm model, energy balance,
dissipation, convergence of the integrator, the wall."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from imcic_ros.core.arm import ArmModel
from imcic_ros.errors import ParameterError
from imcic_ros.sim.dynamics import joint_acceleration, mode_acceleration
from imcic_ros.sim.plant import (
    Friction,
    Plant,
    PlantParams,
    auto_substeps,
    check_substeps,
    plant_from_parameters,
)
from imcic_ros.sim.wall import Wall

RNG = np.random.default_rng(3)
NO_FRICTION = Friction((0.0, 0.0), (0.0, 0.0))
SMOOTH = Friction(smoothing_velocity=0.01, model="tanh")


def _expected_acceleration(params: PlantParams, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> np.ndarray:
    arm, fr, wall = params.arm, params.friction, params.wall
    x, jac = arm.forward_kinematics(q), arm.jacobian(q)
    fe = np.array([0.0, wall.normal_force(float(x[1]), float(jac[1] @ dq))])
    rhs = tau - arm.coriolis(q, dq) - arm.gravity_torque(q) - fr.torque(dq) - jac.T @ fe
    return np.linalg.solve(arm.mass_matrix(q), rhs)


def test_compiled_dynamics_equal_the_arm_model_with_friction_and_wall() -> None:
    for friction in (SMOOTH, Friction()):
        params = PlantParams(
            arm=ArmModel(payload_mass=2.0, gravity=9.81), wall=Wall(0.45, 1.5e5, 300.0), friction=friction
        )
        c = Plant(params, np.zeros(2))._c
        for _ in range(50):
            q = np.array([RNG.uniform(0.5, 2.0), RNG.uniform(0.2, 2.5)])
            dq, tau = RNG.uniform(-1, 1, 2), RNG.uniform(-20, 20, 2)
            expected = _expected_acceleration(params, q, dq, tau)
            args = (q[0], q[1], dq[0], dq[1], tau[0], tau[1])
            if friction.model == "tanh":
                got = [f(c, *args) for f in (joint_acceleration, joint_acceleration.py_func)]
            else:  # both joints sliding: the modes are the signs of q̇
                modes = (int(np.sign(dq[0])), int(np.sign(dq[1])))
                got = [f(c, *modes, *args) for f in (mode_acceleration, mode_acceleration.py_func)]
            for g in got:
                np.testing.assert_allclose(g, expected, rtol=1e-9, atol=1e-9)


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
        plant = _bounce_plant(substeps, SMOOTH)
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


def test_bad_plant_parameters_raise() -> None:
    with pytest.raises(ParameterError):
        replace(PlantParams(), substeps=-1)
    with pytest.raises(ParameterError):
        Friction(smoothing_velocity=0.0)
    with pytest.raises(ParameterError, match="one of stick_slip, tanh"):
        Friction(model="lugre")


# ---- stiction ------------------------------------------------------------------------------
LOCKED = (1e3, 3.08)  # joint 1's Coulomb friction so large that it never slips


def _one_joint_plant(coulomb: tuple[float, float] = LOCKED, dq0: tuple[float, float] = (0.0, 0.0)) -> Plant:
    """Joint 1 held by its friction, so joint 2 is a 1-DOF rotor of inertia a2 (M22 does not
    depend on q): closed-form answers for Coulomb + viscous friction."""
    params = PlantParams(friction=Friction(coulomb, (0.614, 0.614)), wall=Wall(5.0))  # the wall out of reach
    return Plant(params, np.array([0.5, 1.2]), np.array(dq0))


def test_a_joint_at_rest_stays_exactly_at_rest_below_the_coulomb_torque() -> None:
    plant = plant_from_parameters({})
    q0 = plant.q.copy()
    c = np.array(plant.params.friction.coulomb)
    for _ in range(500):
        plant.step(0.9 * c * np.array([1.0, -1.0]))
    np.testing.assert_array_equal(plant.q, q0)
    np.testing.assert_array_equal(plant.dq, [0.0, 0.0])


def test_a_joint_breaks_away_above_the_coulomb_torque_as_the_closed_form_says() -> None:
    plant = _one_joint_plant()
    a2, c2, b2 = plant.params.arm.coefficients[1], 3.08, 0.614
    tau2 = 1.5 * c2
    q1 = plant.q[0]
    for _ in range(300):
        plant.step(np.array([0.0, tau2]))
    t = 0.3
    w_inf = (tau2 - c2) / b2
    w = w_inf * (1.0 - math.exp(-b2 * t / a2))
    travel = w_inf * (t - a2 / b2 * (1.0 - math.exp(-b2 * t / a2)))
    assert plant.q[0] == q1 and plant.dq[0] == 0.0  # joint 1 stays stuck
    assert plant.dq[1] == pytest.approx(w, rel=1e-9)
    assert plant.q[1] - 1.2 == pytest.approx(travel, rel=1e-9)


def test_a_sliding_joint_stops_exactly_when_the_closed_form_says_and_stays() -> None:
    w0 = 2.0
    plant = _one_joint_plant(dq0=(0.0, w0))
    a2, c2, b2 = plant.params.arm.coefficients[1], 3.08, 0.614
    tau = 0.5 * c2  # pushing forwards, below c2: the joint slows down, stops and does not restart
    # a2 ẇ = τ − c2 − b2 w = −b2 (w + k), k = (c2 − τ)/b2, until w = 0 at t* = (a2/b2)·ln(1 + w0/k).
    k = (c2 - tau) / b2
    t_stop = a2 / b2 * math.log(1.0 + w0 / k)
    travel = (w0 + k) * a2 / b2 * (1.0 - math.exp(-b2 * t_stop / a2)) - k * t_stop
    n = math.ceil(t_stop / 1e-3) + 100
    speeds = []
    for _ in range(n):
        plant.step(np.array([0.0, tau]))
        speeds.append(float(plant.dq[1]))
    assert plant.q[1] - 1.2 == pytest.approx(travel, rel=1e-9)
    stopped = [i for i, v in enumerate(speeds) if v == 0.0]
    assert stopped == list(range(math.floor(t_stop / 1e-3), n))  # from the period of t* on, at rest
    assert all(v > 0.0 for v in speeds[: stopped[0]])


def test_default_substeps_come_from_the_stiffest_mode_and_unstable_ones_are_refused() -> None:
    sharp = Friction(smoothing_velocity=1e-3, model="tanh")
    assert auto_substeps(PlantParams()) == 1  # the wall, ~270 rad/s, is the stiffest mode
    assert auto_substeps(PlantParams(friction=sharp)) > 50  # the tanh slope c/v_s at rest
    with pytest.raises(ParameterError, match=r"integrator.substeps = 4 is unstable.*outside the RK4 stability region"):
        check_substeps(PlantParams(friction=sharp, substeps=4))
    with pytest.raises(ParameterError, match="unstable"):
        plant_from_parameters({"friction.model": "tanh", "integrator.substeps": 4})
    check_substeps(PlantParams(friction=sharp, substeps=auto_substeps(PlantParams(friction=sharp))))
    plant = plant_from_parameters({"friction.model": "tanh"})
    assert plant.substeps == auto_substeps(PlantParams(friction=sharp))
