"""Benchmark: the ROS 2 nodes (issue 3).

- lockstep: steps per second of sim_node + controller_node on the whole 20 s scenario, beside
  the bare rclpy round-trip rate of two minimal processes measured in the same run
  (bench/rclpy_floor.py: the standard executor, and EventsExecutor on both sides); and the
  final state of the ROS run against the in-process runner (the nodes add transport only).
- realtime at 1 kHz: share of steps with a fresh command, period jitter p50 / p99.
Targets: lockstep >= 70 % of the floor and >= 1000 steps/s; realtime fresh share >= 99 %.
Prints figures; asserts nothing.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from bench.floor import measure_floor
from imcic_ros.core.controller import ImpedanceController
from imcic_ros.core.sim_time import from_stamp, to_stamp
from imcic_ros.experiment import reserved_domain
from imcic_ros.experiment.processes import start, stop
from sim_node.world import world_from_parameters

BIN = Path(sys.prefix) / "bin"


def run_nodes(domain: int, sim_args: list[str], duration: float) -> dict[str, Any]:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    with tempfile.TemporaryDirectory() as tmp:
        stats = Path(tmp) / "stats.json"
        ctl = start("controller", [str(BIN / "controller_node")], env, Path(tmp))
        try:
            args = [
                str(BIN / "sim_node"),
                "--ros-args",
                "-p",
                f"duration:={duration}",
                "-p",
                f"stats_file:={stats}",
                *sim_args,
            ]
            subprocess.run(
                args,
                env=env,
                check=True,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                timeout=30 + 5 * duration,
            )
        finally:
            stop([ctl])
        return dict(json.loads(stats.read_text()))


def main() -> None:
    with reserved_domain(None) as domain:
        floor_std = measure_floor(3000, domain, variant="spin_once", controller="spin")
        floor_ev = measure_floor(3000, domain, variant="events_spin_once", controller="events")
        began = time.perf_counter()
        lock = run_nodes(domain, [], 20.0)
        wall = time.perf_counter() - began
        rt = run_nodes(domain, ["-p", "mode:=realtime"], 10.0)
    q, dq = _final_in_process()
    same = lock["final_q"] == q and lock["final_dq"] == dq
    rate = lock["steps_per_s"]
    print("## lockstep, 20 s scenario (imc_tde)")
    print("| what | steps or round trips / s | share of it |")
    print("| --- | --- | --- |")
    print(f"| sim_node + controller_node, lockstep | {rate:.0f} | |")
    print(
        f"| floor: two minimal rclpy processes, SingleThreadedExecutor | {floor_std['round_trips_per_s']:.0f} | "
        f"{rate / floor_std['round_trips_per_s']:.0%} |"
    )
    print(
        f"| floor: two minimal rclpy processes, EventsExecutor | {floor_ev['round_trips_per_s']:.0f} | "
        f"{rate / floor_ev['round_trips_per_s']:.0%} |"
    )
    print(
        f"\nreal-time factor {rate / 1000:.2f}; whole run {wall:.1f} s wall with start-up; "
        f"final state equal to the in-process runner's, bit for bit: {same}"
    )
    print("\n## realtime, 1 kHz, 10 s")
    print(
        f"fresh-command share {rt['fresh_share']:.1%} ({rt['late_steps']} late of {rt['controlled_steps']}); "
        f"period p50 {rt['period_p50_us']:.0f} µs, p99 {rt['period_p99_us']:.0f} µs; "
        f"state-to-command latency p50 {rt['command_latency_p50_us']:.0f} µs, "
        f"p99 {rt['command_latency_p99_us']:.0f} µs; "
        f"overruns {rt['overruns']}; zero-torque steps {rt['zero_torque_steps']}"
    )
    print(
        f"lockstep state-to-command round trip p50 {lock['command_latency_p50_us']:.0f} µs, "
        f"p99 {lock['command_latency_p99_us']:.0f} µs"
    )


def _final_in_process() -> tuple[list[float], list[float]]:
    """q, q̇ after the last of the 20000 steps (the sim stops after stepping to t = 20 s)."""
    ctl, world = ImpedanceController(), world_from_parameters({})
    for _ in range(20000):
        m = world.measurement()
        world.step(ctl.step(ctl.measure(from_stamp(*to_stamp(m.t)), m.q, m.dq, m.f_ext)).tau)
    return world.plant.q.tolist(), world.plant.dq.tolist()


if __name__ == "__main__":
    main()
