"""The task space of any dimension (imcic_ros/core/task_space): the log map against known
rotations, the task errors, the operational-space quantities and the null-space posture on the
Panda against UrdfArm and against physics, the cap near a singularity, and the planar adapter
against the paper arm's closed form and the 2-D laws' task quantities."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from imcic_ros.core.arm import ArmModel
from imcic_ros.core.laws import ArmState, model_based_torque
from imcic_ros.core.robot import UrdfArm, planar_arm_urdf
from imcic_ros.core.task_space import (
    DEFAULT_INERTIA_LIMIT,
    TASK_SPACES,
    NullspacePosture,
    OperationalSpace,
    PlanarArm,
    Pose,
    TaskSpace,
    compensated_torque,
    operational_space,
    operational_space_from_inverse,
    rotation_exp,
    rotation_log,
)
from imcic_ros.errors import ParameterError

URDF = Path(__file__).resolve().parents[1] / "urdf"
RTOL = 1e-9


@pytest.fixture(scope="module")
def panda() -> UrdfArm:
    return UrdfArm(URDF / "panda.urdf", base_frame="panda_link0", tool_frame="panda_link8",
                   locked_joints={"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0})


def random_states(arm: UrdfArm, count: int, seed: int = 0) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    lo, hi = arm.limits.position_lower, arm.limits.position_upper
    return [(rng.uniform(lo, hi), rng.uniform(-2.0, 2.0, arm.dof)) for _ in range(count)]


def unit(v: list[float]) -> np.ndarray:
    a = np.array(v, dtype=float)
    return a / np.linalg.norm(a)


def about_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


# ---- the log and exp maps ---------------------------------------------------------------
def test_the_log_is_zero_at_the_identity_and_the_rotation_vector_of_known_rotations() -> None:
    np.testing.assert_array_equal(rotation_log(np.eye(3)), np.zeros(3))
    np.testing.assert_allclose(rotation_log(about_z(1e-3)), [0.0, 0.0, 1e-3], rtol=1e-12, atol=0)
    np.testing.assert_allclose(rotation_log(about_z(-2e-7)), [0.0, 0.0, -2e-7], rtol=1e-12, atol=0)
    np.testing.assert_allclose(rotation_log(about_z(math.radians(170))), [0, 0, math.radians(170)], atol=1e-14)
    np.testing.assert_allclose(rotation_log(about_z(math.radians(-170))), [0, 0, -math.radians(170)], atol=1e-14)
    axis = unit([1.0, -2.0, 0.5])
    for angle in (1e-9, 0.01, 1.0, math.pi / 2, 2.0, math.radians(170), math.pi - 1e-6):
        # Rodrigues written out, independent of rotation_exp.
        k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
        r = np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * k @ k
        np.testing.assert_allclose(rotation_log(r), angle * axis, rtol=0, atol=1e-13 + 1e-9 * (angle > 3.14))
        np.testing.assert_allclose(rotation_exp(angle * axis), r, rtol=0, atol=1e-14)


def test_the_log_inverts_the_exp_at_every_angle_up_to_pi() -> None:
    rng = np.random.default_rng(3)
    for _ in range(2000):
        axis = unit(rng.normal(size=3).tolist())
        angle = rng.choice([rng.uniform(0.0, math.pi), math.pi * (1.0 - 10.0 ** rng.uniform(-12, -1))])
        np.testing.assert_allclose(rotation_log(rotation_exp(angle * axis)), angle * axis, rtol=0, atol=1e-12)
    half_turn = rotation_exp(math.pi * unit([0.0, 1.0, 1.0]))  # ±π a are the same rotation
    np.testing.assert_allclose(rotation_exp(rotation_log(half_turn)), half_turn, atol=1e-14)


def test_the_orientation_error_is_continuous_across_the_reference() -> None:
    task = TaskSpace("pose")
    ref = task.reference([0.4, 0.0, 0.5], rotation_exp(np.array([0.3, -1.2, 2.0])))
    axis = unit([0.2, 0.7, -0.4])
    steps = np.linspace(-1e-3, 1e-3, 41)
    errors = np.array([task.error(task.displace(ref, np.r_[0.0, 0.0, 0.0, s * axis]), ref)[3:] for s in steps])
    np.testing.assert_allclose(errors, steps[:, None] * axis, rtol=0, atol=1e-15)
    assert np.max(np.abs(np.diff(errors, axis=0))) <= 1.01 * (steps[1] - steps[0])  # no jump through zero


# ---- the kinds and their errors ---------------------------------------------------------
def test_the_kinds_their_dimensions_and_rows() -> None:
    assert {k: (TaskSpace(k).dimension, TaskSpace(k).rows, TaskSpace(k).orientation) for k in TASK_SPACES} == {
        "planar": (2, slice(0, 2), False), "position": (3, slice(0, 3), False), "pose": (6, slice(0, 6), True)}
    with pytest.raises(ParameterError, match="known task spaces: planar, position, pose"):
        TaskSpace("joint")
    with pytest.raises(ParameterError, match="inertia limit"):
        TaskSpace("pose", inertia_limit=0.0)
    with pytest.raises(ParameterError, match=r"6 coordinates and the arm only 2 joints.*planar"):
        TaskSpace("pose").check_arm(2)
    TaskSpace("planar").check_arm(2)
    jac, jdqd = np.arange(42.0).reshape(6, 7), np.arange(6.0)
    np.testing.assert_array_equal(TaskSpace("position").select(jac), jac[0:3])
    np.testing.assert_array_equal(TaskSpace("planar").select(jdqd), [0.0, 1.0])


def test_the_position_errors_and_rates() -> None:
    rng = np.random.default_rng(4)
    pose = Pose(rng.normal(size=3), rotation_exp(rng.normal(size=3)))
    twist, x_d = rng.normal(size=6), rng.normal(size=3)
    for kind, m in (("planar", 2), ("position", 3)):
        task = TaskSpace(kind)
        ref = task.reference(x_d[:m])
        np.testing.assert_array_equal(task.error(pose, ref), pose.position[:m] - x_d[:m])
        np.testing.assert_array_equal(task.error_rate(twist, x_d[:m]), twist[:m] - x_d[:m])
        delta = rng.normal(size=m)
        np.testing.assert_allclose(task.error(task.displace(ref, delta), ref), delta, rtol=0, atol=1e-15)
    with pytest.raises(ParameterError, match="planar reference has 2 coordinates"):
        TaskSpace("planar").reference([0.1, 0.2, 0.3])
    with pytest.raises(ParameterError, match="needs its rotation"):
        TaskSpace("pose").reference([0.1, 0.2, 0.3])


def test_the_pose_error_is_the_base_frame_rotation_vector_from_the_reference() -> None:
    task = TaskSpace("pose")
    r_d = rotation_exp(np.array([0.5, 0.1, -0.9]))
    ref = task.reference([0.3, -0.2, 0.6], r_d)
    np.testing.assert_array_equal(task.error(ref, ref), np.zeros(6))
    for angle in (0.05, math.radians(170)):
        w_tool = angle * unit([1.0, 1.0, -0.3])  # in the reference's (tool's) frame
        pose = Pose(ref.position + np.array([0.01, 0.0, -0.02]), r_d @ rotation_exp(w_tool))
        e = task.error(pose, ref)
        np.testing.assert_allclose(e[:3], [0.01, 0.0, -0.02], atol=1e-15)
        np.testing.assert_allclose(e[3:], r_d @ w_tool, rtol=0, atol=1e-13)  # log(R_dᵀ R) in the base frame
        np.testing.assert_allclose(np.linalg.norm(e[3:]), angle, rtol=1e-13)
    twist, w_d = np.arange(6.0), np.arange(6.0)[::-1]
    np.testing.assert_array_equal(task.error_rate(twist, w_d), twist - w_d)


def test_the_orientation_error_changes_at_the_angular_velocity_error_at_the_reference(panda: UrdfArm) -> None:
    """d/dt log(R R_dᵀ) = ω − ω_d where R = R_d (finite differences on the Panda's tool)."""
    task = TaskSpace("pose")
    q, dq = random_states(panda, 1, seed=8)[0]
    h = 1e-6
    ref = task.pose(panda.forward_kinematics(q))
    ahead = task.pose(panda.forward_kinematics(q + h * dq))
    behind = task.pose(panda.forward_kinematics(q - h * dq))
    rate = (task.error(ahead, ref) - task.error(behind, ref)) / (2.0 * h)
    np.testing.assert_allclose(rate, panda.jacobian(q) @ dq, rtol=0, atol=1e-7)


# ---- operational space on the Panda -----------------------------------------------------
@pytest.mark.parametrize("inertia_limit", [DEFAULT_INERTIA_LIMIT, 1e12])
@pytest.mark.parametrize("kind", list(TASK_SPACES))
def test_the_posture_torque_never_loads_the_task(panda: UrdfArm, kind: str, inertia_limit: float) -> None:
    """J M⁻¹ τ₀ = 0 wherever Λ is exact: every random state under a cap of 1e12, those the
    default cap leaves alone under it (all but a few near a singularity)."""
    task = TaskSpace(kind, inertia_limit)
    posture = NullspacePosture(np.zeros(7), stiffness=[40.0, 30.0, 30.0, 20.0, 10.0, 10.0, 5.0], damping=2.0)
    posture.check_arm(panda.dof)
    exact = 0
    for q, dq in random_states(panda, 50, seed=1):
        space = task.operational_space_of(panda, q)
        assert space.redundant
        if space.capped:
            continue
        exact += 1
        tau0 = posture.torque(space, q, dq)
        mass = panda.mass_matrix(q)
        tau_p = -posture.stiffness * q - posture.damping * dq
        scale = np.linalg.norm(space.jacobian @ np.linalg.solve(mass, tau_p))
        assert np.linalg.norm(space.jacobian @ np.linalg.solve(mass, tau0)) <= RTOL * scale
        n_proj = space.projector()
        np.testing.assert_allclose(n_proj @ tau_p, tau0, rtol=0, atol=1e-12 * np.linalg.norm(tau_p))
        np.testing.assert_allclose(n_proj @ n_proj, n_proj, rtol=0, atol=1e-9)  # a projector
        np.testing.assert_allclose(space.jacobian @ space.inverse, np.eye(task.dimension), rtol=0, atol=1e-9)
    assert exact >= (50 if inertia_limit > 1e6 else 45)


@pytest.mark.parametrize("kind", list(TASK_SPACES))
def test_the_operational_inertia_is_urdf_arms(panda: UrdfArm, kind: str) -> None:
    task = TaskSpace(kind)
    for q, _ in random_states(panda, 20, seed=2):
        inertia = task.operational_space_of(panda, q).inertia
        np.testing.assert_allclose(inertia, panda.operational_inertia(q, rows=task.rows), rtol=RTOL,
                                   atol=RTOL * np.abs(inertia).max())


@pytest.mark.parametrize("kind", list(TASK_SPACES))
def test_the_operational_space_from_m_inverse_is_the_one_from_m(panda: UrdfArm, kind: str) -> None:
    """From pinocchio's M⁻¹ (one product) as from M (a solve), the position task's Λ by its
    adjugate: the same quantities to rounding, capped alike near a singularity."""
    task = TaskSpace(kind)
    for q, _ in random_states(panda, 20, seed=6):
        jac = panda.jacobian(q)
        np.testing.assert_allclose(panda.mass_matrix_inverse(q) @ panda.mass_matrix(q), np.eye(7), atol=1e-9)
        a = task.operational_space(panda.mass_matrix(q), jac)
        b = task.operational_space_from_inverse(panda.mass_matrix_inverse(q), jac)
        assert a.capped == b.capped
        for x, y in zip(a[1:4], b[1:4]):
            np.testing.assert_allclose(y, x, rtol=1e-8, atol=1e-8 * np.abs(x).max())
    # exactly singular Λ⁻¹ (3 × 3): capped, finite
    jac = np.zeros((3, 7))
    jac[0, 0] = jac[1, 1] = 1.0
    singular = operational_space_from_inverse(np.eye(7), jac)
    assert singular.capped and np.all(np.isfinite(singular.inertia))
    np.testing.assert_allclose(np.linalg.eigvalsh(singular.inertia), [1.0, 1.0, DEFAULT_INERTIA_LIMIT])


@pytest.mark.parametrize("kind", list(TASK_SPACES))
def test_the_compensated_torque_realises_the_task_acceleration(panda: UrdfArm, kind: str) -> None:
    """Eq. (5) in n-D, through pinocchio's forward dynamics with the tool pressing with F_e."""
    task = TaskSpace(kind)
    rng = np.random.default_rng(5)
    posture = NullspacePosture(np.zeros(7), stiffness=20.0, damping=3.0)
    for q, dq in random_states(panda, 20, seed=3):
        state = panda.tool_state(q, dq)
        space = task.operational_space(panda.mass_matrix(q), state.jacobian)
        u, f_ext = rng.normal(size=task.dimension), rng.normal(size=task.dimension) * 10.0
        tau = compensated_torque(space, u, task.select(state.jacobian_dot_qdot), panda.nonlinear_torque(q, dq), f_ext)
        tau = tau + posture.torque(space, q, dq)
        qdd = panda.forward_dynamics(q, dq, tau - space.jacobian.T @ f_ext)  # the wall pushes back with F_e
        np.testing.assert_allclose(space.jacobian @ qdd + task.select(state.jacobian_dot_qdot), u, rtol=0,
                                   atol=1e-8 * (1.0 + np.abs(u).max()))


def test_a_singular_task_is_capped_continuously_and_non_finite_input_stays_non_finite() -> None:
    arm = PlanarArm(ArmModel())
    task = TaskSpace("planar")

    def space_at(q2: float) -> OperationalSpace:
        q = np.array([0.3, q2])
        return task.operational_space_of(arm, q)

    stretched = space_at(0.0)  # J singular: Λ unbounded along the arm
    assert stretched.capped
    assert np.all(np.isfinite(stretched.inertia)) and np.all(np.isfinite(stretched.inverse))
    assert np.max(np.linalg.eigvalsh(stretched.inertia)) == pytest.approx(DEFAULT_INERTIA_LIMIT, rel=1e-9)
    assert not space_at(0.5).capped
    # Across the cap's edge, Λ moves by as little as q does: no jump.
    edge = next(q2 for q2 in np.linspace(0.2, 0.0, 2001) if space_at(float(q2)).capped)
    a, b = space_at(float(edge)), space_at(float(edge) + 1e-4)
    assert a.capped and not b.capped
    assert np.abs(a.inertia - b.inertia).max() < 1e-2 * DEFAULT_INERTIA_LIMIT
    # A limit between Λ's largest eigenvalue and its trace caps nothing: Λ stays exact.
    model, q = ArmModel(), np.array([0.3, 1.0])
    exact = model.operational_inertia(q)
    largest = float(np.max(np.linalg.eigvalsh(exact)))
    assert largest * 1.001 < np.trace(exact)
    near = operational_space(model.mass_matrix(q), model.jacobian(q), inertia_limit=largest * 1.001)
    assert not near.capped
    np.testing.assert_allclose(near.inertia, exact, rtol=1e-12, atol=1e-12 * largest)
    below = operational_space(model.mass_matrix(q), model.jacobian(q), inertia_limit=largest * 0.5)
    assert below.capped
    np.testing.assert_allclose(np.linalg.eigvalsh(below.inertia), [np.min(np.linalg.eigvalsh(exact)), largest * 0.5])
    broken = operational_space(np.full((2, 2), np.nan), np.eye(2))
    assert not np.any(np.isfinite(broken.inertia))


def test_the_posture_parameters_are_checked() -> None:
    posture = NullspacePosture([0.1, 0.2, 0.3], stiffness=5.0)
    np.testing.assert_array_equal(posture.stiffness, [5.0, 5.0, 5.0])
    np.testing.assert_array_equal(posture.damping, [0.0, 0.0, 0.0])
    with pytest.raises(ParameterError, match=r"nullspace.stiffness must be one or 3 finite values >= 0"):
        NullspacePosture([0.1, 0.2, 0.3], stiffness=[1.0, -1.0, 1.0])
    with pytest.raises(ParameterError, match=r"nullspace.damping must be one or 3"):
        NullspacePosture([0.1, 0.2, 0.3], damping=[1.0, 1.0])
    with pytest.raises(ParameterError, match=r"nullspace.posture"):
        NullspacePosture([0.1, math.nan])
    with pytest.raises(ParameterError, match="3 values and the arm 7 joints"):
        posture.check_arm(7)


# ---- the planar adapter against the paper arm's closed form -----------------------------
def test_the_planar_adapter_is_urdf_arms_planar_arm() -> None:
    model = ArmModel(payload_mass=6.0)
    adapter = PlanarArm(model)
    urdf = UrdfArm(planar_arm_urdf(model), base_frame="base_link", tool_frame="tool_link").with_payload(6.0)
    rng = np.random.default_rng(6)
    for _ in range(50):
        q, dq = rng.uniform(-math.pi, math.pi, 2), rng.uniform(-3.0, 3.0, 2)
        np.testing.assert_allclose(adapter.jacobian(q), urdf.jacobian(q), rtol=0, atol=1e-12)
        np.testing.assert_allclose(adapter.jacobian_dot_qdot(q, dq), urdf.jacobian_dot_qdot(q, dq), rtol=0, atol=1e-12)
        for ours, theirs in zip(adapter.forward_kinematics(q), urdf.forward_kinematics(q)):
            np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-12)


