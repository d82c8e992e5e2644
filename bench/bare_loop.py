"""The bare Python 1 kHz loop that the realtime benchmarks measure the machine with, and the
realtime set-up of a benchmark process as a node's (`set_up`, `scheduled`): shared by
bench_ros.py and realtime_floor.py."""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from contextlib import contextmanager

from imcic_ros.experiment.host_pauses import LONG_PERIOD_S
from imcic_ros.nodes.scheduling import hold_cpu_latency, release_cpu_latency, set_thread_priority

__all__ = ["bare_loop", "scheduled", "set_up"]


def bare_loop(seconds: float, period: float = 1e-3) -> dict[str, float]:
    """A bare Python loop at 1/period for `seconds`: sleep until 0.2 ms before each deadline,
    then spin to it, as tight as Python gets; the schedule restarts after a period lost, as the
    simulator's does. Its share of periods over LONG_PERIOD_S is the machine's floor. Also the
    share of ticks it missed: a period d over LONG_PERIOD_S passed ceil((d − LONG_PERIOD_S)/period)
    ticks by, the way a controller stalled for d leaves that many of the simulator's steps
    without a fresh command (a pause of 8 ms is one long period of the loop, but ~7 late steps
    of the nodes)."""
    clock = time.perf_counter
    next_tick = start_t = clock()
    last, periods, long_, missed, worst = start_t, 0, 0, 0, 0.0
    while last - start_t < seconds:
        next_tick += period
        rest = next_tick - clock() - 2e-4
        if rest > 0.0:
            time.sleep(rest)
        while clock() < next_tick:
            pass
        now = clock()
        d = now - last
        if d > LONG_PERIOD_S:
            long_, missed = long_ + 1, missed + math.ceil((d - LONG_PERIOD_S) / period)
        periods, worst, last = periods + 1, max(worst, d), now
        if now - next_tick > period:
            next_tick = now
    due = round(seconds / period)
    return {"periods": periods, "long_share": long_ / periods, "missed_share": missed / due, "worst_ms": worst * 1e3}


def set_up(priority: int, cpu_latency: int) -> str | None:
    """This process held to a CPU wake-up latency of `cpu_latency` µs (-1: none), then every
    thread under SCHED_FIFO `priority` (0: unchanged), as a node with these parameters; why
    not, if either could not be (the latency request is then released again)."""
    why_not = hold_cpu_latency(cpu_latency) if cpu_latency >= 0 else None
    if why_not is None and priority:
        why_not = set_thread_priority(priority)
        if why_not is not None:
            release_cpu_latency()
    return why_not


@contextmanager
def scheduled(priority: int, cpu_latency: int = -1) -> Iterator[str | None]:
    """This process under SCHED_FIFO `priority` (0: unchanged) and holding a CPU wake-up
    latency of `cpu_latency` µs (-1: none) for the block, as a node with these parameters;
    yields why not, if it could not be."""
    why_not = set_up(priority, cpu_latency)
    try:
        yield why_not
    finally:
        if why_not is None:
            if priority:
                set_thread_priority(0)
            release_cpu_latency()
