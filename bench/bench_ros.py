"""Benchmark: the ROS 2 nodes.

- lockstep: steps per second of sim_node + controller_node on the whole 20 s scenario, beside
  the bare rclpy round-trip rate of two minimal processes measured in the same run
  (bench/floor.py: the standard executor, and EventsExecutor on both sides); and the
  final state of the ROS run against the in-process runner (the nodes add transport only).
- realtime at 1 kHz, `--runs` runs of `--seconds` (default 10 of 20 s): per run the share of
  late steps (no fresh command) of sim_node + controller_node (PB-IC at the gains tuned for one
  period of delay: the proposed law diverges under realtime's delay), beside three floors
  measured in the same invocation:
  * before it, a bare Python 1 kHz loop (bench.bare_loop: sleep, then spin to the deadline) for
    the same time, and its share of periods over 1.2 ms, once on the machine as it is (the
    normal scheduler, its CPU power management untouched) and once set up as the nodes run
    (both nodes at `thread_priority` `--priority`, default 50: SCHED_FIFO, and `cpu_dma_latency`
    `--cpu-latency`, default 0 µs: idle CPUs poll; imcic_ros.nodes.scheduling);
  * before it, the bare rclpy pair (bench.realtime_floor): two minimal processes set up as the
    nodes, one message each way at 1 kHz, its late share counted as the simulator counts its own;
  * beside it, a watcher per CPU (imcic_ros.experiment.host_pauses): the machine's pauses during
    the run itself, and with the nodes' step marks on (imcic_ros.nodes.trace), how many of the
    late steps overlap one (the machine's) and how many do not (the nodes' own);
  min / median / max of each over the runs, and the state-to-command latency.
Targets: lockstep >= 70 % of the floor and >= 1000 steps/s; realtime late share at most twice
the bare loop's share of long periods in every run, and >= 99 % fresh in the median.
- `--budget`: the latency budget instead, stage by stage (STAGES: the simulator's publish, DDS
  to the controller, its law, its publish, DDS back), p50/p99 over the steps of one realtime
  and one lockstep run, from the marks the nodes keep with IMCIC_STEP_TRACE set
  (imcic_ros.nodes.trace).
Prints figures; asserts nothing. `--runs 0` leaves realtime out, `--no-lockstep` the lockstep part.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from bench.bare_loop import bare_loop, scheduled
from bench.floor import measure_floor
from bench.realtime_floor import measure_realtime_floor
from bench.realtime_robot import COSTS, ROBOTS, robot_args, step_costs
from imcic_ros.core.controller import ImpedanceController
from imcic_ros.core.parameters import CONTROLLER_NODE, SIM_NODE
from imcic_ros.core.sim_time import from_stamp, to_stamp
from imcic_ros.experiment import reserved_domain
from imcic_ros.experiment.host_pauses import Pauses, explain, late_steps, watching
from imcic_ros.experiment.processes import start, stop
from imcic_ros.experiment.soak import REALTIME_CPU_LATENCY, REALTIME_LAW, REALTIME_PRIORITY, realtime_args
from imcic_ros.nodes.trace import ENV as TRACE_ENV
from imcic_ros.nodes.trace import load as load_trace
from imcic_ros.sim.world import world_from_parameters

BIN = Path(sys.prefix) / "bin"


def run_nodes(
    domain: int,
    sim_args: list[str],
    duration: float,
    ctl_args: list[str] | None = None,
    trace: Path | None = None,
) -> dict[str, Any]:
    """One run of sim_node + controller_node; the simulator's stats. With `trace`, both nodes
    write their step marks there (imcic_ros.nodes.trace)."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    if trace is not None:
        env[TRACE_ENV] = str(trace)
    with tempfile.TemporaryDirectory() as tmp:
        stats = Path(tmp) / "stats.json"
        ctl = start("controller", [str(BIN / "controller_node"), *(ctl_args or [])], env, Path(tmp))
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


