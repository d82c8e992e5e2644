"""Benchmark: `imcic paper --robot`'s runs in process (imcic_ros/sim/urdf/task_run.py `run_task`),
their speed against real time and against a floor measured beside them, and where a step's
time goes.

Speed: every case of ROBOT_RUNS with the robot's ROBOT_GAINS (imcic_ros/paper/robots.py, as
`imcic paper --robot` runs them) on the Panda and the UR5, `--repeats` times (after a 50 ms run
that loads numba's kernels), each run beside a floor of the same number of steps: the bare
plant loop, one RK4 step of pinocchio's ABA per period on the same arm
(`UrdfArm.forward_dynamics`, no wall, friction, events or controller), which no plant of that
arm can beat in Python. Prints the wall time of a run, × real time (simulated over wall time),
and the run's time over the floor's, min / median / max over the repeats.

Breakdown (`--breakdown`): one run of a case with the top-level calls of its loop timed,
µs per step: the plant's step, the plant's state (the ideal sensors: the tool's pose, twist and
F_e), the controller's kinematics (`UrdfArm.tool_state`), the law's update, the task-space
terms of the null-space posture (M or M⁻¹, Λ, the projection; M within the plant's step counts
as the plant's), the reference, and the rest (set-up and the loop's bookkeeping: the law's
state tuples, the samples). The timers add about 0.3 µs a call. Prints figures; asserts nothing.

    python -m bench.bench_task_run [--repeats 5] [--robots panda ur5] [--breakdown [--law pb_ic]]
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import os
import statistics
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np

from imcic_ros.core.laws import law_class
from imcic_ros.core.robot.arm_controller import ArmController
from imcic_ros.core.robot.arm_settings import KnotTrajectory
from imcic_ros.core.robot.tasks import RobotTask, default_urdf_dir, robot_task, task_joints
from imcic_ros.core.robot.urdf_arm import UrdfArm
from imcic_ros.core.task_space import NullspacePosture, TaskSpace
from imcic_ros.paper.robots import ROBOT_GAINS, ROBOT_RUNS
from imcic_ros.sim.urdf import UrdfPlant
from imcic_ros.sim.urdf.task_run import TaskRunSettings, run_task


def floor_seconds(task: RobotTask, steps: int, period: float = 0.001) -> float:
    """Wall time, s, of `steps` periods of the bare plant loop: RK4 on ABA, the torque held."""
    arm = UrdfArm(os.path.join(default_urdf_dir(), task.urdf), base_frame=task.base_frame,
                  tool_frame=task.tool_frame, locked_joints=task.locked_joints, gravity=(0.0, 0.0, 0.0))
    q, w = np.array(task_joints(task, arm)[0]), np.zeros(arm.dof)
    tau, h, hh = np.full(arm.dof, 0.01), period, 0.5 * period
    acc = arm.forward_dynamics
    t0 = time.perf_counter()
    for _ in range(steps):
        k1 = acc(q, w, tau)
        v2 = w + hh * k1
        k2 = acc(q + hh * w, v2, tau)
        v3 = w + hh * k2
        k3 = acc(q + hh * v2, v3, tau)
        v4 = w + h * k3
        k4 = acc(q + h * v3, v4, tau)
        q = q + h / 6.0 * (w + 2.0 * v2 + 2.0 * v3 + v4)
        w = w + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return time.perf_counter() - t0


def speed(robots: list[str], repeats: int) -> None:
    print("| robot | run | wall s min / median / max | × real time min / median / max "
          "| run / floor min / median / max |")
    print("| --- | --- | --- | --- | --- |")
    for robot in robots:
        task = robot_task(robot)
        duration = task.knots.times[-1]
        # The first run of a process also loads numba's compiled kernels (about a second): not timed.
        run_task(task, default_urdf_dir(), dataclasses.replace(ROBOT_RUNS[-1][1], duration=0.05))
        for label, case in ROBOT_RUNS:
            settings = dataclasses.replace(case, **ROBOT_GAINS.get(robot, {}))  # as `imcic paper --robot`
            walls, ratios = [], []
            for _ in range(repeats):
                t0 = time.perf_counter()
                run_task(task, default_urdf_dir(), settings)
                walls.append(time.perf_counter() - t0)
                ratios.append(walls[-1] / floor_seconds(task, round(duration / settings.period)))
            rt = sorted(duration / w for w in walls)
            w_, r_ = sorted(walls), sorted(ratios)
            print(f"| {robot} | {label} | {w_[0]:.2f} / {statistics.median(w_):.2f} / {w_[-1]:.2f} "
                  f"| {rt[0]:.1f} / {statistics.median(rt):.1f} / {rt[-1]:.1f} "
                  f"| {r_[0]:.2f} / {statistics.median(r_):.2f} / {r_[-1]:.2f} |", flush=True)


class _Timers:
    """Exclusive wall time of the outermost timed call, per name."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}
        self.depth = 0

    def wrap(self, name: str, f: Callable[..., Any]) -> Callable[..., Any]:
        @functools.wraps(f)
        def timed(*args: Any, **kwargs: Any) -> Any:
            if self.depth:
                return f(*args, **kwargs)
            self.depth += 1
            t0 = time.perf_counter()
            try:
                return f(*args, **kwargs)
            finally:
                self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - t0
                self.depth -= 1

        return timed


