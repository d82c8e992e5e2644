"""Inverse kinematics (imcic_ros/core/robot/inverse_kinematics.py): the orientation error's
Jacobian against finite differences, FK(IK(x)) = x on the Panda and the UR5 at points the arms
reach, the joint limits, continuity along a path, refused points, and the planar arm against its
closed form's q2 > 0 branch."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from imcic_ros.core.arm import ArmModel
from imcic_ros.core.robot import UrdfArm, planar_arm_urdf
from imcic_ros.core.robot.inverse_kinematics import (
    IkSolution,
    left_jacobian_inverse,
    solve_ik,
    solve_ik_path,
)
from imcic_ros.core.task_space import Pose, TaskSpace, rotation_exp, rotation_log
from imcic_ros.errors import ParameterError, WorkspaceError

URDF = Path(__file__).resolve().parents[1] / "urdf"
TOL = 1e-9  # m, rad: the solver's default tolerance
PANDA_READY = np.array([0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4])
UR5_READY = np.array([0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0])


@pytest.fixture(scope="module")
def panda() -> UrdfArm:
    return UrdfArm(URDF / "panda.urdf", base_frame="panda_link0", tool_frame="panda_link8",
                   locked_joints={"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02})


@pytest.fixture(scope="module")
def ur5() -> UrdfArm:
    return UrdfArm(URDF / "ur5.urdf", base_frame="base_link", tool_frame="tool0")


@pytest.fixture(scope="module")
def planar() -> UrdfArm:
    return UrdfArm(planar_arm_urdf(ArmModel()), base_frame="base_link", tool_frame="tool_link")


def pose_of(arm: UrdfArm, q: np.ndarray) -> Pose:
    position, rotation = arm.forward_kinematics(q)
    return Pose(np.array(position), np.array(rotation))


def in_limits(arm: UrdfArm, rng: np.random.Generator) -> np.ndarray:
    lo = np.maximum(arm.limits.position_lower, -math.pi)
    hi = np.minimum(arm.limits.position_upper, math.pi)
    return rng.uniform(lo, hi)


def assert_within_limits(arm: UrdfArm, q: np.ndarray, margin: float = 0.0) -> None:
    assert np.all(q >= arm.limits.position_lower + margin), q
    assert np.all(q <= arm.limits.position_upper - margin), q


# ---- the orientation error's Jacobian ----------------------------------------------------
@pytest.mark.parametrize("angle", [0.0, 1e-5, 0.3, 1.5, 2.5, math.pi - 1e-3])
def test_the_left_jacobian_inverse_is_the_rate_of_the_log_map(angle: float) -> None:
    """ė = J_l⁻¹(e) ω for e = log(R R_dᵀ) while R turns at ω: central differences, h = 1e-6."""
    rng = np.random.default_rng(7)
    for _ in range(20):
        axis = rng.normal(size=3)
        e = angle * axis / np.linalg.norm(axis)
        error_rotation = rotation_exp(e)  # R R_dᵀ
        omega = rng.normal(size=3)
        h = 1e-6
        rate = (rotation_log(rotation_exp(h * omega) @ error_rotation)
                - rotation_log(rotation_exp(-h * omega) @ error_rotation)) / (2 * h)
        np.testing.assert_allclose(left_jacobian_inverse(e) @ omega, rate, rtol=0, atol=2e-7)


# ---- FK(IK(x)) = x on the Panda and the UR5 ----------------------------------------------
@pytest.mark.parametrize("robot", ["panda", "ur5"])
@pytest.mark.parametrize("kind", ["position", "pose"])
def test_ik_reaches_points_the_arm_reaches(robot: str, kind: str, request: pytest.FixtureRequest) -> None:
    """Targets are FK of random in-limit q; the solver starts 0.3 rad (per joint, normal) away."""
    arm: UrdfArm = request.getfixturevalue(robot)
    task = TaskSpace(kind)
    ready = PANDA_READY if robot == "panda" else UR5_READY
    rng = np.random.default_rng(11)
    iterations = []
    for _ in range(100):
        q_true = in_limits(arm, rng)
        target = pose_of(arm, q_true)
        q0 = np.clip(q_true + rng.normal(0.0, 0.3, arm.dof), arm.limits.position_lower, arm.limits.position_upper)
        solution = solve_ik(arm, target, q0, task=task, posture=ready if kind == "position" else None)
        error = task.error(pose_of(arm, solution.q), target)
        assert np.linalg.norm(error[:3]) <= TOL and np.linalg.norm(error[3:]) <= TOL, error
        np.testing.assert_allclose(solution.error, error, rtol=0, atol=1e-15)
        assert_within_limits(arm, solution.q)
        iterations.append(solution.iterations)
    print(f"{robot} {kind}: iterations median {np.median(iterations):g}, max {max(iterations)}")


def test_a_point_already_reached_takes_no_iteration(panda: UrdfArm) -> None:
    solution = solve_ik(panda, pose_of(panda, PANDA_READY), PANDA_READY, task=TaskSpace("pose"), posture=np.zeros(7))
    assert solution.iterations == 0
    np.testing.assert_array_equal(solution.q, PANDA_READY)


def test_the_posture_pull_takes_a_redundant_arm_toward_the_posture(panda: UrdfArm) -> None:
    """Along a path, the pull leaves no null-space distance to the posture; without it, the
    warm-started minimum-norm steps keep the distance they start with."""
    points = [pose_of(panda, PANDA_READY).position
              + np.array([0.1 * math.sin(a), 0.1 - 0.1 * math.cos(a), 0.0])
              for a in np.linspace(0.0, 2 * math.pi, 100)]
    targets = [Pose(p, np.eye(3)) for p in points]
    start = PANDA_READY + np.array([0.4, 0.0, -0.4, 0.0, 0.3, 0.0, 0.0])
    q0 = solve_ik(panda, targets[0], start).q

    def null_distance(q: np.ndarray) -> float:
        jac = panda.jacobian(q)[:3]  # (3, 7)
        return float(np.linalg.norm((np.eye(7) - np.linalg.pinv(jac) @ jac) @ (q - PANDA_READY)))

    pulled = solve_ik_path(panda, targets, q0, posture=PANDA_READY)
    free = solve_ik_path(panda, targets, q0)
    assert null_distance(pulled[-1]) < 1e-3 < 0.1 < null_distance(free[-1])


# ---- joint limits ------------------------------------------------------------------------
def test_a_margin_keeps_q_inside_the_limits_and_the_redundancy_makes_up_for_it(panda: UrdfArm) -> None:
    """Points whose random q lies within 0.3 rad of a limit, solved with a 0.3 rad margin: the
    7-joint arm reaches the position with its other joints, and q stays inside."""
    rng = np.random.default_rng(5)
    margin, solved = 0.3, 0
    lo, hi = panda.limits.position_lower, panda.limits.position_upper
    for _ in range(60):
        q_true = in_limits(panda, rng)
        k = int(rng.integers(7))
        q_true[k] = hi[k] - 0.1 if rng.random() < 0.5 else lo[k] + 0.1
        try:
            solution = solve_ik(panda, pose_of(panda, q_true), q_true, posture=PANDA_READY, margin=margin)
        except WorkspaceError as err:
            assert "outside the joint limits" in str(err) or "out of reach" in str(err)
            continue
        solved += 1
        assert_within_limits(panda, solution.q, margin)
        assert np.linalg.norm(solution.error) <= TOL
    assert solved >= 50, solved


def test_a_joint_pushed_beyond_its_limit_is_held_there_and_reported(panda: UrdfArm) -> None:
    """A posture beyond panda_joint4's upper limit pulls the joint out; the solver holds it on the
    bound, reaches the point with the other six and names it."""
    upper = panda.limits.position_upper[3]
    q_true = PANDA_READY.copy()
    q_true[3] = upper
    target = pose_of(panda, q_true)
    posture = q_true.copy()
    posture[3] = 0.5
    for offset in (0.05, 0.1, 0.3):
        q0 = q_true + np.array([offset, 0.0, offset, 0.0, offset, 0.0, 0.0])
        solution = solve_ik(panda, target, q0, posture=posture)
        assert isinstance(solution, IkSolution)
        assert solution.at_limit == ("panda_joint4",)
        assert solution.q[3] == upper
        assert np.linalg.norm(solution.error) <= TOL


def test_a_point_reachable_only_outside_the_limits_names_the_joint_and_its_limit(planar: UrdfArm) -> None:
    """(−0.4, 0.1) m needs q1 = 2.12 rad with q2 > 0, beyond joint1's ±π/2."""
    with pytest.raises(WorkspaceError, match=r"point \(-0\.4000, 0\.1000\) m is reachable only outside the joint "
                       r"limits: it needs joint1 = 2\.1210, outside \[-1\.5708, 1\.5708\]"):
        solve_ik(planar, Pose(np.array([-0.4, 0.1, 0.0]), np.eye(3)), [0.0, 1.5], task=TaskSpace("planar"))