@pytest.mark.parametrize("payload", [0.0, 6.0])
def test_the_planar_kind_on_the_adapter_is_the_2d_laws_task(payload: float) -> None:
    model = ArmModel(link_masses=(10.05, 6.14), payload_mass=payload)
    arm, task = PlanarArm(model), TaskSpace("planar")
    posture = NullspacePosture([0.0, 1.0], stiffness=100.0, damping=10.0)
    rng = np.random.default_rng(7)
    for _ in range(200):
        q = np.array([rng.uniform(-math.pi, math.pi), rng.choice([-1.0, 1.0]) * rng.uniform(0.3, 2.8)])
        dq, f_ext, u = rng.uniform(-3.0, 3.0, 2), rng.normal(size=2) * 20.0, rng.normal(size=2)
        space = task.operational_space_of(arm, q)
        assert not space.capped and not space.redundant
        expected = model.operational_inertia(q)
        np.testing.assert_allclose(space.inertia, expected, rtol=1e-12, atol=1e-12 * np.abs(expected).max())
        np.testing.assert_allclose(space.inverse, np.linalg.inv(model.jacobian(q)), rtol=1e-10, atol=1e-12)
        np.testing.assert_array_equal(posture.torque(space, q, dq), [0.0, 0.0])  # n = m: no null space
        state = ArmState.measure(model, 0.0, q, dq, f_ext)
        pose = task.pose(arm.forward_kinematics(q))
        x_d = rng.normal(size=2)
        np.testing.assert_allclose(task.error(pose, task.reference(x_d)), np.subtract(state.x, x_d), atol=1e-15)
        twist = arm.jacobian(q) @ dq
        np.testing.assert_allclose(task.error_rate(twist, np.zeros(2)), state.dx, rtol=0, atol=1e-14)
        np.testing.assert_allclose(task.select(arm.jacobian_dot_qdot(q, dq)), state.jdot_qdot, rtol=0, atol=1e-14)
        tau = compensated_torque(space, u, task.select(arm.jacobian_dot_qdot(q, dq)), arm.nonlinear_torque(q, dq),
                                 f_ext)
        np.testing.assert_allclose(tau, model_based_torque(model, state, tuple(u)), rtol=1e-10, atol=1e-9)