#: The stages of a step, from the simulator's first publish to the command's arrival back:
#: (name, mark where it starts, mark where it ends), "sim:"/"ctl:" saying whose mark it is. A
#: publish call returns after it has handed the message to every reader (the reader may be
#: running before the call returns), so the stages run from the start of a publish to the
#: reader's callback; the publish calls alone are shown below them.
STAGES = (
    ("simulator publishes wrench + joint state, the controller has both", "sim:state_out_begin", "ctl:state_in"),
    ("controller reads them, runs the law", "ctl:state_in", "ctl:command_out_begin"),
    ("controller publishes the command, the simulator has it", "ctl:command_out_begin", "sim:command_in"),
    ("state to command, in all", "sim:state_out_begin", "sim:command_in"),
    ("(inside: the simulator's two publish calls)", "sim:state_out_begin", "sim:state_out"),
    ("(inside: the controller's publish call)", "ctl:command_out_begin", "ctl:command_out"),
)


def budget_table(folder: Path) -> list[tuple[str, int, float, float, float]]:
    """Per stage (STAGES): (name, steps, p50, p99, mean) in µs over the steps both nodes
    marked, from the traces the nodes wrote into `folder`."""
    marks: dict[str, dict[int, int]] = {}
    for prefix, node in (("sim", SIM_NODE), ("ctl", CONTROLLER_NODE)):
        for name, by_stamp in load_trace(folder / f"{node}.npz").items():
            marks[f"{prefix}:{name}"] = by_stamp
    rows = []
    for name, begin, end in STAGES:
        a, b = marks.get(begin, {}), marks.get(end, {})
        d = np.array([b[k] - a[k] for k in a.keys() & b.keys()], dtype=float) / 1e3
        if d.size:
            rows.append((name, int(d.size), float(np.percentile(d, 50)), float(np.percentile(d, 99)), float(d.mean())))
    return rows


def budget(domain: int, seconds: float, priority: int, cpu_latency: int) -> None:
    """The latency budget of a step in realtime (nodes at `priority` and `cpu_latency`) and in
    lockstep (as the nodes' defaults)."""
    prio_args = realtime_args(priority, cpu_latency)
    for mode, sim_args, ctl_args in (
        ("realtime", ["-p", "mode:=realtime", *prio_args], ["--ros-args", *REALTIME_LAW, *prio_args]),
        ("lockstep", [], []),
    ):
        with tempfile.TemporaryDirectory(prefix="budget-") as tmp:
            run_nodes(domain, sim_args, seconds, ctl_args, trace=Path(tmp))
            rows = budget_table(Path(tmp))
        print(f"\n## latency budget of a step, {mode}, {seconds:g} s"
              + (f" (nodes at thread_priority {priority}, cpu_dma_latency {cpu_latency})"
                 if mode == "realtime" else ""))
        print("| stage | steps | p50 µs | p99 µs | mean µs |")
        print("| --- | --- | --- | --- | --- |")
        for name, n, p50, p99, mean in rows:
            print(f"| {name} | {n} | {p50:.0f} | {p99:.0f} | {mean:.0f} |")


def _spread(values: list[float]) -> str:
    return f"{min(values):.2%} / {statistics.median(values):.2%} / {max(values):.2%}"


def beside_run(
    domain: int, seconds: float, prio_args: list[str], robot: str = "planar"
) -> tuple[dict[str, Any], Pauses, np.ndarray, dict[str, tuple[float, float]]]:
    """One realtime run of `robot` (bench.realtime_robot) with a watcher on each CPU beside it
    (imcic_ros.experiment.host_pauses) and the nodes' step marks on: the simulator's stats, the
    machine's pauses, the late steps found in the marks ((begin, end) monotonic ns) and the
    costs of the nodes' steps (µs p50, p99)."""
    with tempfile.TemporaryDirectory(prefix="realtime-") as tmp, watching() as watchers:
        sim_args, ctl_args = robot_args(robot, Path(tmp))
        rt = run_nodes(
            domain, [*sim_args, "-p", "mode:=realtime", *prio_args], seconds, [*ctl_args, *prio_args],
            trace=Path(tmp),
        )
        marks = load_trace(Path(tmp) / f"{SIM_NODE}.npz")
        costs = step_costs(Path(tmp))
    assert watchers.pauses is not None
    return rt, watchers.pauses, late_steps(marks.get("state_out_begin", {}), marks.get("command_in", {})), costs


