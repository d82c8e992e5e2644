"""The paper's experiment for each robot in urdf/: a wall plane, the knots of the task and the
tool's orientation, in the robot's base frame.

The 2-D task (docs/scenario.md; the defaults of `trajectory.times`, `trajectory.x`,
`trajectory.y` and `wall.y`) is written here once in the wall's own coordinates, `WALL_KNOTS`:
`along` (m) along the slide direction from the wall point, and `off` (m) along the wall's
normal (> 0 in front of the wall, < 0 inside it):

| time (s) | along (m) | off (m) | the 2-D task (x, y), wall y = 0.45 m |
| --- | --- | --- | --- |
| 0 – 1 | 0 | 0.20 | rest at (0.30, 0.25) |
| 1 – 5 | 0 | 0.20 → −0.03 | approach to 0.03 m inside the wall |
| 5 – 6 | 0 | −0.03 | hold |
| 6 – 15 | 0 → 0.40 | −0.03 | slide 0.40 m along the wall |
| 15 – 16 | 0.40 | −0.03 | hold |
| 16 – 19 | 0.40 | −0.03 → 0.20 | leave to 0.20 m off the wall |
| 19 – 20 | 0.40 | 0.20 | rest |

A `RobotTask` places that task in front of an arm: the point p = wall_point + along·slide +
off·normal, a plane through `wall_point` with `normal` (unit, out of the wall towards the arm,
as `imcic_ros.sim.urdf.WallPlane` takes it). An affine map keeps the segments straight and their
minimum-jerk timing, so the 3-D task is the 2-D one, point for point. `PLANAR` places it where
the 2-D task is; `PANDA` and `UR5` on a table.

For the Panda and the UR5 the wall is horizontal, a table pressed from above, with the tool
pointing straight down in the arm's ready orientation, 0.60 m in front of the base, the slide
across the front from left (+y) to right (−y). There both arms hold the task far from their
limits: every joint stays more than 1 rad inside them along the whole path. A vertical wall
with the flange pointing forwards, the literal 3-D reading of the paper's horizontal-plane arm,
takes the Panda's panda_joint5 to within 0.2 rad of its limit along the slide (walls 0.5–0.7 m
in front, 0.5 m high), and past it at 0.3–0.4 m high. The cost of the table: gravity acts
along the wall's normal, so an error in the model's gravity torque loads the contact force (the
paper's arm moves without gravity; give the plant and the model gravity 0 to match it).

`task_joints` solves a task's path (the 400 samples at which `controller.task_path` samples the
2-D task) by inverse kinematics, held `JOINT_MARGIN` inside the URDF's joint limits;
`position_inertia_range` gives the range of the position task's operational inertia along it.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from imcic_ros.core.robot.inverse_kinematics import solve_ik, solve_ik_path
from imcic_ros.core.robot.urdf_arm import UrdfArm
from imcic_ros.core.task_space import Pose, TaskSpace
from imcic_ros.core.trajectory import MinimumJerkTrajectory
from imcic_ros.errors import ParameterError

__all__ = [
    "JOINT_MARGIN",
    "PANDA",
    "PLANAR",
    "ROBOT_TASKS",
    "UR5",
    "WALL_KNOTS",
    "RobotTask",
    "WallKnots",
    "default_urdf_dir",
    "pointing_down",
    "position_inertia_range",
    "robot_task",
    "task_joints",
]

Vec = NDArray[np.float64]
Mat = NDArray[np.float64]

#: How far inside every URDF joint limit a task's path must stay, rad (m for a prismatic joint).
JOINT_MARGIN = 0.3


class WallKnots(NamedTuple):
    """Knots of a task in the wall's coordinates: times (s), `along` the slide from the wall
    point (m), `off` the wall along its normal (m, < 0 inside it)."""

    times: tuple[float, ...]
    along: tuple[float, ...]
    off: tuple[float, ...]


#: The 2-D task's knots (docs/scenario.md) in the wall's coordinates (see the module's table).
WALL_KNOTS = WallKnots(
    times=(0.0, 1.0, 5.0, 6.0, 15.0, 16.0, 19.0, 20.0),
    along=(0.0, 0.0, 0.0, 0.0, 0.40, 0.40, 0.40, 0.40),
    off=(0.20, 0.20, -0.03, -0.03, -0.03, -0.03, 0.20, 0.20),
)


def _unit(v: Sequence[float], name: str) -> Vec:
    a = np.array(v, dtype=np.float64)
    norm = float(np.linalg.norm(a))
    if a.shape != (3,) or not (math.isfinite(norm) and norm > 0.0):
        raise ParameterError(f"{name} must be 3 finite values, not all zero, got {list(v)}")
    return a / norm


def _read_only(a: Vec | Mat) -> Vec | Mat:
    a = np.array(a, dtype=np.float64)
    a.flags.writeable = False
    return a


def pointing_down(yaw: float) -> Mat:
    """The rotation (3, 3) of a tool whose z axis points down (−z of the base) and whose x axis
    is the base's x turned by `yaw` rad about z: Rz(yaw) Rx(π)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])


