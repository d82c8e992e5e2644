"""`reference.source` on a URDF arm, without ROS: the Panda's controller core
(core/robot/arm_controller.py, the planar arm's reference sources of core/reference.py on its
position axes): targets (`ArmController.set_target`) in the simulator's plant and the ones it
refuses (arm_settings.py `ArmSettings.check_move`), the task's approach to its first knot, the
stop of a tool moving at activation, and a change of reference.max_speed while it moves."""

from __future__ import annotations

import numpy as np
import pytest

from imcic_ros.core.controller import ControlOutput
from imcic_ros.core.laws import law_class
from imcic_ros.core.moves import MIN_JERK_PEAK
from imcic_ros.core.robot.arm_controller import ArmController
from imcic_ros.core.robot.tasks import PANDA, default_urdf_dir, task_joints
from imcic_ros.errors import ImcicError, ParameterError, UnstableGainError, WorkspaceError
from imcic_ros.sim.urdf.plant import UrdfPlant
from imcic_ros.sim.urdf.task_run import TaskRunSettings, set_up_task


def _run(core: ArmController, plant: UrdfPlant, steps: int) -> list[tuple[np.ndarray, ControlOutput]]:
    """`steps` control periods of `core` on `plant`: the measured x and the step's output each."""
    out = []
    for _ in range(steps):
        reading = plant.read()
        state = core.measure(reading.t, reading.position, reading.velocity, reading.wrench)
        step = core.step(state)
        plant.step(step.tau)
        out.append((np.array(state.x), step))
    return out


def _still(core: ArmController, q: np.ndarray, t: float) -> ControlOutput:
    return core.step(core.measure(t, q, np.zeros(7), [0.0] * 6))


def test_the_panda_reaches_each_target_at_the_speed_limit_without_a_jump_in_the_reference() -> None:
    """Under gravity with a 10 % model error: the hold at activation, a move of 0.1 m, then a
    new target (0.1 m ahead) at 0.6 of that move, re-planned from the moving reference."""
    setup = set_up_task(PANDA, default_urdf_dir(), TaskRunSettings(gravity=(0.0, 0.0, -9.81), duration=1.0))
    core, plant = ArmController({**setup.values, "reference.source": "target"}), setup.plant
    max_speed, period = float(core.values["reference.max_speed"]), float(core.values["control_period"])
    with pytest.raises(ParameterError, match="once the controller has commanded a state"):
        core.set_target((0.6, 0.3, 0.4))
    held = _run(core, plant, 20)
    x0 = np.array(held[0][1].reference.x)
    assert all(np.array_equal(step.reference.x, x0) for _, step in held), "the hold at the first step"
    first = x0 + np.array([0.0, -0.1, 0.0])
    duration = core.set_target(tuple(first))
    assert duration == pytest.approx(MIN_JERK_PEAK * 0.1 / max_speed)  # the rest-to-rest bound
    moving = _run(core, plant, round(0.6 * duration / period))
    jump = np.linalg.norm(np.array(moving[0][1].reference.x) - np.array(held[-1][1].reference.x))
    assert jump < 1e-4, f"x_d jumped {jump * 1e3:.4f} mm at the first set_target"
    peak = max(float(np.linalg.norm(step.reference.dx)) for _, step in moving)
    assert abs(peak - max_speed) < 0.05 * max_speed, f"peak reference speed {peak:.4f} m/s"
    second = x0 + np.array([0.0, -0.15, -0.05])
    before = moving[-1][1].reference
    duration = core.set_target(tuple(second))
    after = _run(core, plant, round((duration + 1.0) / period))
    step = np.array(after[0][1].reference.x) - np.array(before.x)
    jump = np.linalg.norm(step)  # the reference's motion over the step, at most max_speed·L = 0.1 mm
    assert jump < 1e-4, f"x_d moved {jump * 1e3:.4f} mm over the step of the set_target during a move"
    ahead = np.linalg.norm(step - np.array(before.dx) * period)  # beyond where ẋ_d was taking it
    assert ahead < 1e-6, f"x_d jumped {ahead * 1e3:.5f} mm at the set_target during a move"
    assert np.linalg.norm(np.array(after[0][1].reference.dx) - np.array(before.dx)) < 1e-3, "ẋ_d goes on"
    peak = max(float(np.linalg.norm(step.reference.dx)) for _, step in after)
    assert peak <= 1.001 * max_speed, f"peak reference speed {peak:.4f} m/s"  # from a moving start: below
    error = float(np.linalg.norm(after[-1][0] - second))
    assert error < 1e-3, f"the tool is {error * 1e3:.3f} mm from the target 1 s after the move"
    assert core.faults == 0 and core.breach is None


def _refused(core: ArmController, q: np.ndarray, target: tuple[float, ...], error: type[ImcicError]) -> str:
    """The reason `core`, holding at q, refuses `target`; its reference is unchanged."""
    before = _still(core, q, 0.010).reference
    with pytest.raises(error) as err:
        core.set_target(target)
    assert _still(core, q, 0.011).reference == before
    return str(err.value)


