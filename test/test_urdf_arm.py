"""UrdfArm (imcic_ros/core/robot): pinocchio on a URDF against the planar arm's closed form,
against finite differences and physics on the Panda and the UR5, and its errors."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from imcic_ros.core.arm import ArmModel
from imcic_ros.core.robot import UrdfArm, planar_arm_urdf
from imcic_ros.errors import ParameterError

ROOT = Path(__file__).resolve().parents[1]
URDF = ROOT / "urdf"
FINGERS = {"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02}
PAPER_PAYLOAD = 6.0  # kg, the paper profile's
TOL = 1e-9


def planar(arm: ArmModel, urdf: str | None = None) -> UrdfArm:
    """`arm` as a UrdfArm: gravity along −y, the payload as a point mass at the tool."""
    return UrdfArm(
        planar_arm_urdf(arm) if urdf is None else urdf, base_frame="base_link", tool_frame="tool_link",
        gravity=(0.0, -arm.gravity, 0.0),
    ).with_payload(arm.payload_mass)


def panda() -> UrdfArm:
    return UrdfArm(URDF / "panda.urdf", base_frame="panda_link0", tool_frame="panda_link8",
                             locked_joints=FINGERS)


def ur5(base: str = "base_link") -> UrdfArm:
    return UrdfArm(URDF / "ur5.urdf", base_frame=base, tool_frame="tool0")


def states(arm: UrdfArm, count: int, seed: int = 0) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    lo, hi = np.maximum(arm.limits.position_lower, -math.pi), np.minimum(arm.limits.position_upper, math.pi)
    return [(rng.uniform(lo, hi), rng.uniform(-2.0, 2.0, arm.dof)) for _ in range(count)]


# ---- the planar arm against ArmModel's closed form --------------------------------------
@pytest.mark.parametrize("payload", [0.0, PAPER_PAYLOAD])
@pytest.mark.parametrize("gravity", [0.0, 9.81])
def test_the_planar_arm_is_the_closed_form(payload: float, gravity: float) -> None:
    arm = ArmModel(payload_mass=payload, gravity=gravity)
    urdf = planar(arm)
    rng = np.random.default_rng(1)
    for _ in range(200):
        q, dq, qdd = rng.uniform(-math.pi, math.pi, 2), rng.uniform(-3.0, 3.0, 2), rng.uniform(-5.0, 5.0, 2)
        np.testing.assert_allclose(urdf.mass_matrix(q), arm.mass_matrix(q), rtol=0, atol=TOL)
        np.testing.assert_allclose(urdf.nonlinear_torque(q, dq), arm.nonlinear_torque(q, dq), rtol=0, atol=TOL)
        np.testing.assert_allclose(urdf.gravity_torque(q), arm.gravity_torque(q), rtol=0, atol=TOL)
        np.testing.assert_allclose(urdf.coriolis(q, dq), arm.coriolis(q, dq), rtol=0, atol=TOL)
        tau = arm.inverse_dynamics(q, dq, qdd)
        np.testing.assert_allclose(urdf.inverse_dynamics(q, dq, qdd), tau, rtol=0, atol=TOL)
        np.testing.assert_allclose(urdf.forward_dynamics(q, dq, tau), qdd, rtol=0, atol=1e-8)
        jac = urdf.jacobian(q)  # (6, 2)
        np.testing.assert_allclose(jac[0:2], arm.jacobian(q), rtol=0, atol=TOL)
        np.testing.assert_allclose(jac[2:5], 0.0, atol=TOL)  # in the plane, turning about z
        np.testing.assert_allclose(jac[5], [1.0, 1.0], atol=TOL)
        jdqd = urdf.jacobian_dot_qdot(q, dq)
        np.testing.assert_allclose(jdqd[0:2], arm.jacobian_dot_qdot(q, dq), rtol=0, atol=TOL)
        np.testing.assert_allclose(jdqd[2:], 0.0, atol=TOL)
        position, rotation = urdf.forward_kinematics(q)
        np.testing.assert_allclose(position, [*arm.forward_kinematics(q), 0.0], rtol=0, atol=TOL)
        c, s = math.cos(q[0] + q[1]), math.sin(q[0] + q[1])
        np.testing.assert_allclose(rotation, [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]], atol=TOL)


def test_the_planar_operational_inertia_and_the_one_pass_state() -> None:
    arm = ArmModel(payload_mass=PAPER_PAYLOAD)
    urdf = planar(arm)
    for q, dq in [(np.array([0.2, 1.5]), np.array([0.4, -0.7])), (np.array([-0.1, 2.3]), np.array([1.0, 0.3]))]:
        np.testing.assert_allclose(urdf.operational_inertia(q, rows=slice(0, 2)), arm.operational_inertia(q),
                                   rtol=1e-10)
        state = urdf.tool_state(q, dq)
        np.testing.assert_array_equal(state.jacobian, urdf.jacobian(q))
        np.testing.assert_allclose(state.jacobian_dot_qdot, urdf.jacobian_dot_qdot(q, dq), atol=1e-14)
        np.testing.assert_allclose(state.velocity, urdf.jacobian(q) @ dq, atol=1e-14)
        np.testing.assert_array_equal(state.position, urdf.forward_kinematics(q)[0])


def test_the_repository_urdf_is_the_closed_form_to_its_rounding() -> None:
    """urdf/imcic_arm.urdf writes the inertias in 11 digits: the same arm within 1e-10."""
    arm = ArmModel()
    urdf = planar(arm, (URDF / "imcic_arm.urdf").read_text())
    assert urdf.joint_names == ("joint1", "joint2")
    for q, _ in states(urdf, 20):
        np.testing.assert_allclose(urdf.mass_matrix(q), arm.mass_matrix(q), rtol=0, atol=1e-10)


def test_a_mass_scale_is_a_model_error_of_the_links_not_of_the_payload() -> None:
    true = ArmModel(payload_mass=PAPER_PAYLOAD)
    wrong = planar(true).with_mass_scale(1.2)
    heavier = ArmModel(link_masses=tuple(1.2 * m for m in true.link_masses), payload_mass=PAPER_PAYLOAD)
    q = np.array([0.3, 1.2])
    np.testing.assert_allclose(wrong.mass_matrix(q), heavier.mass_matrix(q), rtol=0, atol=TOL)
    assert (wrong.mass_scale, wrong.payload_mass) == (1.2, PAPER_PAYLOAD)
    np.testing.assert_allclose(wrong.with_mass_scale(1.0).mass_matrix(q), true.mass_matrix(q), atol=TOL)


def test_a_continuous_joint_is_an_angle() -> None:
    text = planar_arm_urdf(ArmModel())
    continuous = text.replace('<joint name="joint1" type="revolute">', '<joint name="joint1" type="continuous">')
    a, b = planar(ArmModel(), continuous), planar(ArmModel())
    assert a.limits.position_lower[0] == -math.inf and a.limits.position_upper[0] == math.inf
    for q, dq in states(b, 10):
        np.testing.assert_allclose(a.mass_matrix(q), b.mass_matrix(q), atol=1e-12)
        np.testing.assert_allclose(a.jacobian_dot_qdot(q, dq), b.jacobian_dot_qdot(q, dq), atol=1e-12)


# ---- the Panda and the UR5 --------------------------------------------------------------
def test_locking_the_pandas_fingers_leaves_its_seven_joints() -> None:
    arm = panda()
    assert arm.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    assert arm.dof == 7
    np.testing.assert_array_equal(arm.limits.effort, [87.0] * 4 + [12.0] * 3)
    np.testing.assert_array_equal(arm.limits.damping, [0.003] * 7)
    assert arm.limits.position_lower[3] == -3.0718 and arm.limits.position_upper[5] == 3.7525


def test_the_ur5_has_six_joints_and_its_base_frames_differ_by_a_half_turn() -> None:
    arm, turned = ur5(), ur5("base")
    assert UrdfArm(str(URDF / "ur5.urdf"), base_frame="base_link", tool_frame="tool0").joint_names == arm.joint_names
    assert arm.joint_names == ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
                               "wrist_2_joint", "wrist_3_joint")
    half_turn = np.diag([-1.0, -1.0, 1.0])  # URDF: base = base_link turned by π about z
    for q, dq in states(arm, 10):
        np.testing.assert_allclose(turned.forward_kinematics(q)[0], half_turn @ arm.forward_kinematics(q)[0],
                                   atol=1e-12)
        np.testing.assert_array_equal(turned.tool_position(q), turned.forward_kinematics(q)[0])
        np.testing.assert_allclose(turned.forward_kinematics(q)[1], half_turn @ arm.forward_kinematics(q)[1],
                                   atol=1e-12)
        for ours, theirs in ((turned.jacobian(q), arm.jacobian(q)),
                             (turned.jacobian_dot_qdot(q, dq), arm.jacobian_dot_qdot(q, dq))):
            np.testing.assert_allclose(ours[:3], half_turn @ theirs[:3], atol=1e-12)
            np.testing.assert_allclose(ours[3:], half_turn @ theirs[3:], atol=1e-12)
        # gravity along −z of either base: the same torques
        np.testing.assert_allclose(turned.gravity_torque(q), arm.gravity_torque(q), atol=1e-12)


@pytest.mark.parametrize("make", [panda, ur5])
def test_jacobian_and_jdot_qdot_against_finite_differences(make) -> None:
    arm, h = make(), 1e-6
    for q, dq in states(arm, 10, seed=2):
        jac = arm.jacobian(q)
        for i in range(arm.dof):
            e = np.zeros(arm.dof)
            e[i] = h
            dx = (arm.forward_kinematics(q + e)[0] - arm.forward_kinematics(q - e)[0]) / (2 * h)
            np.testing.assert_allclose(jac[:3, i], dx, atol=1e-8)
        # J̇q̇ = d/dt (J(q) q̇) along q(t) = q + t q̇ (q̈ = 0): the classical acceleration
        fd = (arm.jacobian(q + h * dq) @ dq - arm.jacobian(q - h * dq) @ dq) / (2 * h)
        np.testing.assert_allclose(arm.jacobian_dot_qdot(q, dq), fd, atol=1e-7)


@pytest.mark.parametrize("make", [panda, ur5])
def test_the_dynamics_are_consistent(make) -> None:
    arm = make()
    rng = np.random.default_rng(3)
    for q, dq in states(arm, 20, seed=4):
        mass = arm.mass_matrix(q)
        np.testing.assert_allclose(mass, mass.T, atol=1e-14)
        assert np.linalg.eigvalsh(mass)[0] > 0.0
        np.testing.assert_allclose(arm.mass_matrix_inverse(q), np.linalg.inv(mass), rtol=1e-9, atol=1e-9)
        np.testing.assert_array_equal(arm.tool_position(q), arm.forward_kinematics(q)[0])
        qdd = rng.uniform(-3.0, 3.0, arm.dof)
        tau = arm.inverse_dynamics(q, dq, qdd)
        np.testing.assert_allclose(tau, mass @ qdd + arm.nonlinear_torque(q, dq), atol=1e-10)
        np.testing.assert_allclose(arm.forward_dynamics(q, dq, tau), qdd, atol=1e-8)
        # the tool's position inertia is positive definite where the arm is not singular
        assert np.linalg.eigvalsh(arm.operational_inertia(q))[0] > 0.0


@pytest.mark.parametrize("make", [panda, ur5])
def test_a_payload_is_a_point_mass_at_the_tool(make) -> None:
    arm = make()
    loaded = arm.with_payload(2.5)
    assert loaded.with_payload(0.0).payload_mass == 0.0
    for q, _ in states(arm, 10, seed=5):
        jv = arm.jacobian(q)[:3]  # (3, n)
        # its weight through the tool's position Jacobian: Δg = −Jᵥᵀ m g
        weight = 2.5 * np.array(arm.gravity)  # (3,) N
        np.testing.assert_allclose(loaded.gravity_torque(q) - arm.gravity_torque(q), -jv.T @ weight, atol=1e-10)
        np.testing.assert_allclose(loaded.mass_matrix(q) - arm.mass_matrix(q), 2.5 * jv.T @ jv, atol=1e-10)


# ---- errors -----------------------------------------------------------------------------
PLANAR = planar_arm_urdf(ArmModel())


def _arm(text: str = PLANAR, **kwargs) -> UrdfArm:
    frames = {"base_frame": "base_link", "tool_frame": "tool_link"}
    return UrdfArm(text, **{**frames, **kwargs})


@pytest.mark.parametrize(
    ("kwargs", "names"),
    [
        ({"tool_frame": "flange"}, ["tool_frame", "'flange'", "tool_link"]),
        ({"base_frame": "world"}, ["base_frame", "'world'"]),
        ({"base_frame": "link2", "tool_frame": "link1"}, ["'link1' is not below base_frame 'link2'"]),
        ({"base_frame": "link2"}, ["no movable joint", "'link2'", "'tool_link'"]),
        ({"base_frame": "link1"}, ["'joint1'", "locked_joints"]),
        ({"locked_joints": {"elbow": 0.0}}, ["'elbow'", "joint1, joint2"]),
        ({"locked_joints": {"joint2": 4.0}}, ["locked_joints['joint2']", "outside"]),
        ({"gravity": (0.0, -9.81)}, ["gravity"]),
        ({"payload_mass": -1.0}, ["payload_mass"]),
        ({"mass_scale": 0.0}, ["mass_scale"]),
    ],
)
def test_a_bad_choice_of_frames_or_joints_names_the_culprit(kwargs: dict, names: list[str]) -> None:
    with pytest.raises(ParameterError) as err:
        _arm(**kwargs)
    for name in names:
        assert name in str(err.value), str(err.value)


def _without_inertial(text: str, link: str) -> str:
    start = text.index(f'<link name="{link}">')
    return text[:start] + f'<link name="{link}">\n  </link>' + text[text.index("</link>", start) + len("</link>"):]


@pytest.mark.parametrize(
    ("text", "names"),
    [
        ("<robot name='x'><link name='a'>", ["the URDF text", "not readable XML", "line 1"]),
        ("<sdf/>", ["<sdf>", "<robot>"]),
        (PLANAR.replace('<child link="link2"/>', '<child link="link3"/>'), ["'joint2'", "'link3'"]),
        (PLANAR.replace("</robot>", '<joint name="loop" type="fixed"><parent link="base_link"/>'
                        '<child link="link2"/></joint></robot>'), ["'link2'", "'joint2'", "'loop'", "closed chain"]),
        (_without_inertial(PLANAR, "link2"), ["'link2'", "'joint2'", "no inertia"]),
        (PLANAR.replace('<inertia ixx="0"', '<inertia ixx="-0.5"', 1), ["'link1'", "not positive semi-definite"]),
        (PLANAR.replace('<mass value="11.17"/>', '<mass value="-1"/>'), ["'link1'", "negative mass"]),
    ],
)
def test_a_bad_urdf_names_the_culprit(text: str, names: list[str]) -> None:
    with pytest.raises(ParameterError) as err:
        _arm(text)
    for name in names:
        assert name in str(err.value), str(err.value)


def test_an_unlocked_finger_and_a_missing_file_are_named(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match=r"'panda_finger_joint1', 'panda_finger_joint2'.*locked_joints"):
        UrdfArm(URDF / "panda.urdf", base_frame="panda_link0", tool_frame="panda_link8")
    with pytest.raises(ParameterError, match=r"no_arm\.urdf"):
        UrdfArm(tmp_path / "no_arm.urdf", base_frame="a", tool_frame="b")


def test_a_joint_state_must_name_every_joint_of_the_chain() -> None:
    arm = panda()
    names = ["panda_finger_joint1", *reversed(arm.joint_names)]
    assert arm.joint_indices(names) == tuple(range(7, 0, -1))
    with pytest.raises(ParameterError) as err:
        arm.joint_indices(["panda_joint1", "panda_joint3"])
    lacking = str(err.value).split(" lack ")[1].split(" of the arm")[0]
    assert lacking == "'panda_joint2', 'panda_joint4', 'panda_joint5', 'panda_joint6', 'panda_joint7'", lacking


def test_the_joint_origins_are_the_arms_polyline_in_the_base_frame() -> None:
    arm = ArmModel()
    model = planar(arm)
    l1 = arm.link_lengths[0]
    for q, _ in states(model, 5):
        elbow = [l1 * math.cos(q[0]), l1 * math.sin(q[0]), 0.0]
        points = model.joint_origins(q)
        # the base, joint 1 at the base, joint 2 at the elbow, the tool at the closed form's tip
        np.testing.assert_allclose(points[:3], [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], elbow], atol=1e-12)
        np.testing.assert_allclose(points[3, :2], arm.forward_kinematics(q), atol=1e-12)
    turned, plain = ur5("base"), ur5()
    for q, _ in states(plain, 5):
        ours, theirs = turned.joint_origins(q), plain.joint_origins(q)
        assert ours.shape == (8, 3)
        np.testing.assert_array_equal(ours[-1], turned.tool_position(q))
        # base is base_link turned by π about z, at the same origin
        np.testing.assert_allclose(ours, theirs @ np.diag([-1.0, -1.0, 1.0]), atol=1e-12)
