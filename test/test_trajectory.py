"""The minimum-jerk task: knots, derivatives, holds, and bad input."""

from __future__ import annotations

import numpy as np
import pytest

from imcic_ros.core.arm import ArmModel
from imcic_ros.core.parameters import CONTROLLER_NODE, defaults
from imcic_ros.core.trajectory import MinimumJerkTrajectory
from imcic_ros.errors import ParameterError, WorkspaceError


@pytest.fixture
def task() -> MinimumJerkTrajectory:
    d = defaults(CONTROLLER_NODE)
    return MinimumJerkTrajectory(d["trajectory.times"], d["trajectory.x"], d["trajectory.y"])


def test_knots_are_reached_at_rest(task: MinimumJerkTrajectory) -> None:
    for t, p in zip(task.times, task.points):
        r = task(t)
        np.testing.assert_allclose(r.x, p, atol=1e-12)
        np.testing.assert_allclose(r.dx, 0.0, atol=1e-12)
        np.testing.assert_allclose(r.ddx, 0.0, atol=1e-9)


def test_velocity_and_acceleration_are_the_derivatives_of_position(task: MinimumJerkTrajectory) -> None:
    eps = 1e-6
    for t in np.linspace(0.1, 19.9, 60):
        r, a, b = task(t), task(t - eps), task(t + eps)
        np.testing.assert_allclose(r.dx, np.subtract(b.x, a.x) / (2 * eps), atol=1e-7)
        np.testing.assert_allclose(r.ddx, np.subtract(b.dx, a.dx) / (2 * eps), atol=1e-6)


def test_scenario_task_holds_approaches_slides_and_leaves(task: MinimumJerkTrajectory) -> None:
    np.testing.assert_allclose(task(0.5).x, [0.30, 0.25])
    np.testing.assert_allclose(task(5.5).x, [0.30, 0.48])
    np.testing.assert_allclose(task(10.5).x[1], 0.48)
    np.testing.assert_allclose(task(15.5).x, [-0.10, 0.48])
    np.testing.assert_allclose(task(25.0).x, [-0.10, 0.25])
    assert 0.30 > task(10.5).x[0] > -0.10


def test_bad_knots_raise_parameter_error() -> None:
    with pytest.raises(ParameterError, match="strictly increasing"):
        MinimumJerkTrajectory([0, 2, 1], [0, 0, 0], [0, 0, 0])
    with pytest.raises(ParameterError, match="one length"):
        MinimumJerkTrajectory([0, 1], [0.3], [0.25, 0.3])


def test_unreachable_points_and_segments_raise_workspace_error() -> None:
    arm = ArmModel()
    with pytest.raises(WorkspaceError, match="out of reach"):
        MinimumJerkTrajectory([0, 1], [0.3, 0.7], [0.25, 0.25]).check_reachable(arm)
    with pytest.raises(WorkspaceError, match="passes"):
        # Both ends reachable, the straight line between them passes through the base.
        MinimumJerkTrajectory([0, 1], [0.3, -0.3], [0.0, 0.0]).check_reachable(arm)
