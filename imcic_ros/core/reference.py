"""Where the controller's reference x_d(t) comes from (parameter `reference.source`).

Every source runs on *task time*: seconds since the controller was activated (its first
commanded state after activation), on whatever clock stamps the states, so that a driver's
wall-clock stamps (~1.7e9 s) and the simulator's sim time (from 0) give the same task. Every
source starts where the tip is, at the tip's velocity (x_d = x, ẋ_d = ẋ), so that activation
is bumpless for the law; a moving tip is brought to rest by a minimum-jerk stop first (*assumed*:
a stop of STOP_TIME_S or longer, at most STOP_DECELERATION on average).

- `task`: the scripted knots (`trajectory.*`). When the measured tip is farther than
  `reference.approach_tolerance` (m) from the first knot at activation, or moving faster than
  APPROACH_SPEED_TOLERANCE, a minimum-jerk move from where the tip is to the first knot comes
  first, and the task's clock starts when it ends. The move takes `reference.approach_time`
  (s), or longer where that would be faster than `reference.max_speed` (m/s) at its peak. The
  paper's runs start at the first knot: no approach, and task time is the simulator's time.
- `hold`: the tip pose at activation (where a moving tip comes to rest), at rest.
- `target`: a point given on `~/target`, reached by a minimum-jerk move whose peak speed is at
  most `reference.max_speed` (m/s); a new target re-plans from the reference's present
  position, velocity and acceleration, so x_d stays twice differentiable.

A change of the settings while a source runs never makes x_d jump (`continue_source`): what
the change does not touch goes on as it was (a new `reference.max_speed` is the next move's; a
new approach time is the next approach's); a new source, or new knots, starts from the
reference in use (its position, velocity and acceleration), as a new target does: `task`
then approaches its first knot from there.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from typing import Any, Protocol

from imcic_ros.core.arm import ArmModel
from imcic_ros.core.moves import MIN_MOVE_TIME_S, Point, QuinticMove, move_within, stopping
from imcic_ros.core.trajectory import ReferencePoint
from imcic_ros.errors import ParameterError, WorkspaceError

__all__ = [
    "REFERENCE_SOURCES",
    "HoldReference",
    "Knots",
    "ReferenceSource",
    "TargetReference",
    "TaskReference",
    "continue_source",
    "reference_source",
]


class Knots(Protocol):
    """The task's knots as a source runs them: x_d, ẋ_d, ẍ_d at task time (s) on the
    position axes, the first knot (m), and whether another has the same knots
    (`core.trajectory.MinimumJerkTrajectory` on the planar arm, the URDF arm's
    `KnotTrajectory` on x, y or x, y, z)."""

    @property
    def first_point(self) -> Point: ...

    def same_knots(self, other: Any) -> bool: ...

    def __call__(self, t: float) -> ReferencePoint: ...


#: A tip faster than this at activation (m/s) is moving: the task begins with an approach.
APPROACH_SPEED_TOLERANCE = 1e-3


class ReferenceSource(ABC):
    """x_d on task time. `start` is called at activation with the time t0 of the first state
    the controller commands (s, the states' clock) and the measured tip x (m)."""

    name: str = ""

    def __init__(self) -> None:
        self.t0: float | None = None

    @property
    def started(self) -> bool:
        return self.t0 is not None

    def start(self, t0: float, x: Point, dx: Point | None = None, ddx: Point | None = None) -> None:
        """From state time t0 (s) at x (m), ẋ (m/s), ẍ (m/s²; None: 0) on the task's position
        axes: the measured tip at activation, or the reference in use when a source takes over
        from another."""
        self.t0 = float(t0)

    def opening(self) -> tuple[QuinticMove, str] | None:
        """The move a just-started source makes first (an approach, a stop) and what a refusal
        calls it; None if it makes none."""
        return None

    def carries(self, new: ReferenceSource, t: float) -> bool:
        """Whether this running source can go on under `new`'s settings (same kind, nothing it
        is using changed) rather than `new` taking over at state time t (s)."""
        return False

    def adopt(self, new: ReferenceSource) -> None:  # noqa: B027 - optional hook, no-op by default
        """Take `new`'s settings for what is still to come (see `carries`)."""

    def task_time(self, t: float) -> float:
        """Seconds of the task at state time t (s); negative during an approach."""
        assert self.t0 is not None, "start() the reference source first"
        return t - self.t0

    @abstractmethod
    def __call__(self, t: float) -> ReferencePoint:
        """x_d, ẋ_d, ẍ_d at state time t (s)."""


class TaskReference(ReferenceSource):
    """The scripted task, after an approach to its first knot when the tip starts away from it."""

    name = "task"

    def __init__(
        self,
        trajectory: Knots,
        approach_time: float,
        approach_tolerance: float,
        max_speed: float = math.inf,
    ) -> None:
        super().__init__()
        self.trajectory = trajectory
        self.approach_time = float(approach_time)
        self.approach_tolerance = float(approach_tolerance)
        self.max_speed = float(max_speed)
        self.approach: QuinticMove | None = None

    @property
    def first_knot(self) -> Point:
        return self.trajectory.first_point

    def start(self, t0: float, x: Point, dx: Point | None = None, ddx: Point | None = None) -> None:
        super().start(t0, x, dx, ddx)
        first = self.first_knot
        far = math.dist(x, first) > self.approach_tolerance
        moving = dx is not None and math.hypot(*dx) > APPROACH_SPEED_TOLERANCE
        self.approach = move_within(x, first, self.approach_time, self.max_speed, dx, ddx) if far or moving else None

    def opening(self) -> tuple[QuinticMove, str] | None:
        return None if self.approach is None else (self.approach, "the approach to the task's first knot")

    def carries(self, new: ReferenceSource, t: float) -> bool:
        if not isinstance(new, TaskReference) or not self.trajectory.same_knots(new.trajectory):
            return False
        approaching = self.approach is not None and self.task_time(t) < 0.0
        same = (new.approach_time, new.approach_tolerance, new.max_speed) == (
            self.approach_time, self.approach_tolerance, self.max_speed)
        return same or not approaching

    def adopt(self, new: ReferenceSource) -> None:
        assert isinstance(new, TaskReference)
        self.approach_time, self.approach_tolerance, self.max_speed = (
            new.approach_time, new.approach_tolerance, new.max_speed)

    def task_time(self, t: float) -> float:
        lead = self.approach.duration if self.approach is not None else 0.0
        return super().task_time(t) - lead

    def __call__(self, t: float) -> ReferencePoint:
        assert self.t0 is not None, "start() the reference source first"
        if self.approach is None:
            return self.trajectory(t - self.t0)
        tau = t - self.t0
        if tau < self.approach.duration:
            return self.approach(tau)
        return self.trajectory(tau - self.approach.duration)


class HoldReference(ReferenceSource):
    """The tip pose at activation, at rest."""

    name = "hold"

    def __init__(self) -> None:
        super().__init__()
        self.stop: QuinticMove | None = None

    @property
    def pose(self) -> Point:
        assert self.stop is not None, "start() the reference source first"
        return self.stop.p1

    def start(self, t0: float, x: Point, dx: Point | None = None, ddx: Point | None = None) -> None:
        super().start(t0, x, dx, ddx)
        self.stop = stopping(x, dx, ddx)

    def opening(self) -> tuple[QuinticMove, str] | None:
        return None if self.stop is None else (self.stop, "the hold pose")

    def carries(self, new: ReferenceSource, t: float) -> bool:
        return isinstance(new, HoldReference)

    def __call__(self, t: float) -> ReferencePoint:
        assert self.stop is not None and self.t0 is not None, "start() the reference source first"
        return self.stop(t - self.t0)


class TargetReference(ReferenceSource):
    """Holds the pose at activation until a target comes, then moves to each target in turn.
    `model`: the planar arm, whose reach `check_target` checks; None on a URDF arm, whose
    controller checks each move's path by inverse kinematics (`ArmSettings.check_move`)."""

    name = "target"

    def __init__(self, model: ArmModel | None, max_speed: float, margin: float = 1e-3) -> None:
        super().__init__()
        self.model = model
        self.max_speed = float(max_speed)
        self.margin = margin
        self.move: QuinticMove | None = None
        self.move_start = 0.0
        self.target: Point | None = None

    def start(self, t0: float, x: Point, dx: Point | None = None, ddx: Point | None = None) -> None:
        super().start(t0, x, dx, ddx)
        self.move = stopping(x, dx, ddx)
        self.move_start = float(t0)
        self.target = None

    def opening(self) -> tuple[QuinticMove, str] | None:
        return None if self.move is None else (self.move, "the pose held until a target comes")

    def carries(self, new: ReferenceSource, t: float) -> bool:
        return isinstance(new, TargetReference)

    def adopt(self, new: ReferenceSource) -> None:
        assert isinstance(new, TargetReference)
        self.model, self.max_speed, self.margin = new.model, new.max_speed, new.margin

    def check_target(self, p: Point) -> Point:
        """The target as floats; raises WorkspaceError (saying why) for a NaN one, one of another
        number of axes than the task's, or (the planar arm) one out of reach."""
        if self.model is None:
            assert self.move is not None, "start() the reference source first"
            goal = tuple(float(v) for v in p)
            k = len(self.move.p0)
            if len(goal) != k or not all(math.isfinite(v) for v in goal):
                raise WorkspaceError(f"target {list(goal)} m: give {k} finite coordinates ({', '.join('xyz'[:k])})")
            return goal
        x, y = float(p[0]), float(p[1])
        if not (math.isfinite(x) and math.isfinite(y)):
            raise WorkspaceError(f"target ({x}, {y}) m is not a finite point")
        l1, l2 = self.model.link_lengths
        r_min, r_max = abs(l1 - l2) + self.margin, l1 + l2 - self.margin
        r = math.hypot(x, y)
        if not r_min <= r <= r_max:
            raise WorkspaceError(
                f"target ({x:.4f}, {y:.4f}) m is out of reach: its distance {r:.4f} m from the base "
                f"must lie in [{r_min:.4f}, {r_max:.4f}] m"
            )
        return (x, y)

    def plan(self, p: Point, t: float) -> QuinticMove:
        """The move to p (checked: `check_target`) from the reference at state time t (s), not
        taken yet; raises WorkspaceError for a target the arm cannot reach."""
        goal = self.check_target(p)
        assert self.move is not None and self.t0 is not None, "start() the reference source first"
        now = self(t)
        return move_within(now.x, goal, MIN_MOVE_TIME_S, self.max_speed, now.dx, now.ddx)

    def follow(self, move: QuinticMove, t: float) -> float:
        """Take `move` (a `plan` from state time t) from t on; its duration, s."""
        self.move, self.move_start, self.target = move, float(t), move.p1
        return move.duration

    def set_target(self, p: Point, t: float) -> float:
        """Move to p from state time t on; returns the move's duration, s. Raises
        WorkspaceError and changes nothing for a target the arm cannot reach."""
        return self.follow(self.plan(p, t), t)

    def __call__(self, t: float) -> ReferencePoint:
        assert self.move is not None, "start() the reference source first"
        return self.move(t - self.move_start)


#: `reference.source` value → what builds the source from the controller's parameters.
REFERENCE_SOURCES: tuple[str, ...] = ("task", "hold", "target")


def reference_source(values: Mapping[str, Any], trajectory: Knots, model: ArmModel | None) -> ReferenceSource:
    """The source that `reference.source` names (`model`: see TargetReference); raises
    ParameterError listing the known ones."""
    name = values["reference.source"]
    if name == "task":
        return TaskReference(
            trajectory, values["reference.approach_time"], values["reference.approach_tolerance"],
            values["reference.max_speed"],
        )
    if name == "hold":
        return HoldReference()
    if name == "target":
        return TargetReference(model, values["reference.max_speed"])
    raise ParameterError(f"reference.source {name!r} is not one of {', '.join(REFERENCE_SOURCES)}")


def continue_source(
    old: ReferenceSource,
    new: ReferenceSource,
    t: float | None,
    check: Callable[[ReferenceSource], None] = lambda source: None,
) -> ReferenceSource:
    """The source to run from state time t (s, the last state commanded) on when the settings
    change from those that built `old` to those that built `new` (not started): `old` itself,
    with `new`'s settings for what is to come, where it `carries` them; else `new`, started from
    `old`'s reference at t (position, velocity, acceleration), so that x_d does not jump, once
    `check(new)` has passed (it raises to refuse). Before `old` has started (t None): `new`, to
    start at the next step from the measured tip."""
    if not old.started or t is None:
        return new
    if old.carries(new, t):
        old.adopt(new)
        return old
    r = old(t)
    new.start(t, r.x, r.dx, r.ddx)
    check(new)
    return new
