"""UrdfPlant (imcic_ros/sim/urdf): the planar arm's plant against the planar closed-form plant (imcic_ros.sim.plant),
the wall plane against the planar wall, physics on the Panda (energy, gravity held, a steady
push, stiction), the sensors and the errors."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from imcic_ros.core.arm import ArmModel
from imcic_ros.core.robot import UrdfArm, planar_arm_urdf
from imcic_ros.errors import ParameterError, SimulationError
from imcic_ros.sim.plant import Friction, Plant, PlantParams
from imcic_ros.sim.urdf import JointFriction, SensorParams, UrdfPlant, WallPlane
from imcic_ros.sim.urdf.integration import BWD, FWD, STUCK, PlantDynamics
from imcic_ros.sim.wall import Wall

ROOT = Path(__file__).resolve().parents[1]
FINGERS = {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}
Q0_PANDA = np.array([0.0, -0.5, 0.0, -2.0, 0.0, 1.6, 0.8])


def panda(gravity: float = 0.0) -> UrdfArm:
    return UrdfArm(ROOT / "urdf" / "panda.urdf", base_frame="panda_link0", tool_frame="panda_link8",
                   locked_joints=FINGERS, gravity=(0.0, 0.0, -gravity))


def planar_pair(params: PlantParams, q0: np.ndarray, dq0: np.ndarray | None = None) -> tuple[Plant, UrdfPlant]:
    """the closed-form plant of `params` and the UrdfPlant of the same arm, wall, friction and steps."""
    arm, wall, fr = params.arm, params.wall, params.friction
    closed = Plant(params, q0, dq0)
    urdf = UrdfArm(planar_arm_urdf(arm), base_frame="base_link", tool_frame="tool_link",
                   gravity=(0.0, -arm.gravity, 0.0)).with_payload(arm.payload_mass)
    plant = UrdfPlant(
        urdf,
        wall=WallPlane(point=(0.0, wall.y, 0.0), normal=(0.0, -1.0, 0.0), stiffness=wall.stiffness,
                       damping=wall.damping),
        friction=JointFriction(fr.coulomb, fr.viscous, fr.smoothing_velocity, fr.model),
        period=params.period,
        substeps=closed.substeps,
    )
    plant.reset(q0, dq0)
    return closed, plant


# ---- the wall plane -----------------------------------------------------------------------
@pytest.mark.parametrize("damping", [0.0, 300.0])
def test_the_plane_with_the_planar_normal_is_the_planar_wall_on_every_tip_state(damping: float) -> None:
    wall = Wall(0.45, 1.5e5, damping)
    plane = WallPlane(point=(0.0, 0.45, 0.0), normal=(0.0, -1.0, 0.0), stiffness=1.5e5, damping=damping)
    rng = np.random.default_rng(0)
    for _ in range(2000):
        x, y = rng.uniform(-0.5, 0.5), rng.uniform(0.44, 0.46)
        dx, dy = rng.uniform(-1.0, 1.0, 2)
        f = plane.force(np.array([x, y, 0.0]), np.array([dx, dy, 0.0]))
        assert (f[0], f[1], f[2]) == (0.0, wall.normal_force(y, dy), 0.0)
        assert plane.potential_energy(np.array([x, y, 0.0])) == wall.potential_energy(y)


def test_the_plane_pushes_along_its_normal_only_in_contact_and_its_friction_opposes_sliding() -> None:
    n = np.array([1.0, 2.0, 2.0]) / 3.0
    plane = WallPlane(point=(0.1, 0.2, 0.3), normal=(1.0, 2.0, 2.0), stiffness=1e4, friction=0.5,
                      friction_velocity=1e-3)
    np.testing.assert_allclose(plane.normal, n, rtol=0, atol=1e-15)
    a = np.array(plane.point)
    tangent = np.array([2.0, -1.0, 0.0]) / math.sqrt(5.0)
    assert not plane.force(a + 1e-3 * n, -n).any()  # outside, moving in: no force yet
    f = plane.force(a - 1e-3 * n, np.zeros(3))
    np.testing.assert_allclose(f, -10.0 * n, rtol=1e-12)  # the tool pushes into the wall
    f = plane.force(a - 1e-3 * n, 0.2 * tangent)
    np.testing.assert_allclose(f @ n, -10.0, rtol=1e-12)
    np.testing.assert_allclose(f - (f @ n) * n, 0.5 * 10.0 * math.tanh(0.2 / 1e-3) * tangent, rtol=1e-12)


def test_a_plane_without_a_normal_or_with_bad_values_is_refused() -> None:
    with pytest.raises(ParameterError, match="no direction"):
        WallPlane(normal=(0.0, 0.0, 0.0))
    for bad in ({"point": (0.0, 1.0)}, {"stiffness": -1.0}, {"friction": math.nan}, {"friction_velocity": 0.0}):
        with pytest.raises(ParameterError):
            WallPlane(**bad)  # type: ignore[arg-type]


# ---- the planar arm against the closed-form plant ----------------------------------------------
def _agree(closed: Plant, plant: UrdfPlant, torque, steps: int = 1000) -> float:  # type: ignore[no-untyped-def]
    worst = 0.0
    for k in range(steps):
        tau = torque(k, closed)
        closed.step(tau)
        plant.step(tau)
        worst = max(worst, float(np.max(np.abs(closed.q - plant.q))), float(np.max(np.abs(closed.dq - plant.dq))),
                    abs(closed.contact_force()[1] - plant.contact_force()[1]) / 1e5)
    return worst


def _push(arm: ArmModel, y0: float = 0.25):  # type: ignore[no-untyped-def]
    """A Cartesian PD on the closed form's state from (0.3, y0) towards a point 3 cm beyond the
    wall, then along it."""
    def torque(k: int, closed: Plant) -> np.ndarray:
        q, dq = closed.q, closed.dq
        x, jac = arm.forward_kinematics(q), arm.jacobian(q)
        xd = np.array([0.3 - 0.2 * k / 1000, y0 + (0.48 - y0) * min(1.0, k / 400)])
        return jac.T @ (2000.0 * (xd - x) - 100.0 * (jac @ dq)) + arm.gravity_torque(q)
    return torque


@pytest.mark.parametrize("payload, gravity, damping", [(0.0, 0.0, 0.0), (6.0, 9.81, 0.0), (6.0, 0.0, 300.0)])
def test_the_planar_plant_is_the_closed_form_plant_in_contact(payload: float, gravity: float, damping: float) -> None:
    arm = ArmModel(payload_mass=payload, gravity=gravity)
    params = PlantParams(arm=arm, wall=Wall(damping=damping))
    closed, plant = planar_pair(params, arm.inverse_kinematics(np.array([0.3, 0.25])))
    assert _agree(closed, plant, _push(arm)) < 1e-9
    assert plant.contact_force()[1] > 50.0  # pressed against the wall at the end
    assert plant.friction.model == "stick_slip" and closed.substeps == plant.substeps


def test_the_planar_plant_is_the_closed_form_plant_in_free_motion_with_stick_and_slip() -> None:
    params = PlantParams(arm=ArmModel(gravity=9.81), wall=Wall(y=2.0))  # out of reach
    q0 = np.array([0.5, 1.2])
    closed, plant = planar_pair(params, q0, np.array([1.5, -2.0]))

    def torque(k: int, closed: Plant) -> np.ndarray:  # below, then above, the Coulomb torques
        return np.array([1.5 * math.sin(0.004 * k), 4.0 * math.sin(0.006 * k)]) + params.arm.gravity_torque(closed.q)

    stuck = 0
    for k in range(1000):
        assert _agree(closed, plant, lambda _k, c, k=k: torque(k, c), steps=1) < 1e-9
        stuck += int(not plant.dq.all())
    assert stuck > 100  # the joints stick and slip


def test_the_planar_plant_with_smoothed_friction_is_the_closed_form_plant() -> None:
    params = PlantParams(arm=ArmModel(), friction=Friction(model="tanh", smoothing_velocity=1e-2))
    closed, plant = planar_pair(params, params.arm.inverse_kinematics(np.array([0.3, 0.44])))
    assert _agree(closed, plant, _push(params.arm, 0.44), steps=300) < 1e-9
    assert plant.contact_force()[1] > 0.0


def test_the_automatic_substeps_are_the_planar_plants_on_the_planar_arm() -> None:
    for wall in (Wall(), Wall(stiffness=1.5e7, damping=3000.0)):
        params = PlantParams(arm=ArmModel(), wall=wall)
        closed, plant = planar_pair(params, np.array([0.5, 1.2]))
        automatic = UrdfPlant(plant.arm, wall=plant.wall, friction=plant.friction)
        assert automatic.substeps == closed.substeps


# ---- physics on the Panda -----------------------------------------------------------------
def test_kinetic_energy_is_kept_without_friction_wall_command_and_gravity() -> None:
    plant = UrdfPlant(panda(), friction=JointFriction.none(7))
    plant.reset(Q0_PANDA, np.array([0.8, -0.6, 1.0, 0.7, -1.2, 0.9, 1.5]))
    e0 = plant.kinetic_energy()
    drift = 0.0
    for _ in range(1000):
        plant.step(np.zeros(7))
        drift = max(drift, abs(plant.kinetic_energy() - e0))
    assert drift < 1e-8 * e0
    assert plant.t == 1.0 and plant.steps == 1000


def test_with_gravity_the_gravity_torque_holds_the_arm_still() -> None:
    arm = panda(gravity=9.81)
    plant = UrdfPlant(arm, q0=Q0_PANDA)
    for _ in range(1000):
        plant.step(arm.gravity_torque(plant.q))
    np.testing.assert_allclose(plant.q, Q0_PANDA, rtol=0, atol=1e-10)
    np.testing.assert_allclose(plant.dq, 0.0, rtol=0, atol=1e-9)


@pytest.mark.parametrize("normal", [(0.0, 0.0, 1.0), (0.3, -0.2, 1.0)])
def test_pushing_into_the_plane_gives_the_commanded_force(normal: tuple[float, float, float]) -> None:
    arm = panda(gravity=9.81)
    p0 = arm.forward_kinematics(Q0_PANDA)[0]
    wall = WallPlane(point=tuple(p0), normal=normal, damping=300.0)  # type: ignore[arg-type]
    command = -20.0 * np.array(wall.normal)  # N: the tool pushes into the wall
    plant = UrdfPlant(arm, wall=wall, friction=JointFriction.of(arm, viscous=[2.0] * 7), q0=Q0_PANDA)
    forces = []
    for k in range(1500):
        plant.step(arm.gravity_torque(plant.q) + arm.jacobian(plant.q)[:3].T @ command)
        if k >= 1400:
            forces.append(plant.contact_force())
    steady = np.mean(forces, axis=0)
    np.testing.assert_allclose(steady, command, rtol=0, atol=0.01 * 20.0)
    wrench = plant.read().wrench
    np.testing.assert_allclose(wrench[:3], arm.forward_kinematics(plant.q)[1].T @ plant.contact_force(), atol=1e-12)
    assert not wrench[3:].any()


def test_a_torque_below_stiction_leaves_a_joint_still_and_one_above_moves_it() -> None:
    arm = panda()
    friction = JointFriction.of(arm, coulomb=[5.0] * 7)
    plant = UrdfPlant(arm, friction=friction, q0=Q0_PANDA)
    tau = np.zeros(7)
    tau[1] = 4.9
    for _ in range(200):
        plant.step(tau)
    assert np.array_equal(plant.q, Q0_PANDA) and not plant.dq.any()
    tau[1] = 6.0
    plant.step(tau)
    assert plant.dq[1] > 0.0


def test_the_modes_of_joints_at_rest_are_the_one_consistent_combination() -> None:
    """Every joint at rest: of the 3⁷ combinations of stuck / sliding ±, exactly one agrees with
    the set-valued Coulomb law, and `select_mode` finds it."""
    arm = panda()
    rng = np.random.default_rng(3)
    for _ in range(12):
        c = rng.uniform(0.5, 3.0, 7)
        dynamics = PlantDynamics(arm, None, JointFriction.of(arm, coulomb=c, viscous=[0.0] * 7))
        q = Q0_PANDA + rng.uniform(-0.3, 0.3, 7)
        tau = rng.uniform(-1.5, 1.5, 7) * c
        m = arm.mass_matrix(q)
        consistent = []
        for combo in itertools.product((STUCK, FWD, BWD), repeat=7):
            s = np.array(combo)
            stuck, move = s == STUCK, s != STUCK
            acc, hold = np.zeros(7), tau.copy()
            if move.any():
                acc[move] = np.linalg.solve(m[np.ix_(move, move)], tau[move] - c[move] * s[move])
                hold[stuck] = tau[stuck] - m[np.ix_(stuck, move)] @ acc[move]
            if np.all(np.abs(hold[stuck]) <= c[stuck]) and np.all(s[move] * acc[move] > 0.0):
                consistent.append(combo)
        assert len(consistent) == 1
        assert tuple(dynamics.select_mode(q, np.zeros(7), tau)) == consistent[0]


def test_a_sliding_joint_stops_exactly_and_stays_stopped() -> None:
    arm = panda()
    plant = UrdfPlant(arm, friction=JointFriction.of(arm, coulomb=[5.0] * 7, viscous=[0.5] * 7))
    dq0 = np.zeros(7)
    dq0[3] = 0.3
    plant.reset(Q0_PANDA, dq0)
    for _ in range(500):
        plant.step(np.zeros(7))
    assert not plant.dq.any()
    q_stopped = plant.q
    plant.step(np.zeros(7))
    assert np.array_equal(plant.q, q_stopped)


# ---- sensors ------------------------------------------------------------------------------
def test_ideal_sensors_read_the_truth_with_the_urdf_joint_names() -> None:
    arm = panda()
    plant = UrdfPlant(arm, q0=Q0_PANDA)
    plant.step(np.ones(7))
    reading, truth = plant.read(), plant.state()
    assert reading.joint_names == arm.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    assert np.array_equal(reading.position, truth.q) and np.array_equal(reading.velocity, truth.dq)
    assert np.array_equal(reading.effort, np.ones(7)) and reading.t == truth.t


def test_the_sensor_chain_quantises_differences_biases_delays_and_repeats_its_noise() -> None:
    arm = panda()
    sensors = SensorParams(encoder_resolution=2**12, velocity="difference", force_resolution=0.125,
                           wrench_bias=(1.0, 0.0, 0.0, 0.0, 0.0, 0.5), delay_steps=1)
    plant = UrdfPlant(arm, sensors=sensors, q0=Q0_PANDA)
    step = 2.0 * math.pi / 2**12
    first = plant.read()
    np.testing.assert_array_equal(first.position, np.floor(Q0_PANDA / step) * step)
    np.testing.assert_array_equal(first.wrench, [1.0, 0.0, 0.0, 0.0, 0.0, 0.5])
    plant.step(np.full(7, 5.0))
    delayed = plant.read()
    assert delayed.t == plant.t and np.array_equal(delayed.position, first.position)  # one period late
    plant.step(np.full(7, 5.0))
    now = plant.read()
    assert np.all(np.abs(now.velocity - (now.position - delayed.position) / plant.period) < 1e-9)

    noisy = SensorParams(position_noise=1e-3, force_noise=0.1, moment_noise=0.01, seed=7)
    runs = []
    for _ in range(2):
        plant = UrdfPlant(arm, sensors=noisy, q0=Q0_PANDA)
        runs.append([plant.read() for _ in range(1)] + [plant.step(np.zeros(7)) and plant.read() for _ in range(3)])
    for a, b in zip(*runs):
        assert np.array_equal(a.position, b.position) and np.array_equal(a.wrench, b.wrench)
    assert runs[0][0].wrench[3:].any() and not np.array_equal(runs[0][0].position, Q0_PANDA)
    assert plant.read() is plant.read()  # sensed once per step


# ---- errors -------------------------------------------------------------------------------
def test_bad_plant_inputs_are_refused_with_the_reason() -> None:
    arm = panda()
    with pytest.raises(ParameterError, match="7 finite values"):
        UrdfPlant(arm).step(np.zeros(6))
    with pytest.raises(ParameterError, match="finite"):
        UrdfPlant(arm).step(np.full(7, math.nan))
    with pytest.raises(ParameterError, match="one per joint"):
        JointFriction.of(arm, coulomb=[1.0, 2.0])
    with pytest.raises(ParameterError, match=r"friction\.model"):
        JointFriction.of(arm, model="lugre")
    with pytest.raises(ParameterError, match="unstable"):
        UrdfPlant(arm, wall=WallPlane(stiffness=1.5e9), substeps=1)
    with pytest.raises(ParameterError, match="wrench_bias"):
        SensorParams(wrench_bias=(0.0, 0.0))


def _torques_until_refused(plant: UrdfPlant | Plant, joints: int, torque: float) -> tuple[int, np.ndarray]:
    """Step `plant` with ±`torque` on every joint (a seeded sign per step, as a law diverged to its
    limit commands it) until a step is refused: (the refused step's number, the state kept)."""
    rng = np.random.default_rng(0)
    for k in range(200):
        before = np.concatenate([plant.q, plant.dq])
        try:
            plant.step(rng.choice([-torque, torque], size=joints))
        except SimulationError as err:
            assert np.array_equal(np.concatenate([plant.q, plant.dq]), before), "the refused step moved the state"
            assert "diverged" in str(err) and "effort_limit" in str(err), err
            return k, before
        assert np.all(np.isfinite(plant.q)) and np.all(np.isfinite(plant.dq)), f"NaN integrated at step {k}"
    raise AssertionError(f"{torque:g} N·m for 200 steps never diverged: no test of the refusal")


def test_a_step_the_integration_cannot_hold_is_refused_and_never_integrates_nan() -> None:
    # The realtime Panda's NaN: a law diverged under one period of delay, its torque at the
    # in-process runs' 1e4 N·m on every joint (beyond the Panda's 87 / 12 N·m); one RK4 step per
    # period then leaves the finite numbers within a few dozen steps.
    plant = UrdfPlant(panda(), q0=Q0_PANDA)
    assert plant.substeps == 1
    k, state = _torques_until_refused(plant, 7, 1e4)
    assert k < 50 and np.all(np.isfinite(state))
    assert plant.steps == k and np.all(np.isfinite(plant.state().tool_position))
    closed = Plant(PlantParams(), np.array([0.3, 1.2]))  # the planar plant: the same refusal
    k, state = _torques_until_refused(closed, 2, 1e6)
    assert closed.steps == k and np.all(np.isfinite(state))
