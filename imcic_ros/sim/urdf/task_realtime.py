"""A robot's task through the nodes: the parameters of both nodes, in lockstep (`nodes_values`:
the in-process run's, step for step; what `imcic run --robot` starts) and at 1 kHz on the wall
clock (`realtime_values`, sim_node `mode: realtime`).

The in-process run's controller (`task_run.controller_values`) has no torque limit (1e4 N·m)
and no guard, so that a diverging law is studied to its end. Beside a realtime simulator that
set-up commands what no arm takes: the law as published diverges under the period of delay
that realtime brings (docs/realtime.md), and at ±1e4 N·m on a Panda's wrist (~0.01 kg·m²) the
plant's one RK4 step per period leaves the finite numbers within a few steps (UrdfPlant.step
then refuses it). A realtime run is set up as an arm beside its driver instead:

- PB-IC at the gains tuned for one period of delay, the planar arm's realtime law
  (kp = 4900 1/s², kv = 98 1/s: ωn = 70 rad/s, ζ = 0.7, on every task axis);
- each joint's torque held to the URDF's `<limit effort>` (the Panda: 87 N·m on joints 1-4,
  12 N·m on 5-7), the rate limit and the guard (`safety.*`) at the controller's defaults;
- the simulator with the task's wall, payload and chain, on the wall clock's schedule.
"""

from __future__ import annotations

import os
from dataclasses import replace
from typing import Any

from imcic_ros.core.parameters import CONTROLLER_NODE, defaults
from imcic_ros.core.robot.tasks import RobotTask
from imcic_ros.sim.urdf.task_run import TaskRunSettings, set_up_task

__all__ = ["REALTIME_GAINS", "nodes_values", "realtime_values"]

#: The law of a realtime run and its gains (one value: every task axis).
REALTIME_GAINS: dict[str, Any] = {"law": "pb_ic", "pb_ic.kp": [4900.0], "pb_ic.kv": [98.0]}
#: The controller's safety settings taken at their defaults in a realtime run.
_GUARD = ("effort_rate_limit", "safety.max_tracking_error", "safety.max_saturated_time", "safety.max_speed")


def nodes_values(
    task: RobotTask, urdf_dir: str | os.PathLike[str], settings: TaskRunSettings
) -> tuple[dict[str, Any], dict[str, Any]]:
    """(the controller node's, the simulator node's) parameters of `task` with `settings` in
    lockstep: the in-process run's controller (`task_run.set_up_task`), the simulator with the
    task's chain, wall, payload and gravity, at rest where the in-process run starts (the first
    knot's inverse kinematics); the run lasts the settings'
    duration (None: the task's, to its last knot, as `task_run.run_task`)."""
    setup = set_up_task(task, urdf_dir, settings)
    chain = ("robot_description_file", "base_frame", "tool_frame", "locked_joints", "task.space")
    duration = settings.duration if settings.duration is not None else float(task.knots.times[-1])
    sim = {
        **{name: setup.values[name] for name in chain},
        "payload_mass": settings.payload_mass,
        "wall.point": [float(v) for v in task.wall_point],
        "wall.normal": [float(v) for v in task.normal],
        "arm.gravity": [float(v) for v in settings.gravity],
        "initial_positions": [float(v) for v in setup.plant.q],  # the in-process run's start
        "duration": duration,
    }
    return dict(setup.values), sim


def realtime_values(
    task: RobotTask, urdf_dir: str | os.PathLike[str], settings: TaskRunSettings
) -> tuple[dict[str, Any], dict[str, Any]]:
    """(the controller node's, the simulator node's) parameters of `task` run in realtime with
    `settings` (its payload, M̄x fraction and posture; the law is REALTIME_GAINS's, see the
    module); the run lasts the simulator's `duration` (default 20 s) unless the caller sets it."""
    setup = set_up_task(task, urdf_dir, replace(settings, law=str(REALTIME_GAINS["law"])))
    guard = defaults(CONTROLLER_NODE)
    controller = {
        **setup.values,
        **REALTIME_GAINS,
        **{name: guard[name] for name in _GUARD},
        "effort_limit": [float(v) for v in setup.plant.arm.limits.effort],
    }
    chain = ("robot_description_file", "base_frame", "tool_frame", "locked_joints", "task.space")
    sim = {
        **{name: setup.values[name] for name in chain},
        "payload_mass": settings.payload_mass,
        "wall.point": [float(v) for v in task.wall_point],
        "wall.normal": [float(v) for v in task.normal],
        "mode": "realtime",
    }
    return controller, sim