def realtime(domain: int, runs: int, seconds: float, priority: int, cpu_latency: int,
             robots: tuple[str, ...] = ("planar",)) -> None:
    """`runs` realtime runs of `seconds` of each of `robots` (bench.realtime_robot), each run
    after bare loops of the same length (the machine as it is: the normal scheduler, its power
    management untouched; and as the nodes run: SCHED_FIFO at their `thread_priority`, the CPU
    wake-up latency of their `cpu_dma_latency` held) and the bare rclpy pair, the arms one after
    the other against those floors, and with a watcher on each CPU beside each
    (imcic_ros.experiment.host_pauses): the late steps that overlap a pause of the machine, and
    those that do not; the costs of the nodes' steps."""
    nodes_at = (f"SCHED_FIFO {priority} (thread_priority)" if priority else "the normal scheduler") + (
        f", cpu_dma_latency {cpu_latency} µs" if cpu_latency >= 0 else ""
    )
    print(f"\n## realtime, 1 kHz: {runs} runs of {seconds:g} s of {', '.join(robots)}, nodes under {nodes_at}, each "
          f"after bare Python loops of {seconds:g} s and beside a watcher per CPU")
    print("| run | arm | before: bare loop, normal: periods > 1.2 ms | as the nodes | its ticks missed | "
          "rclpy pair: late steps | its p50 / p99 µs | "
          "beside: periods > 1.2 ms, worse CPU | ticks missed, any CPU | worst pause ms | steal, per CPU | "
          "sim: late steps | of them in a pause | not in one | overruns | latency p50 µs | p99 µs | "
          "late ÷ bare loop (as the nodes) | late ≤ 2× bare: normal / as the nodes / beside / rclpy pair | "
          + " | ".join(f"{name} p50 / p99 µs" for name, *_ in COSTS) + " |")
    print("| --- " * (19 + len(COSTS)) + "|")
    prio_args = realtime_args(priority, cpu_latency)
    as_nodes = priority or cpu_latency >= 0
    keys = ("normal", "bare", "missed", "rclpy", "beside", "beside_missed", "steal", "late", "unexplained", "p50",
            "ratio", *(name for name, *_ in COSTS))
    rows: dict[str, dict[str, list[float]]] = {robot: {k: [] for k in keys} for robot in robots}
    for i in range(1, runs + 1):
        normal = bare_loop(seconds)
        with scheduled(priority, cpu_latency) as why_not:
            if why_not:
                raise SystemExit(f"bench_ros: --priority {priority} --cpu-latency {cpu_latency}: {why_not}")
            bare = bare_loop(seconds) if as_nodes else normal
        pair = measure_realtime_floor(seconds, priority, cpu_latency, domain)
        for robot in robots:
            _realtime_row(i, robot, rows[robot], normal, bare, pair, beside_run(domain, seconds, prio_args, robot),
                          seconds, priority, cpu_latency)
    for robot in robots:
        _realtime_summary(robot, rows[robot], runs)