@dataclass(frozen=True, eq=False)
class RobotTask:
    """The paper's task placed in front of one arm, in its base frame.

    robot: the name; urdf: the file's name in urdf/; base_frame, tool_frame, locked_joints:
    `UrdfArm`'s; ready: the arm's ready posture (n,) rad, where the inverse kinematics of the
    first knot starts (it picks the branch) and which a redundant arm is pulled toward;
    space: the `task.space` the task is held in; wall_point (3,) m, normal (3,) and slide (3,)
    (unit, along the wall) place `knots` (`WALL_KNOTS`); rotation: the tool's orientation (3, 3)
    held along the task (`pose`), None for a task without orientation. ParameterError for a
    normal or slide direction that is zero, or a slide that leaves the wall's plane.
    """

    robot: str
    urdf: str
    base_frame: str
    tool_frame: str
    ready: tuple[float, ...]
    space: str
    wall_point: tuple[float, float, float]
    normal: tuple[float, float, float]
    slide: tuple[float, float, float]
    rotation: Mat | None = None
    locked_joints: Mapping[str, float] = field(default_factory=dict)
    knots: WallKnots = WALL_KNOTS

    def __post_init__(self) -> None:
        n, u = _unit(self.normal, "normal"), _unit(self.slide, "slide")
        if abs(float(n @ u)) > 1e-12:
            raise ParameterError(
                f"{self.robot}: the slide {self.slide} must lie in the wall's plane (normal {self.normal})"
            )
        if self.rotation is not None:
            object.__setattr__(self, "rotation", _read_only(self.rotation))
        object.__setattr__(self, "locked_joints", MappingProxyType(dict(self.locked_joints)))
        TaskSpace(self.space)

    def arm(self, urdf_dir: str | os.PathLike[str]) -> UrdfArm:
        """The arm of the task from `urdf_dir`/`urdf` (the repository's urdf/, or
        share/imcic_ros/urdf of an install)."""
        return UrdfArm(os.path.join(urdf_dir, self.urdf), base_frame=self.base_frame, tool_frame=self.tool_frame,
                       locked_joints=self.locked_joints)

    def point(self, along: Vec, off: Vec) -> Mat:
        """The base-frame points (k, 3), m, of wall coordinates `along` (k,) and `off` (k,), m."""
        c, n, u = np.array(self.wall_point), _unit(self.normal, "normal"), _unit(self.slide, "slide")
        return c + np.outer(along, u) + np.outer(off, n)

    def knot_points(self) -> Mat:
        """The knots' points (k, 3), m, in the base frame."""
        return self.point(np.array(self.knots.along), np.array(self.knots.off))

    def trajectory(self) -> MinimumJerkTrajectory:
        """The task as a minimum-jerk trajectory of the wall coordinates (along, off), m."""
        return MinimumJerkTrajectory(self.knots.times, self.knots.along, self.knots.off)

    def path(self, samples: int = 400) -> Mat:
        """x_d (samples, 3), m, at `samples` instants evenly from the first knot to the last, as
        `controller.task_path` samples the 2-D task."""
        times = self.knots.times
        wall = self.trajectory().sample(np.linspace(times[0], times[-1], samples))[0]  # (samples, 2)
        return self.point(wall[:, 0], wall[:, 1])

    def targets(self, samples: int = 400) -> list[Pose]:
        """The `path` as poses, with `rotation` (the identity for a task without orientation)."""
        rotation = np.eye(3) if self.rotation is None else self.rotation
        return [Pose(p, rotation) for p in self.path(samples)]


