"""Benchmark: the hour-equivalent soak (`python -m bench.bench_soak`; in `make bench`, not in
CI). Prints figures; asserts nothing.

- realtime: sim_node at 1 kHz with controller_node (`imcic_ros.experiment.soak.soak_realtime`:
  PB-IC at the gains tuned for one period of delay, as realtime needs) for `--minutes` (default
  10); the RSS of each node every `--sample-s` (10 s) from /proc; growth = last sample against
  the one at the end of the first minute (start-up done), target < 5 %; the simulator's own
  minute reports (fresh-command share, late steps, overruns, state-to-command latency p50/p99 of
  each minute).
- lockstep: `imcic run` for `--steps` steps (default 3.6 M = 1 h of sim time) with the recorder;
  every state in the bag (its /joint_states count against the simulator's steps); the peak RSS
  of `imcic analyze` on that bag (target <= 300 MB), in a process of its own.
`--minutes 1 --steps 200000` is the short version.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from imcic_ros.experiment.soak import soak_realtime

BIN = Path(sys.prefix) / "bin"


def soak_lockstep(steps: int, keep: Path | None = None) -> dict[str, Any]:
    """The lockstep soak through `imcic run` with the recorder; the bag's counts and the peak RSS
    of `imcic analyze` on it. With `keep`, the run (bag, logs, stats) is left in that folder."""
    from rosbags.rosbag2 import Reader

    with tempfile.TemporaryDirectory(prefix="soak-ls-") as tmp_:
        tmp = Path(tmp_)
        out = tmp / "run" if keep is None else keep
        stats = out / "sim_stats.json"  # run_experiment sets the simulator's stats_file
        duration = steps / 1000.0
        began = time.monotonic()
        run = subprocess.run(
            [
                str(BIN / "imcic"), "run", "--out", str(out), "--duration", f"{duration:g}", "--quiet",
                "--set", "sim:command_timeout=10.0",
            ],
            capture_output=True,
            text=True,
            timeout=60 + 0.2 * steps,
        )
        run_s = time.monotonic() - began
        if run.returncode != 0:
            return {"error": f"imcic run exited {run.returncode}: {run.stderr[-2000:]}", "run_s": run_s}
        sim_stats = json.loads(stats.read_text())
        bag = out / "bag"
        with Reader(bag) as reader:
            counts = {c.topic: c.msgcount for c in reader.connections}
        size_mb = sum(f.stat().st_size for f in bag.iterdir()) / 2**20
        # The peak RSS of `imcic analyze` alone: a child of a child of its own, so that
        # RUSAGE_CHILDREN counts nothing else.
        probe = (
            "import resource, subprocess, sys, time; t = time.monotonic(); "
            "r = subprocess.run(sys.argv[1:], capture_output=True); "
            "print(r.returncode, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss, time.monotonic() - t)"
        )
        measured = subprocess.run(
            [sys.executable, "-c", probe, str(BIN / "imcic"), "analyze", str(bag), "--json"],
            capture_output=True, text=True, timeout=3600,
        )
        rc, maxrss_kb, analyze_s = measured.stdout.split()
        return {
            "steps": sim_stats["steps"],
            "steps_per_s": sim_stats.get("steps_per_s"),
            "zero_torque_steps": sim_stats["zero_torque_steps"],
            "counts": counts,
            "bag_mb": size_mb,
            "run_s": run_s,
            "analyze_rc": int(rc),
            "analyze_rss_mb": int(maxrss_kb) / 1024,
            "analyze_s": float(analyze_s),
        }


def _print_realtime(rt: dict[str, Any], minutes: float) -> None:
    print(f"## realtime soak, {minutes:g} min at 1 kHz (PB-IC, ωn = 70 rad/s)")
    print("| t s | sim RSS MB | controller RSS MB |")
    print("| --- | --- | --- |")
    for t, a, b in rt["samples"]:
        print(f"| {t:.0f} | {a or float('nan'):.1f} | {b or float('nan'):.1f} |")
    ref = next(((a, b) for t, a, b in rt["samples"] if t >= 60.0 and a and b), None)
    last = next(((a, b) for t, a, b in reversed(rt["samples"]) if a and b), None)
    if ref and last:
        print(f"\nRSS growth after the first minute: sim {last[0] / ref[0] - 1:+.1%}, controller "
              f"{last[1] / ref[1] - 1:+.1%} (target < 5 %)")
    else:
        print("\nRSS growth: the run was shorter than a minute and a sample")
    print("\n| minute | fresh share | late steps | overruns | zero-torque steps | latency p50 µs | p99 µs |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for i, m in enumerate(rt["minutes"], 1):
        fresh = m["fresh_share"]
        print(f"| {i} | {fresh:.2%} | {m['late_steps']} | {m['overruns']} | {m['zero_torque_steps']} | "
              f"{m.get('latency_p50_us', float('nan')):.0f} | {m.get('latency_p99_us', float('nan')):.0f} |"
              if fresh is not None else f"| {i} | – | | | | | |")
    s = rt["stats"]
    print(f"\nwhole run: fresh {s['fresh_share']:.2%} ({s['late_steps']} late of {s['controlled_steps']}), "
          f"overruns {s['overruns']}, latency p50 {s.get('command_latency_p50_us', float('nan')):.0f} µs, "
          f"p99 {s.get('command_latency_p99_us', float('nan')):.0f} µs")


def _print_lockstep(ls: dict[str, Any], steps: int) -> None:
    print(f"\n## lockstep soak, {steps:,} steps ({steps / 1000:g} s of sim time) with the recorder")
    if "error" in ls:
        print(ls["error"])
        return
    js = ls["counts"].get("/joint_states", 0)
    print(f"simulator steps {ls['steps']:,} at {ls['steps_per_s']:.0f} steps/s ({ls['run_s']:.0f} s with start-up and "
          f"the run's own analysis), zero-torque steps {ls['zero_torque_steps']}")
    print(f"bag: {ls['bag_mb']:.0f} MB, /joint_states {js:,} messages (every state: {js == ls['steps'] + 1}; "
          f"{', '.join(f'{t} {n:,}' for t, n in sorted(ls['counts'].items()))})")
    print(f"imcic analyze on it: exit {ls['analyze_rc']}, peak RSS {ls['analyze_rss_mb']:.0f} MB "
          f"(target <= 300 MB), {ls['analyze_s']:.0f} s")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0, help="realtime soak, min (default 10; 0: none)")
    parser.add_argument("--steps", type=int, default=3_600_000, help="lockstep soak, steps (default 3.6 M; 0: none)")
    parser.add_argument("--sample-s", type=float, default=10.0, help="RSS sampling period, s (default 10)")
    parser.add_argument("--keep", type=Path, help="lockstep: leave the run (bag, logs) in this new folder")
    args = parser.parse_args(argv)
    if args.minutes > 0:
        _print_realtime(soak_realtime(args.minutes, args.sample_s), args.minutes)
    if args.steps > 0:
        _print_lockstep(soak_lockstep(args.steps, args.keep), args.steps)


if __name__ == "__main__":
    main(sys.argv[1:])