def _realtime_row(i: int, robot: str, rows: dict[str, list[float]], normal: dict[str, Any], bare: dict[str, Any],
                  pair: dict[str, Any], run: tuple[dict[str, Any], Pauses, np.ndarray, dict[str, tuple[float, float]]],
                  seconds: float, priority: int, cpu_latency: int) -> None:
    """One run's row of the table, its figures added to `rows`."""
    rt, pauses, late, costs = run
    if priority and rt.get("scheduling") != f"SCHED_FIFO {priority}":
        raise SystemExit(f"bench_ros: the simulator ran under {rt.get('scheduling')}, not SCHED_FIFO {priority}")
    if cpu_latency >= 0 and rt.get("cpu_dma_latency_us") != cpu_latency:
        held = rt.get("cpu_dma_latency_us")
        raise SystemExit(f"bench_ros: the simulator ran at a CPU wake-up latency of {held} µs, not {cpu_latency}")
    n, late_n = rt["controlled_steps"], rt["late_steps"]
    in_pause = explain(late, pauses.windows())
    beside = max(pauses.long_share(cpu) for cpu in pauses.periods)
    worst = max((float(v.max()) for v in pauses.lengths_ns.values() if v.size), default=0.0) / 1e6
    share = 1.0 - rt["fresh_share"]
    ratio = share / bare["long_share"] if bare["long_share"] else float("inf")
    for key, value in (
        ("normal", normal["long_share"]), ("bare", bare["long_share"]), ("missed", bare["missed_share"]),
        ("rclpy", pair["late_share"]), ("steal", max(pauses.steal.values(), default=0.0)),
        ("beside", beside), ("beside_missed", pauses.missed_share_any(seconds)), ("late", share),
        ("unexplained", (len(late) - in_pause) / n if n else 0.0), ("p50", rt["command_latency_p50_us"]),
        ("ratio", ratio),
    ):
        rows[key].append(value)
    for name, (p50, _) in costs.items():
        rows[name].append(p50)
    floors = (normal["long_share"], bare["long_share"], beside, pair["late_share"])
    steal = " / ".join(f"{v:.2%}" for v in pauses.steal.values()) or "–"
    verdicts = " / ".join("yes" if share <= 2 * floor else "no" for floor in floors)
    cost_cells = " | ".join(f"{costs[name][0]:.0f} / {costs[name][1]:.0f}" if name in costs else "–"
                            for name, *_ in COSTS)
    print(
        f"| {i} | {robot} | {normal['long_share']:.2%} | {bare['long_share']:.2%} | {bare['missed_share']:.2%} | "
        f"{pair['late_share']:.2%} ({pair['late_steps']} of {pair['steps']}) | "
        f"{pair['p50_us']:.0f} / {pair['p99_us']:.0f} | {beside:.2%} | {rows['beside_missed'][-1]:.2%} | "
        f"{worst:.1f} | {steal} | {share:.2%} ({late_n} of {n}; "
        f"{len(late)} in the marks) | {in_pause} | {len(late) - in_pause} ({rows['unexplained'][-1]:.3%}) | "
        f"{rt['overruns']} | {rt['command_latency_p50_us']:.0f} | {rt['command_latency_p99_us']:.0f} | "
        f"{ratio:.1f} | {verdicts} | {cost_cells} |",
        flush=True,
    )


