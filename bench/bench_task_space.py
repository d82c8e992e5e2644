"""Benchmark: the per-step cost of the task-space maths (imcic_ros/core/task_space) on the Panda
(7 joints, fingers locked, tool panda_link8), per task kind, and of the model calls it sits on.

Each function is timed with timeit at one fixed random state: `--repeats` repeats of
`--number` calls; prints µs per call, min and median over the repeats. Asserts nothing.

    python -m bench.bench_task_space [--repeats 15] [--number 2000]
"""

from __future__ import annotations

import argparse
import statistics
import timeit
from collections.abc import Callable
from pathlib import Path

import numpy as np

from imcic_ros.core.arm import ArmModel
from imcic_ros.core.robot import UrdfArm
from imcic_ros.core.task_space import (
    NullspacePosture,
    PlanarArm,
    TaskSpace,
    compensated_torque,
    rotation_exp,
    rotation_log,
)

URDF = Path(__file__).resolve().parents[1] / "urdf" / "panda.urdf"


def per_call(f: Callable[[], object], repeats: int, number: int) -> tuple[float, float]:
    """(min, median) µs per call of `f`."""
    times = [t / number * 1e6 for t in timeit.repeat(f, number=number, repeat=repeats)]
    return min(times), statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--number", type=int, default=2000)
    args = parser.parse_args()
    arm = UrdfArm(URDF, base_frame="panda_link0", tool_frame="panda_link8",
                  locked_joints={"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0})
    rng = np.random.default_rng(0)
    q = rng.uniform(arm.limits.position_lower, arm.limits.position_upper)
    dq = rng.uniform(-1.0, 1.0, arm.dof)
    mass, state = arm.mass_matrix(q), arm.tool_state(q, dq)
    h = arm.nonlinear_torque(q, dq)
    posture = NullspacePosture(np.zeros(arm.dof), stiffness=20.0, damping=2.0)
    rows: list[tuple[str, Callable[[], object]]] = [
        ("UrdfArm.mass_matrix", lambda: arm.mass_matrix(q)),
        ("UrdfArm.tool_state", lambda: arm.tool_state(q, dq)),
        ("UrdfArm.nonlinear_torque", lambda: arm.nonlinear_torque(q, dq)),
        ("rotation_log", lambda: rotation_log(state.rotation)),
        ("rotation_exp", lambda: rotation_exp(np.array([0.1, -0.2, 0.3]))),
    ]
    for kind in ("planar", "position", "pose"):
        task = TaskSpace(kind)
        m = task.dimension
        space = task.operational_space(mass, state.jacobian)
        ref = task.displace(task.pose((state.position, state.rotation)), np.full(m, 0.01))
        u, f_ext, jdqd = np.zeros(m), np.zeros(m), task.select(state.jacobian_dot_qdot)
        rows += [
            (f"{kind}: error", lambda t=task, r=ref: t.error(t.pose((state.position, state.rotation)), r)),
            (f"{kind}: error_rate", lambda t=task, m=m: t.error_rate(state.velocity, np.zeros(m))),
            (f"{kind}: displace", lambda t=task, r=ref, m=m: t.displace(r, np.full(m, 1e-3))),
            (f"{kind}: operational_space", lambda t=task: t.operational_space(mass, state.jacobian)),
            (f"{kind}: operational_space_of", lambda t=task: t.operational_space_of(arm, q)),
            (f"{kind}: NullspacePosture.torque", lambda s=space: posture.torque(s, q, dq)),
            (f"{kind}: compensated_torque",
             lambda s=space, u=u, f=f_ext, j=jdqd: compensated_torque(s, u, j, h, f)),
            (f"{kind}: projector (N, not per step)", lambda s=space: s.projector()),
        ]
    planar = PlanarArm(ArmModel())
    q2 = np.array([0.3, 1.2])
    planar_task = TaskSpace("planar")
    near = np.array([0.3, 0.01])  # 0.01 rad from the stretched-out singularity: Λ capped
    rows += [
        ("PlanarArm, planar: operational_space_of", lambda: planar_task.operational_space_of(planar, q2)),
        ("PlanarArm, planar, capped: operational_space_of", lambda: planar_task.operational_space_of(planar, near)),
    ]
    width = max(len(name) for name, _ in rows)
    print(f"{'µs per call':<{width}}  {'min':>7}  {'median':>7}")
    for name, f in rows:
        lo, med = per_call(f, args.repeats, args.number)
        print(f"{name:<{width}}  {lo:7.2f}  {med:7.2f}", flush=True)


if __name__ == "__main__":
    main()
