"""The machine's pauses, watched while the nodes run: which late steps of the realtime 1 kHz
loop the machine explains, and which are the project's.

A bare loop measured before a run sees another stretch of time than the run: on a shared VM the
share of long periods of a bare 1 kHz loop changes from one run to the next, so a ratio of a
run's late share to it says as much about the host's minute as about the nodes. Here a bare loop
runs *beside* the nodes instead, one per CPU, the whole time: a process pinned to the CPU
(sched_setaffinity) at SCHED_FIFO `PRIORITY` (above the nodes' threads: it preempts them for the
microseconds of its wake-up and is never kept waiting by them), which sleeps to each 1 ms
deadline (no spinning: the nodes need the CPUs) and keeps every period over LONG_PERIOD_S as
(start, length) on CLOCK_MONOTONIC, the clock of the nodes' step marks (imcic_ros.nodes.trace).
A period that long, in a process that nothing on the guest can hold off, is the machine's: the
hypervisor took the vCPU away, or the kernel did not let go of it.

`watching()` runs the watchers for a block (`python -m imcic_ros.experiment.host_pauses` is one
watcher), `late_steps(marks)` finds the simulator's late steps in its step marks, `explain`
splits them into those that overlap a pause of either CPU and those that do not (the project's).
The realtime benchmark (bench/bench_ros.py) reports both.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from imcic_ros.experiment.processes import Process, start, stop

__all__ = [
    "LONG_PERIOD_S",
    "PERIOD_NS",
    "PRIORITY",
    "Pauses",
    "Watchers",
    "cpu_steal_ticks",
    "explain",
    "late_steps",
    "watch",
    "watching",
]

#: A period of a 1 kHz loop longer than this is a long one (the benchmarks' bare loops count them too).
LONG_PERIOD_S = 1.2e-3
PERIOD_NS = 1_000_000
#: SCHED_FIFO priority of the watchers: above the nodes' (thread_priority 50, receive threads 51).
PRIORITY = 90
READY_TIMEOUT_S = 20.0


@dataclass(frozen=True)
class Pauses:
    """What the watchers saw: per CPU the number of periods and the long ones."""

    periods: dict[int, int]
    starts_ns: dict[int, np.ndarray]  # CLOCK_MONOTONIC ns at which each long period began
    lengths_ns: dict[int, np.ndarray]
    #: per CPU, the share of the block's wall time that the hypervisor ran something else on it
    #: (the "steal" of /proc/stat: time slices too short to show as a long period add up there)
    steal: dict[int, float] = field(default_factory=dict)

    def long_share(self, cpu: int) -> float:
        return len(self.lengths_ns[cpu]) / max(self.periods[cpu], 1)

    def missed_share(self, cpu: int, seconds: float) -> float:
        """The ticks the long periods of `cpu` swallowed over the ticks due in `seconds`."""
        return _missed_share(self.lengths_ns[cpu], seconds)

    def missed_share_any(self, seconds: float) -> float:
        """missed_share of the merged long periods of all CPUs: the ticks during which some CPU
        was paused (the nodes run on all of them)."""
        w = self.windows()
        return _missed_share(w[:, 1] - w[:, 0], seconds)

    def windows(self) -> np.ndarray:
        """Every long period of every CPU as (begin, end) ns, merged where they overlap."""
        rows = sorted(
            (int(s), int(s + n)) for cpu in self.starts_ns for s, n in zip(self.starts_ns[cpu], self.lengths_ns[cpu])
        )
        merged: list[list[int]] = []
        for begin, end in rows:
            if merged and begin <= merged[-1][1]:
                merged[-1][1] = max(merged[-1][1], end)
            else:
                merged.append([begin, end])
        return np.asarray(merged, dtype=np.int64).reshape(-1, 2)


def _missed_share(lengths_ns: np.ndarray, seconds: float) -> float:
    """ceil((length − LONG_PERIOD_S) / period) ticks per long period, as the benchmarks'
    bare loops count them, over the ticks due in `seconds`."""
    extra = (lengths_ns - LONG_PERIOD_S * 1e9) / PERIOD_NS
    return float(np.ceil(np.maximum(extra, 0.0)).sum()) / round(seconds * 1e3)


def cpu_steal_ticks(stat: Path = Path("/proc/stat")) -> dict[int, int]:
    """Per CPU, the clock ticks (USER_HZ) of steal so far: the 8th value of its /proc/stat line;
    {} where the kernel does not say."""
    out: dict[int, int] = {}
    try:
        lines = stat.read_text().splitlines()
    except OSError:
        return out
    for line in lines:
        name, *values = line.split()
        if name.startswith("cpu") and name[3:].isdigit() and len(values) >= 8:
            out[int(name[3:])] = int(values[7])
    return out


def watch(cpu: int, priority: int, out: Path) -> None:
    """The watcher of `cpu` (a child process): until SIGTERM/SIGINT or its parent's death, then
    its periods and long periods written to `out` (.npz)."""
    os.sched_setaffinity(0, {cpu})
    if priority:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    stopped = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stopped.set())
    parent = os.getppid()
    out.with_suffix(".ready").touch()
    clock, long_ns = time.monotonic_ns, int(LONG_PERIOD_S * 1e9)
    starts, lengths, periods = [], [], 0
    last = next_tick = clock()
    while not stopped.is_set():
        next_tick += PERIOD_NS
        rest = next_tick - clock()
        if rest > 0:
            time.sleep(rest / 1e9)
        now = clock()
        if now - last > long_ns:
            starts.append(last)
            lengths.append(now - last)
        periods, last = periods + 1, now
        if now - next_tick > PERIOD_NS:
            next_tick = now  # the schedule restarts after a period lost, as the simulator's does
        if periods % 1000 == 0 and os.getppid() != parent:
            break
    tmp = out.with_name(out.name + ".tmp.npz")
    np.savez(tmp, periods=np.int64(periods), starts=np.asarray(starts, np.int64), lengths=np.asarray(lengths, np.int64))
    os.replace(tmp, out)


@dataclass
class Watchers:
    """What `watching` yields: the watcher processes, and after the block what they saw."""

    processes: list[Process]
    pauses: Pauses | None = None


@contextmanager
def watching(priority: int = PRIORITY) -> Iterator[Watchers]:
    """A watcher on each CPU this process may use for the block; what it yields holds their
    Pauses after the block. The watchers are stopped by PID, even on error."""
    cpus = sorted(os.sched_getaffinity(0))
    with tempfile.TemporaryDirectory(prefix="host-pauses-") as tmp:
        folder = Path(tmp)
        watcher = [sys.executable, "-m", "imcic_ros.experiment.host_pauses", "--priority", str(priority)]
        procs = [
            start(
                f"watch-cpu{cpu}",
                [*watcher, "--cpu", str(cpu), "--out", str(folder / f"{cpu}.npz")],
                os.environ,
                folder,
            )
            for cpu in cpus
        ]
        watchers = Watchers(procs)
        try:
            deadline = time.monotonic() + READY_TIMEOUT_S
            while not all((folder / f"{cpu}.ready").exists() for cpu in cpus):  # up and pinned
                if time.monotonic() > deadline or not all(p.running() for p in procs):
                    raise RuntimeError(f"the CPU watchers did not start: {[p.tail() for p in procs]}")
                time.sleep(0.05)
            steal0, t0 = cpu_steal_ticks(), time.monotonic()
            yield watchers
        finally:
            steal1, t1 = cpu_steal_ticks(), time.monotonic()
            stop(procs)
        hz = os.sysconf("SC_CLK_TCK")
        steal = {cpu: (steal1[cpu] - steal0[cpu]) / hz / (t1 - t0) for cpu in cpus if cpu in steal0 and cpu in steal1}
        periods, starts, lengths = {}, {}, {}
        for cpu in cpus:
            path = folder / f"{cpu}.npz"
            if not path.exists():
                log = (folder / f"watch-cpu{cpu}.log").read_text(errors="replace")
                raise RuntimeError(f"the watcher of CPU {cpu} wrote nothing: {log}")
            with np.load(path) as data:
                periods[cpu], starts[cpu], lengths[cpu] = int(data["periods"]), data["starts"], data["lengths"]
        watchers.pauses = Pauses(periods, starts, lengths, steal)


def late_steps(state_out: dict[int, int], command_in: dict[int, int]) -> np.ndarray:
    """The simulator's late steps from its step marks (imcic_ros.nodes.trace: state stamp →
    monotonic ns of `state_out_begin` and of `command_in`): (begin, end) ns of each tick
    interval after the first command in which no command came (the simulator's `late_steps`)."""
    ticks = np.array(sorted(state_out.values()), dtype=np.int64)
    arrivals = np.array(sorted(command_in.values()), dtype=np.int64)
    if ticks.size < 2 or arrivals.size == 0:
        return np.empty((0, 2), dtype=np.int64)
    # commands that came in each interval (tick k, tick k+1]
    came = np.diff(np.searchsorted(arrivals, ticks, side="right"))
    begin, end = ticks[:-1], ticks[1:]
    controlled = begin >= arrivals[0]
    late = controlled & (came == 0)
    return np.stack([begin[late], end[late]], axis=1)


def explain(late: np.ndarray, windows: np.ndarray, slack_ns: int = PERIOD_NS) -> int:
    """How many late steps (begin, end) overlap a machine pause window, widened by `slack_ns`
    after it (the step after a pause: the messages held up by it are still going through)."""
    if late.size == 0 or windows.size == 0:
        return 0
    begins, ends = windows[:, 0], windows[:, 1] + slack_ns
    # the first window ending after each late step's begin; they overlap if it begins before its end
    i = np.searchsorted(ends, late[:, 0], side="right")
    ok = i < len(ends)
    hit = np.zeros(len(late), dtype=bool)
    hit[ok] = begins[i[ok]] < late[ok, 1]
    return int(hit.sum())


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="one CPU's watcher (started by watching())")
    parser.add_argument("--cpu", type=int, required=True)
    parser.add_argument("--priority", type=int, default=PRIORITY)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    watch(args.cpu, args.priority, args.out)


if __name__ == "__main__":
    main()
