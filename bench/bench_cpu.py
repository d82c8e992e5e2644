"""Benchmark: where the CPU of a recorded lockstep step goes, process by process and thread by
thread: where the recorder's cost goes first.

One `Session` (simulator, controller, recorder, and this process as the runner), a first run
to warm up, then `--runs` runs of `--duration` s of sim time of the `paper` profile's first
experiment. For each measured run: the recorded steps/s (the simulator's stats) and the CPU
time (user + system, /proc) of every process and of each of its threads over the whole run,
divided by its steps: Python's thread (named after the executable), Fast DDS's receive threads
(dds.shm.*, dds.udp.*) and its event thread (dds.ev.*). Prints figures; asserts nothing.

CPU per step is a figure of the code, roughly independent of how busy the machine is, but not
quite (caches, wake-ups); to compare two versions of the code, interleave them in one machine
state, each from its own venv:

    for i in 1 2 3 4; do
        for v in /path/to/old /path/to/new; do
            AMENT_PREFIX_PATH=$v/.venv $v/.venv/bin/python -m bench.bench_cpu --runs 2
        done
    done

    python -m bench.bench_cpu [--runs 2] [--duration 9]
"""

from __future__ import annotations

import argparse
import collections
import os
import statistics
import tempfile
import time
from pathlib import Path

from imcic_ros.experiment import Session
from imcic_ros.paper import LOCKSTEP_COMMAND_TIMEOUT_S, experiments

_TICK = os.sysconf("SC_CLK_TCK")


def thread_cpu(pid: int) -> dict[tuple[str, str], float]:
    """(thread id, thread name) → CPU seconds (user + system) of every thread of `pid`."""
    out = {}
    for tid in os.listdir(f"/proc/{pid}/task"):
        try:
            stat = Path(f"/proc/{pid}/task/{tid}/stat").read_text()
        except OSError:
            continue  # the thread ended meanwhile
        name = stat[stat.index("(") + 1 : stat.rindex(")")]
        fields = stat.rsplit(")", 1)[1].split()
        out[(tid, name)] = (int(fields[11]) + int(fields[12])) / _TICK
    return out


def _by_thread_name(before: dict[tuple[str, str], float], after: dict[tuple[str, str], float]) -> dict[str, float]:
    """CPU seconds between two samples, summed per thread name (numbers stripped: dds.shm.7915
    and dds.shm.7917 are the same kind of thread)."""
    sums: collections.Counter[str] = collections.Counter()
    for key, cpu in after.items():
        name = key[1].rstrip("0123456789").rstrip(".") or key[1]
        sums[name] += cpu - before.get(key, 0.0)
    return dict(sums)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--runs", type=int, default=2, help="measured runs (after one to warm up)")
    ap.add_argument("--duration", type=float, default=9.0, help="sim time of each run, s")
    args = ap.parse_args(argv)
    ctl, sim = experiments()[0].values()
    rates: list[float] = []
    per_process: dict[str, list[float]] = collections.defaultdict(list)
    with tempfile.TemporaryDirectory(prefix="bench-cpu-") as tmp:
        base = {"command_timeout": LOCKSTEP_COMMAND_TIMEOUT_S, "duration": args.duration}
        with Session(Path(tmp) / "session", sim=base) as session:
            pids = session.pids
            pids["runner"] = os.getpid()
            session.run(Path(tmp) / "warm-up", controller=ctl, sim=sim)
            for i in range(args.runs):
                before = {name: thread_cpu(pid) for name, pid in pids.items()}
                t0 = time.monotonic()
                result = session.run(Path(tmp) / f"run{i}", controller=ctl, sim=sim)
                wall = time.monotonic() - t0
                after = {name: thread_cpu(pid) for name, pid in pids.items()}
                steps = int(result.sim_stats["steps"])
                rate = float(result.sim_stats["steps_per_s"])
                rates.append(rate)
                print(f"\n## run {i + 1}: {steps} steps, {rate:,.0f} recorded steps/s, {wall:.1f} s wall")
                print("| process | µs of CPU a step | by thread, µs a step |")
                print("| --- | --- | --- |")
                for name in pids:
                    threads = _by_thread_name(before[name], after[name])
                    total = sum(threads.values()) / steps * 1e6
                    per_process[name].append(total)
                    shown = ", ".join(
                        f"{t} {v / steps * 1e6:.0f}" for t, v in sorted(threads.items(), key=lambda kv: -kv[1]) if v > 0
                    )
                    print(f"| {name} | {total:.0f} | {shown} |")
    print(
        f"\nmedian of {args.runs}: {statistics.median(rates):,.0f} steps/s; µs a step "
        + ", ".join(f"{name} {statistics.median(v):.0f}" for name, v in per_process.items())
    )


if __name__ == "__main__":
    main()
