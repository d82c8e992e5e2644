"""The paper's task for each robot (imcic_ros/core/robot/tasks.py): the planar placement is the
2-D task of the parameters, and each task's path is reachable within its arm's joint limits, with
the tool's orientation held, continuously, at a finite, positive operational inertia."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from imcic_ros.core.arm import ArmModel
from imcic_ros.core.controller import operational_inertia_range, task_path
from imcic_ros.core.parameters import CONTROLLER_NODE, SIM_NODE, defaults
from imcic_ros.core.robot import UrdfArm, planar_arm_urdf
from imcic_ros.core.robot.tasks import (
    JOINT_MARGIN,
    PANDA,
    PLANAR,
    ROBOT_TASKS,
    WALL_KNOTS,
    RobotTask,
    pointing_down,
    position_inertia_range,
    robot_task,
    task_joints,
)
from imcic_ros.core.task_space import Pose, TaskSpace
from imcic_ros.core.trajectory import MinimumJerkTrajectory
from imcic_ros.errors import ParameterError

URDF = Path(__file__).resolve().parents[1] / "urdf"
TOL = 1e-9  # m, rad


def _trajectory_2d() -> MinimumJerkTrajectory:
    v = defaults(CONTROLLER_NODE)
    return MinimumJerkTrajectory(v["trajectory.times"], v["trajectory.x"], v["trajectory.y"])


def test_the_planar_placement_is_the_2d_task_of_the_parameters() -> None:
    """The knots, the wall and the 400 samples of the controller's task_path, to rounding."""
    v, wall_y = defaults(CONTROLLER_NODE), defaults(SIM_NODE)["wall.y"]
    assert WALL_KNOTS.times == tuple(v["trajectory.times"])
    knots = PLANAR.knot_points()  # (8, 3)
    np.testing.assert_allclose(knots[:, 0], v["trajectory.x"], rtol=0, atol=1e-15)
    np.testing.assert_allclose(knots[:, 1], v["trajectory.y"], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(knots[:, 2], 0.0)
    assert PLANAR.wall_point[1] == wall_y
    np.testing.assert_allclose(PLANAR.path()[:, :2], task_path(_trajectory_2d()), rtol=0, atol=1e-15)


@pytest.mark.parametrize("name", list(ROBOT_TASKS))
def test_the_knots_press_0_03_m_into_the_wall_and_slide_0_40_m_along_it(name: str) -> None:
    task = ROBOT_TASKS[name]
    knots = task.knot_points()  # (8, 3)
    off = (knots - np.array(task.wall_point)) @ np.array(task.normal)  # (8,) m in front of the wall
    np.testing.assert_allclose(off, [0.20, 0.20, -0.03, -0.03, -0.03, -0.03, 0.20, 0.20], rtol=0, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(knots[4] - knots[3]), 0.40, rtol=1e-15)


@pytest.mark.parametrize("name", list(ROBOT_TASKS))
def test_the_path_is_reachable_within_the_joint_limits(name: str) -> None:
    """Every one of the 400 samples solved in the task's space (orientation held for `pose`)
    within JOINT_MARGIN of every limit, FK back to the point within 1e-9, no joint moving more
    than 0.05 rad between two samples; the margins and the position task's operational inertia
    range printed."""
    task = ROBOT_TASKS[name]
    arm = task.arm(URDF)
    q = task_joints(task, arm)  # (400, n)
    space = TaskSpace(task.space)
    for qk, target in zip(q, task.targets()):
        position, rotation = arm.forward_kinematics(qk)
        error = space.error(Pose(position, rotation), target)
        assert np.linalg.norm(error[:3]) <= TOL and np.linalg.norm(error[3:]) <= TOL, error
    lo, hi = arm.limits.position_lower, arm.limits.position_upper
    margin = np.minimum(q - lo, hi - q).min(axis=0)  # (n,) rad
    assert np.all(margin >= JOINT_MARGIN - 1e-12), dict(zip(arm.joint_names, margin))
    step = float(np.abs(np.diff(q, axis=0)).max())
    assert step < 0.05, step
    low, high = position_inertia_range(task, arm, q)
    assert 0.0 < low <= high < math.inf
    print(f"{name}: position-task operational inertia {low:.3f}–{high:.3f} kg along the path; "
          f"smallest joint margin {margin.min():.3f} rad ({arm.joint_names[int(margin.argmin())]}); "
          f"largest joint step {step:.4f} rad")


def test_the_planar_inertia_range_is_the_controllers() -> None:
    """On planar_arm_urdf's exact inertias, the range is what the controller checks the 2-D task
    with (closed-form inverse kinematics, ArmModel's M_x)."""
    arm = UrdfArm(planar_arm_urdf(ArmModel()), base_frame="base_link", tool_frame="tool_link")
    q = task_joints(PLANAR, arm)
    np.testing.assert_allclose(position_inertia_range(PLANAR, arm, q),
                               operational_inertia_range(ArmModel(), _trajectory_2d()), rtol=1e-9)


def test_the_tools_point_down_as_in_the_ready_postures() -> None:
    for name in ("panda", "ur5"):
        task = ROBOT_TASKS[name]
        assert task.rotation is not None
        np.testing.assert_allclose(task.rotation @ [0.0, 0.0, 1.0], [0.0, 0.0, -1.0], atol=1e-15)
        _, ready_rotation = task.arm(URDF).forward_kinematics(np.array(task.ready))
        np.testing.assert_allclose(task.rotation, ready_rotation, atol=1e-6)
    np.testing.assert_allclose(pointing_down(0.0), np.diag([1.0, -1.0, -1.0]), atol=1e-15)


def test_a_task_is_refused_with_what_to_change() -> None:
    with pytest.raises(ParameterError, match=r"no task for the robot 'kuka'; known robots: planar, panda, ur5"):
        robot_task("kuka")
    assert robot_task("panda") is PANDA
    fields = {f: getattr(PANDA, f) for f in ("robot", "urdf", "base_frame", "tool_frame", "ready", "space",
                                             "wall_point", "normal")}
    with pytest.raises(ParameterError, match=r"panda: the slide \(0\.0, 0\.6, 0\.8\) must lie in the wall's plane"):
        RobotTask(**fields, slide=(0.0, 0.6, 0.8))
    with pytest.raises(ParameterError, match="normal must be 3 finite values, not all zero"):
        RobotTask(**{**fields, "normal": (0.0, 0.0, 0.0)}, slide=(0.0, -1.0, 0.0))
    with pytest.raises(ParameterError, match=r"unknown task\.space 'posture'"):
        RobotTask(**{**fields, "space": "posture"}, slide=(0.0, -1.0, 0.0))


def test_the_robots_urdfs_are_found_where_the_package_runs_from() -> None:
    from imcic_ros.core.robot.tasks import default_urdf_dir

    where = default_urdf_dir()
    assert all((where / task.urdf).is_file() for task in ROBOT_TASKS.values())
