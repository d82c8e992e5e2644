"""The bare rclpy floor of the realtime 1 kHz loop (bench_ros.py's realtime part): what two
minimal rclpy processes set up as the nodes achieve on this machine.

A "sim" process publishes a std_msgs/UInt64 (the step number) every 1 ms from a loop that
sleeps to each deadline, as sim_node's realtime loop does, and counts a step late when no
answer came in the period before it (sim_node's `late_steps`); its answers are taken by an
EventsExecutor spun in a thread of its own, as sim_node's. A "controller" process answers each
number with the same number on its EventsExecutor. Both under the nodes' realtime set-up
(`thread_priority`, `cpu_dma_latency`: imcic_ros.nodes.scheduling), reliable QoS of depth 1,
no time source, parameters, law, logging or second topic: one message each way, where the
nodes send wrench, joint state, clock and ground truth one way and command, reference and σ the
other, and run the law. What the nodes lose beyond this floor is theirs; what this floor loses
is rclpy's and the machine's.

The children are started by `measure_realtime_floor` with the project's process helpers, on a
locked ROS_DOMAIN_ID with localhost discovery, stopped by PID even on error.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from bench.bare_loop import bare_loop, scheduled, set_up
from bench.floor import DISCOVERY_TIMEOUT_S, RESULT_PREFIX, child_env, percentile, run_pair, watch_parent
from imcic_ros.experiment import reserved_domain

STATE_TOPIC = "floor_rt/state"
ANSWER_TOPIC = "floor_rt/answer"
PERIOD_S = 1e-3


def _set_up(priority: int, cpu_latency: int) -> None:
    why_not = set_up(priority, cpu_latency)
    if why_not:
        raise SystemExit(f"realtime_floor: {why_not}")


def _qos() -> Any:
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)


def run_controller(priority: int, cpu_latency: int) -> None:
    """Answer every number with itself until SIGINT/SIGTERM."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.experimental import EventsExecutor
    from std_msgs.msg import UInt64

    rclpy.init(domain_id=int(os.environ["ROS_DOMAIN_ID"]))
    node = rclpy.create_node("floor_rt_controller")
    pub = node.create_publisher(UInt64, ANSWER_TOPIC, _qos())
    node.create_subscription(UInt64, STATE_TOPIC, pub.publish, _qos())
    executor = EventsExecutor()
    executor.add_node(node)
    _set_up(priority, cpu_latency)  # after the middleware's threads exist, as in the nodes
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass


def run_sim(seconds: float, priority: int, cpu_latency: int) -> dict[str, Any]:
    """Discover the controller, then `seconds` of the 1 kHz loop; the figures."""
    import rclpy
    from rclpy.experimental import EventsExecutor
    from std_msgs.msg import UInt64

    rclpy.init(domain_id=int(os.environ["ROS_DOMAIN_ID"]))
    node = rclpy.create_node("floor_rt_sim")
    pub = node.create_publisher(UInt64, STATE_TOPIC, _qos())
    answered = [0]  # answers so far
    published_at: dict[int, int] = {}
    latencies: list[int] = []

    def on_answer(msg: UInt64) -> None:
        now = time.perf_counter_ns()
        answered[0] += 1
        sent = published_at.pop(msg.data, None)
        if sent is not None:
            latencies.append(now - sent)

    node.create_subscription(UInt64, ANSWER_TOPIC, on_answer, _qos())
    executor = EventsExecutor()
    executor.add_node(node)
    stop = threading.Event()

    def spin() -> None:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.1)

    spinner = threading.Thread(target=spin, daemon=True)
    spinner.start()
    _set_up(priority, cpu_latency)
    msg = UInt64()
    try:
        deadline = time.monotonic() + DISCOVERY_TIMEOUT_S
        while answered[0] == 0:  # discovery: until one answer came back
            if time.monotonic() > deadline:
                raise SystemExit("realtime_floor: no answer from the controller (discovery)")
            msg.data = 0
            pub.publish(msg)
            time.sleep(0.05)
        steps = late = overruns = 0
        seen = answered[0]
        seq = 1
        clock = time.perf_counter
        next_tick = clock()
        end = next_tick + seconds
        while next_tick < end:
            msg.data = seq
            published_at[seq] = time.perf_counter_ns()
            pub.publish(msg)
            seq += 1
            next_tick += PERIOD_S
            remaining = next_tick - clock()
            if remaining > 0.0:
                time.sleep(remaining)
            elif remaining < -PERIOD_S:
                overruns += 1
                next_tick = clock()
            count = answered[0]
            steps, late, seen = steps + 1, late + (count == seen), count
    finally:
        stop.set()
        spinner.join(timeout=2.0)
        executor.shutdown(timeout_sec=2.0)
        node.destroy_node()
        rclpy.try_shutdown()
    lat = sorted(latencies)
    return {
        "steps": steps,
        "late_steps": late,
        "late_share": late / max(steps, 1),
        "overruns": overruns,
        "p50_us": percentile(lat, 50) / 1e3 if lat else float("nan"),
        "p99_us": percentile(lat, 99) / 1e3 if lat else float("nan"),
        "mean_us": statistics.fmean(lat) / 1e3 if lat else float("nan"),
    }


