"""Benchmark: the cost of one control period of `UrdfPlant` (imcic_ros/sim/urdf/plant.py) on
the Panda and on the planar arm, beside the closed-form planar plant (imcic_ros.sim.plant, numba) in the same run.

Each case steps a plant `--steps` periods with a constant torque, `--repeats` times, and prints
µs per step, min and median over the repeats. Cases: the closed-form planar plant in free space
and pressed on its wall; `UrdfPlant` on the planar arm's URDF, the same two; the Panda
(fingers locked, tool panda_link8) in free motion with the URDF's friction, pressed with 20 N
on a plane (wall damping 300 N·s/m) and held at rest by stiction (c = 1 N·m per joint, gravity
commanded: every joint stuck, the mode search each step). Prints figures; asserts nothing.

    python -m bench.bench_urdf_plant [--steps 300] [--repeats 7]
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from imcic_ros.core.arm import ArmModel
from imcic_ros.core.robot import UrdfArm, planar_arm_urdf
from imcic_ros.sim.plant import Plant, PlantParams
from imcic_ros.sim.urdf import JointFriction, UrdfPlant, WallPlane

ROOT = Path(__file__).resolve().parents[1]
Q0_PANDA = np.array([0.0, -0.5, 0.0, -2.0, 0.0, 1.6, 0.8])


def per_step(make: Callable[[], Callable[[], object]], steps: int, repeats: int) -> tuple[float, float]:
    """(min, median) µs per call of the stepper `make()` returns, each repeat from a fresh one."""
    times = []
    for _ in range(repeats):
        step = make()
        step()  # the first step pays the first calls
        t0 = time.perf_counter()
        for _ in range(steps):
            step()
        times.append((time.perf_counter() - t0) / steps * 1e6)
    return min(times), statistics.median(times)


def cases() -> dict[str, Callable[[], Callable[[], object]]]:
    arm = ArmModel()
    params = PlantParams(arm=arm)
    q_free = arm.inverse_kinematics(np.array([0.3, 0.25]))
    q_wall = arm.inverse_kinematics(np.array([0.3, 0.4502]))
    push = arm.jacobian(q_wall).T @ np.array([0.0, 30.0])
    planar = UrdfArm(planar_arm_urdf(arm), base_frame="base_link", tool_frame="tool_link")
    fr = params.friction
    planar_friction = JointFriction(fr.coulomb, fr.viscous, fr.smoothing_velocity, fr.model)
    planar_wall = WallPlane(point=(0.0, params.wall.y, 0.0), normal=(0.0, -1.0, 0.0))

    def closed(q0: np.ndarray, tau: np.ndarray) -> Callable[[], Callable[[], object]]:
        return lambda: (lambda plant: lambda: plant.step(tau))(Plant(params, q0))

    def urdf(plant_of: Callable[[], UrdfPlant], tau: np.ndarray) -> Callable[[], Callable[[], object]]:
        return lambda: (lambda plant: lambda: plant.step(tau))(plant_of())

    panda = UrdfArm(ROOT / "urdf" / "panda.urdf", base_frame="panda_link0", tool_frame="panda_link8",
                    locked_joints={"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0})
    g0 = panda.gravity_torque(Q0_PANDA)
    p0 = panda.forward_kinematics(Q0_PANDA)[0]
    table = WallPlane(point=tuple(p0), normal=(0.0, 0.0, 1.0), damping=300.0)  # type: ignore[arg-type]
    panda_push = g0 + panda.jacobian(Q0_PANDA)[:3].T @ np.array([0.0, 0.0, -20.0])
    stiction = JointFriction.of(panda, coulomb=[1.0] * 7)
    return {
        "planar, closed form (imcic_ros.sim), free": closed(q_free, np.array([1.0, 1.0])),
        "planar, closed form (imcic_ros.sim), on the wall": closed(q_wall, push),
        "planar, UrdfPlant, free": urdf(lambda: UrdfPlant(planar, wall=planar_wall, friction=planar_friction,
                                                          q0=q_free), np.array([1.0, 1.0])),
        "planar, UrdfPlant, on the wall": urdf(lambda: UrdfPlant(planar, wall=planar_wall,
                                                                 friction=planar_friction, q0=q_wall), push),
        "Panda, UrdfPlant, free": urdf(lambda: UrdfPlant(panda, q0=Q0_PANDA), g0 + 0.5),
        "Panda, UrdfPlant, pressed on a plane": urdf(lambda: UrdfPlant(panda, wall=table, q0=Q0_PANDA), panda_push),
        "Panda, UrdfPlant, held by stiction": urdf(lambda: UrdfPlant(panda, friction=stiction, q0=Q0_PANDA),
                                                   g0 + 0.5),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    print(f"µs per step (1 ms period), min / median of {args.repeats} × {args.steps} steps")
    for name, make in cases().items():
        lo, med = per_step(make, args.steps, args.repeats)
        print(f"  {name:48s} {lo:9.1f} {med:9.1f}")


if __name__ == "__main__":
    main()