def test_a_target_out_of_reach_beyond_the_joint_limits_or_where_the_law_is_unstable_is_refused() -> None:
    panda_values = set_up_task(PANDA, default_urdf_dir(), TaskRunSettings(duration=0.01)).values
    values = {**panda_values, "reference.source": "target"}
    path = task_joints(PANDA, PANDA.arm(default_urdf_dir()))
    q = path[0]  # the task's first knot, (0.6, 0.2, 0.4) m
    core = ArmController(values)
    _still(core, q, 0.0)
    x0 = np.array(core.prev_state.x)  # type: ignore[union-attr]
    reason = _refused(core, q, (2.0, 0.0, 0.5), WorkspaceError)
    assert "the move to the target (2.0000, 0.0000, 0.5000) m cannot be solved" in reason and "out of reach" in reason
    assert "give 3 finite coordinates (x, y, z)" in _refused(core, q, (0.6, 0.3), WorkspaceError)
    core.set_parameters({"reference.source": "task"})
    assert "only with reference.source target, not task" in _refused(core, q, tuple(x0), ParameterError)

    # joint_limits 0.1 rad around the task's joints: taken along the task, not 0.1 m along +y
    tight = ArmController({**values, "joint_limits.lower": (path.min(0) - 0.1).tolist(),
                           "joint_limits.upper": (path.max(0) + 0.1).tolist()})
    _still(tight, q, 0.0)
    reason = _refused(tight, q, tuple(x0 + np.array([0.0, 0.1, 0.0])), WorkspaceError)
    assert "outside joint_limits" in reason and "give another target or widen joint_limits" in reason, reason

    # tde.mbar at 0.995 of the window's top along the task: stable there, not where the smallest
    # operational inertia is 2.7 % below the task's (the tool lower, nearer the base).
    law = law_class(core.settings.law_name)
    top = law.stable_range(core.settings.law_config)[1] / law.derived(core.settings.law_config).filter_gain
    edge = ArmController({**values, "tde.mbar": [0.995 * top] * 3})
    _still(edge, q, 0.0)
    assert edge.set_target(tuple(x0 + np.array([0.0, -0.1, 0.0]))) > 0.0  # near the task: taken
    edge.activate()
    _still(edge, q, 0.0)
    reason = _refused(edge, q, tuple(x0 + np.array([-0.3, -0.4, -0.3])), UnstableGainError)
    assert reason.startswith("the move to the target (0.3000, -0.2000, 0.1000) m: tde.mbar"), reason
    assert "cannot be stable" in reason


def _panda_core(source: str, **values: object) -> tuple[ArmController, np.ndarray]:
    """The Panda's core with `reference.source` `source` (and `values`), and the joints of its
    task's first knot."""
    task_values = set_up_task(PANDA, default_urdf_dir(), TaskRunSettings(duration=0.01)).values
    path = task_joints(PANDA, PANDA.arm(default_urdf_dir()))
    return ArmController({**task_values, "reference.source": source, **values}), path[0].copy()


def test_the_task_on_a_urdf_arm_approaches_its_first_knot_from_where_the_tool_is() -> None:
    # The planar arm's TaskReference on the Panda's position axes: from the tool 0.25 rad of the
    # first joint away (~0.15 m), a minimum-jerk approach at most reference.max_speed at its
    # peak, then the knots, task time from the approach's end. x_d starts at the tool: no jump.
    core, q = _panda_core("task", **{"reference.max_speed": 0.05})
    q[0] += 0.25
    period = float(core.values["control_period"])
    first = _still(core, q, 0.0)
    x0 = np.array(core.prev_state.x[:3])  # type: ignore[union-attr]
    np.testing.assert_array_equal(first.reference.x[:3], x0)
    assert first.reference.x[3:] == (0.0, 0.0, 0.0) or len(first.reference.x) == 3
    knot = np.array(core.settings.trajectory.first_point)
    distance = float(np.linalg.norm(knot - x0))
    assert distance > 0.1
    duration = MIN_JERK_PEAK * distance / 0.05  # longer than reference.approach_time (3 s)
    assert core.task_time(0.0) == pytest.approx(-duration)
    refs = [_still(core, q, k * period).reference for k in range(1, round(duration / period) + 2)]
    peak = max(float(np.linalg.norm(r.dx)) for r in refs)
    assert abs(peak - 0.05) < 0.05 * 0.05, f"the approach peaks at {peak:.4f} m/s"
    np.testing.assert_allclose(refs[-1].x[:3], knot, atol=1e-9)
    assert core.task_time(duration) == pytest.approx(0.0, abs=1e-12)
    assert core.breach is None or core.breach.limit != "reference"