#: The 2-D task where docs/scenario.md puts it: the wall y = 0.45 m of the planar arm
#: (urdf/imcic_arm.urdf), the slide from x = 0.30 to −0.10 m; ready at the q2 > 0 branch.
PLANAR = RobotTask(
    robot="planar",
    urdf="imcic_arm.urdf",
    base_frame="base_link",
    tool_frame="tool_link",
    ready=(0.0, 1.5),
    space="planar",
    wall_point=(0.30, 0.45, 0.0),
    normal=(0.0, -1.0, 0.0),
    slide=(-1.0, 0.0, 0.0),
)

#: The Panda pressing a table 0.20 m above its base's plane, 0.60 m in front of it, sliding
#: from y = 0.20 to −0.20 m; the flange points down at −45° about z, the orientation of the
#: ready posture (panda_hand's fingers then open along the base's y axis).
PANDA = RobotTask(
    robot="panda",
    urdf="panda.urdf",
    base_frame="panda_link0",
    tool_frame="panda_link8",
    locked_joints={"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02},
    ready=(0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4),
    space="pose",
    wall_point=(0.60, 0.20, 0.20),
    normal=(0.0, 0.0, 1.0),
    slide=(0.0, -1.0, 0.0),
    rotation=pointing_down(-math.pi / 4),
)

#: The UR5 pressing a table 0.10 m above its base's plane, 0.60 m in front of it (base_link's
#: +x, where its ready posture holds the tool), sliding from y = 0.20 to −0.20 m; tool0 points
#: down with its x axis along the base's −y, as in the ready posture.
UR5 = RobotTask(
    robot="ur5",
    urdf="ur5.urdf",
    base_frame="base_link",
    tool_frame="tool0",
    ready=(0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0),
    space="pose",
    wall_point=(0.60, 0.20, 0.10),
    normal=(0.0, 0.0, 1.0),
    slide=(0.0, -1.0, 0.0),
    rotation=pointing_down(-math.pi / 2),
)

#: The tasks by robot name.
ROBOT_TASKS: Mapping[str, RobotTask] = MappingProxyType({t.robot: t for t in (PLANAR, PANDA, UR5)})


def robot_task(name: str) -> RobotTask:
    """The task of the robot `name`; ParameterError lists the known robots for another."""
    try:
        return ROBOT_TASKS[name]
    except KeyError:
        raise ParameterError(f"no task for the robot {name!r}; known robots: {', '.join(ROBOT_TASKS)}") from None


def default_urdf_dir() -> Path:
    """Where the robots' URDFs are: share/imcic_ros/urdf under the first ament prefix that has
    it (AMENT_PREFIX_PATH, then this Python's prefix: a colcon install, a venv), else the
    urdf/ of the source tree this package runs from. ParameterError if none has them."""
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p] + [sys.prefix]
    candidates = [Path(p) / "share" / "imcic_ros" / "urdf" for p in prefixes]
    candidates.append(Path(__file__).resolve().parents[3] / "urdf")
    for path in candidates:
        if (path / PANDA.urdf).is_file():
            return path
    raise ParameterError(f"no urdf/ with the robots' files in {', '.join(map(str, candidates))}: install the package")


def task_joints(task: RobotTask, arm: UrdfArm, samples: int = 400, margin: float = JOINT_MARGIN) -> Mat:
    """q (samples, n), rad, along the task's `path`: the first point solved from `ready`, every
    other warm-started from the last, in `task.space`, each at least `margin` (rad) inside the
    URDF's joint limits (a redundant arm pulled toward `ready`). Raises inverse_kinematics' WorkspaceError
    naming the first point that cannot be reached so."""
    space = TaskSpace(task.space)
    targets = task.targets(samples)
    q0 = solve_ik(arm, targets[0], task.ready, task=space, posture=task.ready, margin=margin).q
    return solve_ik_path(arm, targets, q0, task=space, posture=task.ready, margin=margin)


def position_inertia_range(task: RobotTask, arm: UrdfArm, joints: Mat) -> tuple[float, float]:
    """(smallest, largest) eigenvalue of the position task's operational inertia
    Λ = (J_p M⁻¹ J_pᵀ)⁻¹ over `joints` (k, n), kg: the tool's position, rows 0:3 (0:2 for a
    `planar` task)."""
    rows = slice(0, min(TaskSpace(task.space).dimension, 3))
    eig = np.array([np.linalg.eigvalsh(arm.operational_inertia(q, rows)) for q in joints])  # (k, m)
    return float(eig[:, 0].min()), float(eig[:, -1].max())