def _realtime_summary(robot: str, rows: dict[str, list[float]], runs: int) -> None:
    """min / median / max over the runs of `robot`, and how many runs meet each goal."""
    p50s, ratios = rows["p50"], rows["ratio"]
    costs = "; ".join(f"{name} p50 {min(v):.0f} / {statistics.median(v):.0f} / {max(v):.0f} µs"
                      for name, *_ in COSTS if (v := rows[name]))
    print(f"\n{robot}: min / median / max over {runs} runs: before, the bare loop's long periods under the normal "
          f"scheduler {_spread(rows['normal'])}, as the nodes {_spread(rows['bare'])} (ticks missed "
          f"{_spread(rows['missed'])}); the rclpy pair's late steps {_spread(rows['rclpy'])}; "
          f"beside, the worse CPU's long periods {_spread(rows['beside'])} (ticks missed on any CPU "
          f"{_spread(rows['beside_missed'])}, steal on the worse CPU {_spread(rows['steal'])}); "
          f"simulator's late steps {_spread(rows['late'])} (fresh in the median "
          f"{1 - statistics.median(rows['late']):.2%}), not in a pause of the machine {_spread(rows['unexplained'])}; "
          f"late ÷ the bare loop's long periods (as the nodes) {min(ratios):.1f} / {statistics.median(ratios):.1f} / "
          f"{max(ratios):.1f}; latency p50 {min(p50s):.0f} / {statistics.median(p50s):.0f} / {max(p50s):.0f} µs; "
          f"{costs}")
    for name, key in (
        ("before, under the normal scheduler", "normal"), ("before, scheduled as the nodes", "bare"),
        ("before, the ticks it missed (scheduled as the nodes)", "missed"), ("beside, the worse CPU", "beside"),
        ("beside, the ticks missed on any CPU", "beside_missed"), ("the rclpy pair's late steps", "rclpy"),
    ):
        within = sum(late <= 2 * floor for late, floor in zip(rows["late"], rows[key]))
        print(f"{robot}: runs whose late share is at most twice the floor ({name}): {within} of {runs}")
    within = sum(pair <= 2 * bare for pair, bare in zip(rows["rclpy"], rows["bare"]))
    print(f"{robot}: runs in which the rclpy pair's late share is at most twice the bare loop's (scheduled as the "
          f"nodes): {within} of {runs}")


def lockstep(domain: int) -> None:
    floor_std = measure_floor(3000, domain, variant="spin_once", controller="spin")
    floor_ev = measure_floor(3000, domain, variant="events_spin_once", controller="events")
    began = time.perf_counter()
    lock = run_nodes(domain, [], 20.0)
    wall = time.perf_counter() - began
    q, dq = final_in_process()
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
    print(
        f"lockstep state-to-command round trip p50 {lock['command_latency_p50_us']:.0f} µs, "
        f"p99 {lock['command_latency_p99_us']:.0f} µs"
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--runs", type=int, default=10, help="realtime runs (default 10; 0: none)")
    parser.add_argument("--seconds", type=float, default=20.0, help="length of each realtime run, s (default 20)")
    parser.add_argument("--no-lockstep", action="store_true", help="leave the lockstep part and its floor out")
    parser.add_argument(
        "--robot", action="append", choices=ROBOTS, default=None,
        help="realtime: the arm (bench/realtime_robot.py; repeat for several, each run against the same floors; "
        "default planar)",
    )
    parser.add_argument(
        "--budget", action="store_true", help="only the latency budget of a step, stage by stage (--seconds long)"
    )
    parser.add_argument(
        "--priority",
        type=int,
        default=REALTIME_PRIORITY,
        help=f"realtime: both nodes' thread_priority and the second bare loop's (default {REALTIME_PRIORITY}; "
        "0: the normal scheduler)",
    )
    parser.add_argument(
        "--cpu-latency",
        type=int,
        default=REALTIME_CPU_LATENCY,
        help=f"realtime: both nodes' cpu_dma_latency, µs, and the second bare loop's (default {REALTIME_CPU_LATENCY}; "
        "-1: the machine's power management as it is)",
    )
    args = parser.parse_args(argv)
    with reserved_domain(None) as domain:
        if args.budget:
            budget(domain, args.seconds, args.priority, args.cpu_latency)
            return
        if not args.no_lockstep:
            lockstep(domain)
        if args.runs > 0:
            realtime(domain, args.runs, args.seconds, args.priority, args.cpu_latency, tuple(args.robot or ["planar"]))


def final_in_process() -> tuple[list[float], list[float]]:
    """q, q̇ after the last of the 20000 steps (the sim stops after stepping to t = 20 s)."""
    ctl, world = ImpedanceController(), world_from_parameters({})
    for _ in range(20000):
        m = world.measurement()
        world.step(ctl.step(ctl.measure(from_stamp(*to_stamp(m.t)), m.q, m.dq, m.f_ext)).tau)
    return world.plant.q.tolist(), world.plant.dq.tolist()


if __name__ == "__main__":
    main(sys.argv[1:])