def test_a_tool_moving_at_activation_is_brought_to_rest_on_a_urdf_arm() -> None:
    # `hold` from a moving tool: x_d starts at the tool at its velocity (bumpless) and comes to
    # rest |ẋ|·T/2 ahead, T = max(0.2 s, |ẋ| / 0.5 m/s²), as on the planar arm.
    core, q = _panda_core("hold")
    dq = np.zeros(7)
    dq[0] = 0.3
    state = core.measure(0.0, q, dq, [0.0] * 6)
    out = core.step(state)
    x, v = np.array(state.x[:3]), np.array(state.dx[:3])
    np.testing.assert_array_equal(out.reference.x[:3], x)
    np.testing.assert_allclose(out.reference.dx[:3], v, atol=1e-15)
    speed = float(np.linalg.norm(v))
    stop = max(0.2, speed / 0.5)
    rest = _still(core, q, stop + 0.01).reference
    np.testing.assert_allclose(rest.x[:3], x + 0.5 * v * stop, atol=1e-12)
    assert np.linalg.norm(rest.dx) == 0.0


def test_an_approach_the_arm_cannot_make_stops_the_law_before_any_torque_with_the_reason() -> None:
    # joint_limits 0.1 rad around the task's joints: the approach from the first joint 0.4 rad
    # beyond them leaves them.
    path = task_joints(PANDA, PANDA.arm(default_urdf_dir()))
    core, q = _panda_core("task", **{"joint_limits.lower": (path.min(0) - 0.1).tolist(),
                                     "joint_limits.upper": (path.max(0) + 0.1).tolist()})
    q[0] = path[:, 0].max() + 0.4
    out = _still(core, q, 0.0)
    assert out.tau == core.zero and out.breach is not None and out.breach.limit == "reference"
    assert "the approach to the task's first knot" in out.breach.text, out.breach.text


def test_a_new_max_speed_during_a_move_is_the_next_move_s_and_x_d_does_not_jump() -> None:
    core, q = _panda_core("target")
    period, max_speed = float(core.values["control_period"]), float(core.values["reference.max_speed"])
    _still(core, q, 0.0)
    x0 = np.array(core.prev_state.x[:3])  # type: ignore[union-attr]
    goal = x0 + np.array([0.0, -0.1, 0.0])
    first = core.set_target(tuple(goal))
    assert first == pytest.approx(MIN_JERK_PEAK * 0.1 / max_speed)
    before = [_still(core, q, k * period).reference for k in range(1, 200)]
    core.set_parameters({"reference.max_speed": 0.5 * max_speed})
    after = _still(core, q, 200 * period).reference
    step = np.array(after.x) - np.array(before[-1].x)
    assert np.linalg.norm(step - np.array(before[-1].dx) * period) < 1e-6, "x_d jumped at the change"
    # The move in progress keeps its plan; the next one takes the new limit.
    end = _still(core, q, first + period).reference
    np.testing.assert_allclose(end.x[:3], goal, atol=1e-12)
    second = core.set_target(tuple(goal + np.array([0.0, 0.0, 0.1])))
    assert second == pytest.approx(MIN_JERK_PEAK * 0.1 / (0.5 * max_speed))


def test_an_approach_re_planned_along_its_checked_path_is_not_solved_again(monkeypatch: pytest.MonkeyPatch) -> None:
    """A new reference.max_speed during the approach continues it from x_d along the same line:
    its path lies on the path checked at activation, so it is taken without solving it again
    (the inverse kinematics held the commands ~20 ms on the Panda); a change of anything else
    the check depends on, with it, solves the new path again."""
    from imcic_ros.core.robot.arm_settings import ArmSettings

    solved: list[int] = []
    check_move = ArmSettings.check_move
    monkeypatch.setattr(ArmSettings, "check_move",
                        lambda self, path, *a, **k: (solved.append(len(path)), check_move(self, path, *a, **k))[1])
    core, q = _panda_core("task", **{"reference.max_speed": 0.05})
    q[0] += 0.25
    period = float(core.values["control_period"])
    _still(core, q, 0.0)
    assert solved == [41]  # the approach, at activation
    refs = [_still(core, q, k * period).reference for k in range(1, 300)]
    core.set_parameters({"reference.max_speed": 0.04})
    after = _still(core, q, 300 * period).reference
    assert solved == [41], "the re-planned approach was solved again"
    step = np.array(after.x) - np.array(refs[-1].x)
    assert np.linalg.norm(step - np.array(refs[-1].dx) * period) < 1e-6, "x_d jumped at the change"
    assert core.task_time(300 * period) < 0.0  # still approaching, now slower
    core.set_parameters({"reference.max_speed": 0.045, "ft.tare_samples": 100})
    assert solved == [41, 41]


def test_the_distance_to_a_checked_path_is_each_points_to_its_nearest_segment() -> None:
    from imcic_ros.core.moves import path_distances

    path = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0]])
    points = np.array([[0.5, 0.0, 0.0], [1.0, 0.5, 2e-4], [0.5, -1e-3, 0.0], [2.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
    np.testing.assert_allclose(path_distances(points, path), [0.0, 2e-4, 1e-3, 1.0, 1.0], atol=1e-15)
