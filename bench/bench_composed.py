"""Benchmark: the three nodes of a recorded lockstep run composed in one process.

An experiment, not a feature of the package: SimNode, ControllerNode and RecorderNode on one
EventsExecutor in one process, as a component container would hold them, talking over the same
topics through Fast DDS's delivery inside the process (no shared memory, no wake-ups of other
processes). `--parallel N` starts N such processes at once, each on a domain of its own, to see
whether they share the machine's cores without slowing each other. Per process: the recorded
steps/s (the simulator's stats), its CPU per step and the counts in its bag. Prints figures;
asserts nothing.

    python -m bench.bench_composed [--duration 20] [--parallel 1]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from imcic_ros.experiment import reserved_domain

#: Every topic the bag gets once a step, from the simulator and from the controller.
PER_STEP_TOPICS = (
    "/joint_states",
    "/ft_sensor/wrench",
    "/clock",
    "/imcic/ground_truth",
    "/effort_controller/commands",
    "/imcic/reference",
    "/imcic/impedance_error",
)


def compose(out: Path, duration: float) -> dict[str, object]:
    """One lockstep run of `duration` s with all three nodes in this process; its figures."""
    import rclpy
    from rclpy.parameter import Parameter

    from imcic_ros.nodes.controller_node import ControllerNode
    from imcic_ros.nodes.dds import use_dds_profile
    from imcic_ros.nodes.executor import make_executor
    from imcic_ros.nodes.recorder_node import RecorderNode
    from sim_node.node import SimNode

    use_dds_profile()
    rclpy.init()
    on_sim_time = Parameter("use_sim_time", value=True)
    stats_file = out / "sim_stats.json"
    controller = ControllerNode(parameter_overrides=[on_sim_time])
    recorder = RecorderNode(parameter_overrides=[on_sim_time, Parameter("output", value=str(out / "bag"))])
    sim = SimNode(
        parameter_overrides=[
            Parameter("duration", value=duration),
            Parameter("wait_for_subscribers", value=2),
            Parameter("command_timeout", value=10.0),
            Parameter("stats_file", value=str(stats_file)),
        ]
    )
    executor = make_executor(sim.context)
    executor.add_node(controller)
    executor.add_node(recorder)
    before, t0 = resource.getrusage(resource.RUSAGE_SELF), time.monotonic()
    sim.run(executor)  # its loop spins the controller's and the recorder's callbacks too
    wall, after = time.monotonic() - t0, resource.getrusage(resource.RUSAGE_SELF)
    # The controller's answers to the last state; the recorder takes them in when it closes.
    end = time.monotonic() + 0.5
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.01)
    recorder.close()
    stats = json.loads(stats_file.read_text())
    cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    import yaml

    info = yaml.safe_load((out / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}
    # Every topic of the step, all 20,001 states and answers: nothing lost inside the process.
    return {
        "steps_per_s": round(stats["steps_per_s"]),
        "wall_s": round(wall, 2),
        "cpu_per_step_us": round(cpu / stats["steps"] * 1e6),
        "final_q": stats["final_q"],
        "in_the_bag": min(int(counts[t]) for t in PER_STEP_TOPICS),
    }


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0, help="sim time of the run, s")
    ap.add_argument("--parallel", type=int, default=1, help="composed processes at once, each its own run")
    ap.add_argument("--one", metavar="DIR", help=argparse.SUPPRESS)  # a child: one run into DIR
    args = ap.parse_args(argv)
    if args.one:
        print(json.dumps(compose(Path(args.one), args.duration)))
        return
    with tempfile.TemporaryDirectory(prefix="bench-composed-") as tmp, reserved_domain(None) as first:
        domains = [first]
        with contextlib.ExitStack() as stack:
            for _ in range(args.parallel - 1):
                domains.append(stack.enter_context(reserved_domain(None)))
            children = []
            for i, domain in enumerate(domains):
                env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
                out = Path(tmp) / f"run{i}"
                out.mkdir()
                cmd = [sys.executable, "-m", "bench.bench_composed", f"--duration={args.duration}", f"--one={out}"]
                children.append(subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL))
            results = []
            for child in children:
                stdout, _ = child.communicate(timeout=60 + 10 * args.duration)
                results.append(json.loads(stdout.decode().strip().splitlines()[-1]))
    print(f"## {args.parallel} composed process(es) at once, {args.duration:g} s of sim time each")
    print("| process | recorded steps/s | wall s | µs of CPU a step | fewest messages of a per-step topic in the bag |")
    print("| --- | --- | --- | --- | --- |")
    for i, r in enumerate(results):
        print(f"| {i + 1} | {r['steps_per_s']:,} | {r['wall_s']} | {r['cpu_per_step_us']} | {r['in_the_bag']:,} |")
    print(f"\nall together: {sum(int(r['steps_per_s']) for r in results):,} steps/s")
    if args.duration == 20.0:
        from bench.bench_ros import final_in_process

        q, _ = final_in_process()
        same = all(r["final_q"] == q for r in results)
        print(f"final state equal to the in-process runner's, to the bit: {'yes' if same else 'NO'}")


if __name__ == "__main__":
    main()
