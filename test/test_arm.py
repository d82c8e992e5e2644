"""The arm model against finite differences and against its own definitions."""

from __future__ import annotations

import numpy as np
import pytest

from imcic_ros.core.arm import ArmModel, solve2
from imcic_ros.errors import ParameterError, WorkspaceError

ARM = ArmModel(payload_mass=1.5, gravity=9.81)
RNG = np.random.default_rng(7)
STATES = [(RNG.uniform(-np.pi, np.pi, 2), RNG.uniform(-3, 3, 2)) for _ in range(20)]


@pytest.mark.parametrize(("q", "dq"), STATES)
def test_mass_matrix_is_symmetric_positive_definite(q: np.ndarray, dq: np.ndarray) -> None:
    m = ARM.mass_matrix(q)
    np.testing.assert_allclose(m, m.T)
    assert np.all(np.linalg.eigvalsh(m) > 0)


def _kinetic_energy_of_the_links(arm: ArmModel, q: np.ndarray, dq: np.ndarray) -> float:
    """Σ ½ m v_c² + ½ I ω² of two uniform rods and the tip payload, from the velocities of their
    centres of mass: an independent derivation, not M(q)."""
    (l1, l2), (m1, m2) = arm.link_lengths, arm.link_masses
    a1, a12 = q[0], q[0] + q[1]
    w1, w12 = dq[0], dq[0] + dq[1]
    e1, e12 = np.array([-np.sin(a1), np.cos(a1)]), np.array([-np.sin(a12), np.cos(a12)])
    v_c1 = 0.5 * l1 * w1 * e1
    v_elbow = l1 * w1 * e1
    v_c2 = v_elbow + 0.5 * l2 * w12 * e12
    v_tip = v_elbow + l2 * w12 * e12
    rods = 0.5 * m1 * v_c1 @ v_c1 + 0.5 * m2 * v_c2 @ v_c2
    spins = 0.5 * (m1 * l1**2 / 12) * w1**2 + 0.5 * (m2 * l2**2 / 12) * w12**2
    return float(rods + spins + 0.5 * arm.payload_mass * v_tip @ v_tip)


