"""The reference sources: task time from activation, the approach, hold, and target moves."""

from __future__ import annotations

import math

import numpy as np
import pytest

from imcic_ros.core.arm import ArmModel
from imcic_ros.core.moves import QuinticMove
from imcic_ros.core.reference import HoldReference, TargetReference, TaskReference
from imcic_ros.core.trajectory import MinimumJerkTrajectory
from imcic_ros.errors import WorkspaceError

TASK = MinimumJerkTrajectory([0.0, 2.0, 4.0], [0.3, 0.3, 0.1], [0.3, 0.25, 0.25])
ARM = ArmModel((0.4, 0.4), (2.0, 1.0), 0.0, 0.0)


@pytest.mark.parametrize("v0, a0", [((0.0, 0.0), (0.0, 0.0)), ((0.2, -0.1), (1.0, 3.0))])
def test_a_quintic_move_meets_its_end_conditions_and_its_derivatives_are_the_finite_differences(
    v0: tuple[float, float], a0: tuple[float, float]
) -> None:
    move = QuinticMove((0.1, 0.2), (0.3, 0.1), 1.5, v0, a0)
    start, end = move(0.0), move(1.5)
    np.testing.assert_allclose(start.x, (0.1, 0.2), atol=1e-15)
    np.testing.assert_allclose(start.dx, v0, atol=1e-12)
    np.testing.assert_allclose(start.ddx, a0, atol=1e-12)
    np.testing.assert_allclose(move(1.5 - 1e-9).x, (0.3, 0.1), atol=1e-9)
    np.testing.assert_allclose(move(1.5 - 1e-9).dx, (0.0, 0.0), atol=1e-7)
    assert end.dx == (0.0, 0.0) and end.ddx == (0.0, 0.0)
    h = 1e-6
    for tau in (0.2, 0.7, 1.3):
        fd_v = (np.array(move(tau + h).x) - np.array(move(tau - h).x)) / (2 * h)
        fd_a = (np.array(move(tau + h).dx) - np.array(move(tau - h).dx)) / (2 * h)
        np.testing.assert_allclose(move(tau).dx, fd_v, rtol=1e-6, atol=1e-8)
        np.testing.assert_allclose(move(tau).ddx, fd_a, rtol=1e-5, atol=1e-6)


def test_the_task_from_the_first_knot_is_the_trajectory_itself_bit_for_bit() -> None:
    ref = TaskReference(TASK, approach_time=2.0, approach_tolerance=0.005)
    ref.start(0.0, (0.3, 0.3))
    assert ref.approach is None
    for t in np.linspace(0.0, 5.0, 101):
        assert ref(float(t)) == TASK(float(t))
        assert ref.task_time(float(t)) == float(t)


def test_the_task_runs_on_task_time_from_activation_on_a_wall_clock() -> None:
    ref = TaskReference(TASK, approach_time=2.0, approach_tolerance=0.005)
    t0 = 1.7e9
    ref.start(t0, (0.3, 0.3))
    for tau in (0.0, 0.5, 1.0, 3.0):
        np.testing.assert_allclose(ref(t0 + tau).x, TASK(tau).x, atol=1e-6)  # float stamps near 1.7e9


def test_the_task_away_from_its_first_knot_starts_with_an_approach_from_the_measured_tip() -> None:
    ref = TaskReference(TASK, approach_time=1.0, approach_tolerance=0.005)
    ref.start(10.0, (0.2, 0.4))
    assert ref.approach is not None
    assert ref(10.0).x == (0.2, 0.4) and ref(10.0).dx == (0.0, 0.0)
    np.testing.assert_allclose(ref(11.0).x, (0.3, 0.3))
    assert ref.task_time(11.0) == 0.0 and ref.task_time(10.0) == -1.0
    assert ref(12.5) == TASK(1.5)


def test_hold_keeps_the_pose_at_activation() -> None:
    ref = HoldReference()
    ref.start(3.0, (0.25, 0.31))
    assert ref(3.0) == ref(100.0) == ((0.25, 0.31), (0.0, 0.0), (0.0, 0.0))


def test_a_target_is_reached_at_no_more_than_the_maximum_speed_and_a_new_one_replans_smoothly() -> None:
    ref = TargetReference(ARM, max_speed=0.1)
    ref.start(0.0, (0.3, 0.3))
    assert ref(5.0).x == (0.3, 0.3)
    duration = ref.set_target((0.4, 0.2), 1.0)
    t = np.linspace(1.0, 1.0 + duration, 400)
    speeds = [math.hypot(*ref(float(ti)).dx) for ti in t]
    assert max(speeds) <= 0.1 * 1.002 and max(speeds) > 0.09
    np.testing.assert_allclose(ref(1.0 + duration).x, (0.4, 0.2))
    mid = 1.0 + duration / 2
    before = ref(mid)
    ref.set_target((0.2, 0.35), mid)
    after = ref(mid)
    np.testing.assert_allclose(after.x, before.x, atol=1e-12)
    np.testing.assert_allclose(after.dx, before.dx, atol=1e-12)
    np.testing.assert_allclose(after.ddx, before.ddx, atol=1e-9)


@pytest.mark.parametrize("target", [(float("nan"), 0.2), (0.9, 0.0), (0.0, 0.0)])
def test_a_target_that_is_not_a_reachable_point_is_refused_and_changes_nothing(target: tuple[float, float]) -> None:
    ref = TargetReference(ARM, max_speed=0.1)
    ref.start(0.0, (0.3, 0.3))
    ref.set_target((0.35, 0.3), 0.0)
    before = [ref(float(t)) for t in (0.1, 0.5, 2.0)]
    with pytest.raises(WorkspaceError, match="target"):
        ref.set_target(target, 0.2)
    assert [ref(float(t)) for t in (0.1, 0.5, 2.0)] == before