# ---- points out of reach -----------------------------------------------------------------
def test_a_point_out_of_reach_is_refused_by_name(panda: UrdfArm, ur5: UrdfArm) -> None:
    with pytest.raises(WorkspaceError, match=r"point \(1\.5000, 0\.0000, 0\.5000\) m is out of reach: after 200 "
                       r"iterations the tool is still 0\.\d+ m from it"):
        solve_ik(panda, Pose(np.array([1.5, 0.0, 0.5]), np.eye(3)), PANDA_READY, posture=PANDA_READY)
    down = np.diag([1.0, -1.0, -1.0])
    with pytest.raises(WorkspaceError, match=r"point \(0\.0000, 0\.0000, 1\.2000\) m with the tool's rotation "
                       r"vector \(3\.1416, 0\.0000, 0\.0000\) rad is out of reach.* m and .* rad from it"):
        solve_ik(ur5, Pose(np.array([0.0, 0.0, 1.2]), down), UR5_READY, task=TaskSpace("pose"))


def test_a_path_names_the_first_point_it_cannot_reach(ur5: UrdfArm) -> None:
    start = pose_of(ur5, UR5_READY)
    points = [start.position + np.array([0.5 * k, 0.0, 0.0]) for k in range(5)]  # 0.49 m out to 2.49 m
    with pytest.raises(WorkspaceError, match=r"^path point 1 of 5: point \(0\.9869, 0\.1091, 0\.4319\) m with the "
                       r"tool's rotation vector \(-2\.2214, 2\.2214, 0\.0000\) rad is out of reach"):
        solve_ik_path(ur5, [Pose(p, start.rotation) for p in points], UR5_READY, task=TaskSpace("pose"))


