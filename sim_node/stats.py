"""The simulator's counters and timings of a run (its `stats` log line and `stats_file`, as
the node's help describes them, and its health once a period for /diagnostics), bounded in
memory however long it runs. ROS-free: the node reports what happens to it."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

__all__ = ["COUNTERS", "DurationHistogram", "Health", "RunStats"]

#: The counters of a run, each 0 at its start.
COUNTERS = (
    "steps",
    "fresh_steps",
    "controlled_steps",
    "late_steps",
    "zero_torque_steps",
    "rejected_commands",
    "foreign_commands",
    "stale_commands",
    "commands",
    "overruns",
    "resets",
    "command_losses",
)
#: The counters of the realtime loop's report of each minute (`RunStats.minute`).
MINUTE_COUNTERS = ("controlled_steps", "late_steps", "overruns", "zero_torque_steps")
#: The counters whose change over a health period decides its level (`RunStats.health`).
PERIOD_COUNTERS = ("steps", "late_steps", "zero_torque_steps", "command_losses")
#: Latencies kept for one health period at most (ten seconds of a 1 kHz loop).
PERIOD_LATENCIES = 10_000


class Health(NamedTuple):
    """A health report: level (OK, WARN or ERROR), what it means, the values behind it."""

    level: str
    message: str
    values: dict[str, Any]


class DurationHistogram:
    """Wall-clock durations in 1 µs bins up to 100 ms (longer ones in the last bin): bounded
    memory however long the run, percentiles to the microsecond."""

    BINS = 100_000

    def __init__(self) -> None:
        self.counts = [0] * (self.BINS + 1)
        self.count = 0

    def add(self, seconds: float) -> None:
        self.counts[min(max(int(seconds * 1e6), 0), self.BINS)] += 1
        self.count += 1

    def percentile(self, p: float) -> float:
        """The p-th percentile, µs (the lower edge of its bin)."""
        cum = np.cumsum(self.counts)
        return float(np.searchsorted(cum, p / 100.0 * self.count))


class RunStats:
    """The stats of the run under way: `counts` (the run's head, e.g. its mode and number, then
    COUNTERS), the loop's periods and the state-to-command latencies."""

    def __init__(self, head: dict[str, Any]) -> None:
        self.minute_latency = DurationHistogram()  # realtime: since the last minute's report
        # Since the last health report, in seconds: a few hundred sorted at 1 Hz cost tens of
        # µs, where a histogram's percentiles cost milliseconds of the realtime loop's GIL.
        self.period_latency: list[float] = []
        self.lost_command_wall = 0.0  # the wall time of the last command that was timed out
        self.new_run(head)

    def new_run(self, head: dict[str, Any]) -> None:
        """Start the counters and timings of a run that `head` describes."""
        self.counts: dict[str, Any] = {**head, **dict.fromkeys(COUNTERS, 0)}
        self.periods = DurationHistogram()
        self.latency = DurationHistogram()
        self.first_step_wall: float | None = None
        self.written = False
        self._period_base = dict.fromkeys(PERIOD_COUNTERS, 0)

    def command(self, latency: float) -> None:
        """A command applied, `latency` s after the state it answers was published."""
        self.counts["commands"] += 1
        self.latency.add(latency)
        self.minute_latency.add(latency)
        if len(self.period_latency) < PERIOD_LATENCIES:
            self.period_latency.append(latency)

    def step(self, zero_torque: bool, fresh: bool, controlled: bool) -> None:
        """A step: with zero torque (no command in force), with a `fresh` command (one that
        arrived since the last step), `controlled` (a command has come since the run began:
        a step without a fresh one is then a late command)."""
        if self.first_step_wall is None:
            self.first_step_wall = time.perf_counter()
        c = self.counts
        c["zero_torque_steps"] += int(zero_torque)
        c["fresh_steps"] += int(fresh)
        c["steps"] += 1
        if controlled:
            c["controlled_steps"] += 1
            c["late_steps"] += int(not fresh)

    def command_loss(self, now: float, last_command_wall: float) -> None:
        """A zero-torque step at wall time `now` because the commands stopped (a controller
        killed, stalled, or late) after the one at `last_command_wall`: `command_losses` counts
        the losses (the later steps of one are the same loss), `zero_torque_after_s` is the
        longest wall time from the last command to the first step of a loss (bound:
        command_timeout + one period, README's reliability table)."""
        if last_command_wall <= self.lost_command_wall:
            return
        self.lost_command_wall = last_command_wall
        self.counts["command_losses"] += 1
        gap = now - last_command_wall
        self.counts["zero_torque_after_s"] = max(gap, self.counts.get("zero_torque_after_s", 0.0))

    def minute(self, since: dict[str, int]) -> dict[str, Any]:
        """Realtime: the fresh-command share, the late and zero-torque steps, the overruns and
        the state-to-command latency (p50/p99, µs) since the last report, whose counts `since`
        holds (and is brought up to now), so that a long run shows drift (bench/bench_soak.py)."""
        c, hist = self.counts, self.minute_latency
        self.minute_latency = DurationHistogram()
        d: dict[str, Any] = {k: c[k] - since.get(k, 0) for k in MINUTE_COUNTERS}
        since.update({k: c[k] for k in MINUTE_COUNTERS})
        n = d["controlled_steps"]
        d["fresh_share"] = (n - d["late_steps"]) / n if n else None
        if hist.count:
            d["latency_p50_us"], d["latency_p99_us"] = hist.percentile(50), hist.percentile(99)
        return d

    def health(self, commanded: bool, command_age: float, timeout: float, running: bool = True) -> Health:
        """The health since the last report: ERROR when the commands stopped (a command loss in
        the period, or, once `commanded`, the latest command older than `timeout` s); WARN when
        steps were late or stepped with zero torque; else OK. `running`: False between runs (a
        hold), when no command is due. Values: the run's counters, its fresh share, and the
        period's steps and state-to-command latency (p50/p99, µs)."""
        c, base = self.counts, self._period_base
        d = {k: c[k] - base[k] for k in PERIOD_COUNTERS}
        self._period_base = {k: c[k] for k in PERIOD_COUNTERS}
        lat, self.period_latency = sorted(self.period_latency), []
        n = c["controlled_steps"]
        values: dict[str, Any] = {
            "run": c.get("run", 1),
            "steps": c["steps"],
            "fresh_share": (n - c["late_steps"]) / n if n else "none",
            "zero_torque_steps": c["zero_torque_steps"],
            "command_losses": c["command_losses"],
            "late_steps": c["late_steps"],
            "commands": c["commands"],
            "period_steps": d["steps"],
            "latency_p50_us": 1e6 * lat[len(lat) // 2] if lat else "none",
            "latency_p99_us": 1e6 * lat[min(len(lat) - 1, (99 * len(lat)) // 100)] if lat else "none",
        }
        if not running:
            return Health("OK", "run ended: holding until ~/reset", values)
        if d["command_losses"] or (commanded and command_age > timeout):
            return Health("ERROR", f"no command for command_timeout ({timeout:g} s): zero torque", values)
        if d["late_steps"] or d["zero_torque_steps"]:
            what = "waiting for a controller" if not commanded else "commands late"
            return Health(
                "WARN",
                f"{what}: {d['late_steps']} late and {d['zero_torque_steps']} zero-torque steps in the last period",
                values,
            )
        return Health("OK", "stepping" if commanded else "waiting for a controller", values)

    def summary(self, sim_time: float, q: list[float], dq: list[float]) -> dict[str, Any]:
        """The counts with what is derived from them at the end of a run: the fresh share, the
        sim time, the percentiles, the final state, the wall time and the steps per second."""
        s = self.counts
        n = s["controlled_steps"]
        s["fresh_share"] = (n - s["late_steps"]) / n if n else None
        s["sim_time_s"] = sim_time
        for name, hist in (("command_latency", self.latency), ("period", self.periods)):
            if hist.count:
                s[f"{name}_p50_us"], s[f"{name}_p99_us"] = hist.percentile(50), hist.percentile(99)
        s["final_q"], s["final_dq"] = q, dq
        if self.first_step_wall is not None and s["steps"]:
            s["wall_s"] = time.perf_counter() - self.first_step_wall
            s["steps_per_s"] = s["steps"] / s["wall_s"]
        return s

    @staticmethod
    def write(path: str, summary: dict[str, Any]) -> None:
        """`summary` as JSON into `path`, atomically: a reader sees the previous run's file or
        this one, never half of one."""
        tmp = Path(f"{path}.tmp")
        tmp.write_text(json.dumps(summary, indent=2) + "\n")
        tmp.replace(path)