@pytest.mark.parametrize(("q", "dq"), STATES)
def test_mass_matrix_equals_the_kinetic_energy_of_the_links(q: np.ndarray, dq: np.ndarray) -> None:
    # ½ q̇ᵀ M q̇ for every q̇, and M itself by polarisation of the links' kinetic energy.
    assert ARM.kinetic_energy(q, dq) == pytest.approx(_kinetic_energy_of_the_links(ARM, q, dq), rel=1e-12)
    e = np.eye(2)
    ke = [[_kinetic_energy_of_the_links(ARM, q, e[i] + e[j]) for j in range(2)] for i in range(2)]
    diag = [2.0 * _kinetic_energy_of_the_links(ARM, q, e[i]) for i in range(2)]
    m = np.array([[diag[i] if i == j else ke[i][j] - 0.5 * (diag[i] + diag[j]) for j in range(2)] for i in range(2)])
    np.testing.assert_allclose(ARM.mass_matrix(q), m, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize(("q", "dq"), STATES)
def test_jacobian_matches_finite_differences(q: np.ndarray, dq: np.ndarray) -> None:
    eps = 1e-6
    fd = np.column_stack(
        [(ARM.forward_kinematics(q + eps * e) - ARM.forward_kinematics(q - eps * e)) / (2 * eps) for e in np.eye(2)]
    )
    np.testing.assert_allclose(ARM.jacobian(q), fd, atol=1e-8)


@pytest.mark.parametrize(("q", "dq"), STATES)
def test_jdot_qdot_matches_finite_differences(q: np.ndarray, dq: np.ndarray) -> None:
    eps = 1e-6
    jdot = (ARM.jacobian(q + eps * dq) - ARM.jacobian(q - eps * dq)) / (2 * eps)
    np.testing.assert_allclose(ARM.jacobian_dot_qdot(q, dq), jdot @ dq, atol=1e-6)


@pytest.mark.parametrize(("q", "dq"), STATES)
def test_coriolis_matches_christoffel_symbols_of_the_mass_matrix(q: np.ndarray, dq: np.ndarray) -> None:
    eps = 1e-6
    dm = [(ARM.mass_matrix(q + eps * e) - ARM.mass_matrix(q - eps * e)) / (2 * eps) for e in np.eye(2)]  # dM/dq_k
    c = np.array(
        [sum((dm[k][i, j] - 0.5 * dm[i][j, k]) * dq[j] * dq[k] for j in range(2) for k in range(2)) for i in range(2)]
    )
    np.testing.assert_allclose(ARM.coriolis(q, dq), c, atol=1e-6)


@pytest.mark.parametrize(("q", "dq"), STATES)
def test_gravity_torque_is_the_gradient_of_potential_energy(q: np.ndarray, dq: np.ndarray) -> None:
    eps = 1e-6
    grad = np.array(
        [(ARM.potential_energy(q + eps * e) - ARM.potential_energy(q - eps * e)) / (2 * eps) for e in np.eye(2)]
    )
    np.testing.assert_allclose(ARM.gravity_torque(q), grad, atol=1e-6)


@pytest.mark.parametrize(("q", "dq"), STATES)
def test_task_kinematics_agrees_with_the_separate_functions(q: np.ndarray, dq: np.ndarray) -> None:
    x, dx, jac, jdqd = ARM.task_kinematics(q, dq)
    np.testing.assert_allclose(x, ARM.forward_kinematics(q))
    np.testing.assert_allclose(jac, ARM.jacobian(q))
    np.testing.assert_allclose(dx, ARM.jacobian(q) @ dq)
    np.testing.assert_allclose(jdqd, ARM.jacobian_dot_qdot(q, dq))


@pytest.mark.parametrize(("q", "dq"), STATES)
def test_inverse_dynamics_is_m_qdd_plus_c_plus_g(q: np.ndarray, dq: np.ndarray) -> None:
    qdd = RNG.normal(size=2)
    expected = ARM.mass_matrix(q) @ qdd + ARM.coriolis(q, dq) + ARM.gravity_torque(q)
    np.testing.assert_allclose(ARM.inverse_dynamics(q, dq, qdd), expected, rtol=1e-12, atol=1e-12)


def test_vectorised_tip_states_of_bags_equal_the_arm_model() -> None:

    q, dq = np.array([s[0] for s in STATES]), np.array([s[1] for s in STATES])
    x, dx = ARM.tip_states(q, dq)
    np.testing.assert_allclose(x, [ARM.forward_kinematics(qi) for qi in q], atol=1e-15)
    np.testing.assert_allclose(dx, [ARM.jacobian(qi) @ dqi for qi, dqi in zip(q, dq)], atol=1e-14)


def test_inverse_kinematics_inverts_forward_kinematics_on_the_positive_elbow_branch() -> None:
    for p in [(0.30, 0.25), (0.30, 0.48), (-0.10, 0.48), (0.5, 0.1), (0.1, -0.3)]:
        q = ARM.inverse_kinematics(np.array(p))
        assert q[1] > 0
        np.testing.assert_allclose(ARM.forward_kinematics(q), p, atol=1e-12)
        q_neg = ARM.inverse_kinematics(np.array(p), elbow_positive=False)
        assert q_neg[1] < 0
        np.testing.assert_allclose(ARM.forward_kinematics(q_neg), p, atol=1e-12)


@pytest.mark.parametrize("p", [(0.7, 0.0), (0.0, 0.05), (0.0, 0.0)])
def test_inverse_kinematics_out_of_reach_raises_workspace_error(p: tuple[float, float]) -> None:
    with pytest.raises(WorkspaceError, match="out of reach"):
        ARM.inverse_kinematics(np.array(p))


def test_operational_inertia_along_the_task_is_about_2_2_kg_at_its_smallest() -> None:
    arm = ArmModel()
    points = [(0.30, 0.25), (0.30, 0.45), (0.30, 0.48), (0.10, 0.48), (-0.10, 0.48), (-0.10, 0.25)]
    smallest = min(np.linalg.eigvalsh(arm.operational_inertia(arm.inverse_kinematics(np.array(p))))[0] for p in points)
    assert 2.1 < smallest < 2.3


def test_payload_adds_its_mass_to_the_tip() -> None:
    q = np.array([0.3, 1.2])
    bare, loaded = ArmModel(), ArmModel().with_payload(6.0)
    jac = bare.jacobian(q)
    # A point mass m at the tip adds m·JᵀJ to M(q).
    np.testing.assert_allclose(loaded.mass_matrix(q) - bare.mass_matrix(q), 6.0 * jac.T @ jac, atol=1e-12)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"link_masses": (0.0, 6.8)},
        {"link_masses": (-1.0, 6.8)},
        {"link_lengths": (0.35, float("nan"))},
        {"payload_mass": -1.0},
    ],
)
def test_bad_arm_parameters_raise_parameter_error(kwargs: dict[str, object]) -> None:
    with pytest.raises(ParameterError):
        ArmModel(**kwargs)  # type: ignore[arg-type]


def test_solve2_agrees_with_numpy_and_flags_singular_matrices() -> None:
    for _ in range(20):
        a, b = RNG.normal(size=(2, 2)), RNG.normal(size=2)
        np.testing.assert_allclose(solve2(a, b), np.linalg.solve(a, b), rtol=1e-10)
    assert np.all(np.isnan(solve2(np.ones((2, 2)), np.ones(2))))