@contextmanager
def _timed(timers: _Timers, law_name: str = "imc_tde") -> Iterator[None]:
    law = next(c for c in law_class(law_name).__mro__ if "update" in c.__dict__)  # the class defining it
    patches: list[tuple[Any, str, str]] = [
        (UrdfPlant, "step", "plant: step (RK4, friction, wall, events)"),
        (UrdfPlant, "state", "sensors: the plant's state (tool p, v, F_e)"),
        (UrdfArm, "tool_state", "controller's kinematics (tool_state)"),
        (law, "update", f"law: {law_name} update"),
        (UrdfArm, "mass_matrix_inverse", "task space: M⁻¹"),
        (UrdfArm, "mass_matrix", "task space: M"),
        (TaskSpace, "operational_space_from_inverse", "task space: Λ, J̄"),
        (TaskSpace, "operational_space", "task space: Λ, J̄"),
        (NullspacePosture, "torque", "task space: posture torque"),
        (KnotTrajectory, "__call__", "reference"),
        (ArmController, "measure", "controller: measure (kinematics, ArmState)"),
    ]
    patches = [p for p in patches if p[1] in p[0].__dict__]  # an older tree lacks some
    saved = [(owner, attr, owner.__dict__[attr]) for owner, attr, _ in patches]
    try:
        for owner, attr, name in patches:
            setattr(owner, attr, timers.wrap(name, owner.__dict__[attr]))
        yield
    finally:
        for owner, attr, f in saved:
            setattr(owner, attr, f)


def breakdown(robot: str, label: str, settings: TaskRunSettings) -> None:
    task = robot_task(robot)
    timers = _Timers()
    with _timed(timers, settings.law):
        t0 = time.perf_counter()
        run = run_task(task, default_urdf_dir(), settings)
        total = time.perf_counter() - t0
    steps = len(run.t)
    print(f"\n{robot}, {label}, {settings.law}: {total:.2f} s, {1e6 * total / steps:.1f} µs per step")
    for name, s in sorted(timers.seconds.items(), key=lambda kv: -kv[1]):
        print(f"  {name:48s} {1e6 * s / steps:8.1f} µs")
    print(f"  {'the rest (set-up, bookkeeping)':48s} {1e6 * (total - sum(timers.seconds.values())) / steps:8.1f} µs")


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--robots", nargs="+", default=["panda", "ur5"])
    parser.add_argument("--breakdown", action="store_true", help="where a step's time goes, per case")
    parser.add_argument("--law", default="imc_tde", help="--breakdown: the law (default imc_tde; the realtime runs' "
                        "is pb_ic, bench/realtime_robot.py)")
    args = parser.parse_args()
    if args.breakdown:
        for robot in args.robots:
            for label, case in ROBOT_RUNS:
                breakdown(robot, label, dataclasses.replace(case, law=args.law, **ROBOT_GAINS.get(robot, {})))
        return
    speed(args.robots, args.repeats)


if __name__ == "__main__":
    main()