def measure_realtime_floor(
    seconds: float, priority: int, cpu_latency: int, domain_id: int | None = None
) -> dict[str, Any]:
    """One run of the pair (module docstring): steps, late_steps, late_share, overruns and the
    answer latency p50_us/p99_us/mean_us. Raises RuntimeError with the children's output if
    the sim fails."""
    with tempfile.TemporaryDirectory(prefix="rt-floor-") as tmp, reserved_domain(domain_id) as domain:
        env = child_env(domain, Path(tmp))
        child = [sys.executable, "-m", "bench.realtime_floor", "--parent-pid", str(os.getpid()),
                 "--priority", str(priority), "--cpu-latency", str(cpu_latency)]
        return run_pair(
            [*child, "--role", "controller"], [*child, "--role", "sim", "--seconds", str(seconds)],
            env, Path(tmp), DISCOVERY_TIMEOUT_S + 30.0 + 2 * seconds, "realtime floor sim",
        )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--role", choices=("bench", "controller", "sim"), default="bench")
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--priority", type=int, default=50)
    parser.add_argument("--cpu-latency", type=int, default=0)
    parser.add_argument(
        "--runs", type=int, default=0,
        help="0: one run, its figures as JSON; N: N runs, each after a bare loop set up the same way, as a table",
    )
    parser.add_argument("--parent-pid", type=int, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.role != "bench" and args.parent_pid is not None:
        watch_parent(args.parent_pid)
    if args.role == "controller":
        run_controller(args.priority, args.cpu_latency)
    elif args.role == "sim":
        print(RESULT_PREFIX + json.dumps(run_sim(args.seconds, args.priority, args.cpu_latency)), flush=True)
    elif args.runs:
        against_bare_loop(args.runs, args.seconds, args.priority, args.cpu_latency)
    else:
        print(json.dumps(measure_realtime_floor(args.seconds, args.priority, args.cpu_latency)))


def against_bare_loop(runs: int, seconds: float, priority: int, cpu_latency: int) -> None:
    """`runs` runs, each a bare Python loop set up as the pair (bare_loop under scheduled) and
    then the pair, `seconds` each: is the pair itself within the realtime target (late share at
    most twice the loop's periods over 1.2 ms) in every run? A table, then min / median / max
    and the count."""
    print("| run | bare loop: periods > 1.2 ms (worst) | rclpy pair: late steps | p50 / p99 µs | within 2× |")
    print("| --- | --- | --- | --- | --- |")
    loops, pairs, within = [], [], 0
    for i in range(1, runs + 1):
        with scheduled(priority, cpu_latency) as why_not:
            if why_not:
                raise SystemExit(f"realtime_floor: {why_not}")
            loop = bare_loop(seconds)
        pair = measure_realtime_floor(seconds, priority, cpu_latency)
        ok = pair["late_share"] <= 2 * loop["long_share"]
        within += ok
        loops.append(loop["long_share"])
        pairs.append(pair["late_share"])
        print(
            f"| {i} | {loop['long_share']:.3%} ({loop['worst_ms']:.1f} ms) | {pair['late_steps']} of {pair['steps']} "
            f"({pair['late_share']:.3%}) | {pair['p50_us']:.0f} / {pair['p99_us']:.0f} | {'yes' if ok else 'no'} |",
            flush=True,
        )

    def spread(v: list[float]) -> str:
        return f"{min(v):.3%} / {statistics.median(v):.3%} / {max(v):.3%}"

    print(f"bare loop {spread(loops)}, rclpy pair {spread(pairs)} (min / median / max); "
          f"the pair within 2× of the loop in {within} of {runs} runs")


if __name__ == "__main__":
    main()