# ---- along a path ------------------------------------------------------------------------
@pytest.mark.parametrize("robot", ["panda", "ur5"])
def test_a_path_of_close_points_keeps_one_branch(robot: str, request: pytest.FixtureRequest) -> None:
    """A circle of 0.15 m radius in 400 points (2.4 mm apart) with the tool's orientation held:
    every point reached, no joint moves more than 0.05 rad between two points, and back at the
    start the arm is back in its starting posture."""
    arm: UrdfArm = request.getfixturevalue(robot)
    ready = PANDA_READY if robot == "panda" else UR5_READY
    start = pose_of(arm, ready)
    angles = np.linspace(0.0, 2 * math.pi, 400)
    points = [start.position + 0.15 * np.array([math.cos(a) - 1.0, math.sin(a), 0.0]) for a in angles]
    task = TaskSpace("pose")
    q = solve_ik_path(arm, [Pose(p, start.rotation) for p in points], ready, task=task, posture=ready)
    assert q.shape == (400, arm.dof)
    for qk, p in zip(q, points):
        error = task.error(pose_of(arm, qk), Pose(p, start.rotation))
        assert np.linalg.norm(error[:3]) <= TOL and np.linalg.norm(error[3:]) <= TOL
        assert_within_limits(arm, qk)
    step = float(np.abs(np.diff(q, axis=0)).max())
    assert step < 0.05, step
    np.testing.assert_allclose(q[-1], q[0], rtol=0, atol=1e-3)


# ---- the planar arm against its closed form ----------------------------------------------
def test_the_planar_arm_agrees_with_the_closed_form_elbow_positive_branch(planar: UrdfArm) -> None:
    """Random q in the limits (q2 ≥ 0.05 rad), solved from (0, 1.5) rad: the closed form's q2 > 0
    solution, to 1e-7 rad (the stretched-out arm near q2 = 0.05 amplifies a 1e-9 m residual)."""
    arm = ArmModel()
    task = TaskSpace("planar")
    rng = np.random.default_rng(2)
    lo, hi = planar.limits.position_lower, planar.limits.position_upper
    for _ in range(200):
        x = arm.forward_kinematics(rng.uniform(lo, hi))
        solution = solve_ik(planar, Pose(np.array([*x, 0.0]), np.eye(3)), [0.0, 1.5], task=task)
        np.testing.assert_allclose(solution.q, arm.inverse_kinematics(x), rtol=0, atol=1e-7)
        assert np.linalg.norm(solution.error) <= TOL


# ---- what the solver refuses -------------------------------------------------------------
def test_bad_arguments_are_refused_with_what_to_change(panda: UrdfArm, planar: UrdfArm) -> None:
    target = pose_of(panda, PANDA_READY)
    with pytest.raises(ParameterError,
                       match=r"q0 must be 7 finite values in rad \(one per joint\), got \[0\.0, 0\.0\]$"):
        solve_ik(panda, target, [0.0, 0.0])
    with pytest.raises(ParameterError, match="posture must be 7 finite values"):
        solve_ik(panda, target, PANDA_READY, posture=[math.nan] * 7)
    with pytest.raises(ParameterError, match=r"a joint-limit margin of 1\.8 leaves panda_joint2 no range"):
        solve_ik(panda, target, PANDA_READY, margin=1.8)
    with pytest.raises(ParameterError, match=r"task\.space 'pose' has 6 coordinates and the arm only 2 joints"):
        solve_ik(planar, target, [0.0, 1.5], task=TaskSpace("pose"))
    for bad in ({"tolerance": 0.0}, {"posture_gain": 1.5}, {"max_iterations": 0}, {"margin": -0.1}):
        with pytest.raises(ParameterError):
            solve_ik(panda, target, PANDA_READY, **bad)  # type: ignore[arg-type]
