"""Benchmark: many recorded runs through one set of nodes.

The same experiments of the `paper` profile run twice: each through three fresh processes
(`run_experiment`), then all through one `Session`; per run the wall time, the recorded
lockstep rate (steps / s, from the simulator's stats) and what the run costs beyond its steps
(start-up, discovery, bag switch). Beside them, in the same invocation, the floor: the
round-trip rate of two minimal rclpy processes on the EventsExecutor (bench/floor.py), so
that figures from machines of different speed compare as ratios. Prints figures; asserts
nothing.

    python -m bench.bench_session [--runs 4] [--duration 20]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from bench.floor import measure_floor
from imcic_ros.experiment import Session, run_experiment
from imcic_ros.paper import LOCKSTEP_COMMAND_TIMEOUT_S, experiments


def _row(name: str, wall: float, stats: dict[str, Any]) -> tuple[str, float, float, float]:
    rate = float(stats["steps_per_s"])
    return name, wall, rate, wall - float(stats["steps"]) / rate


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=4, help="experiments of the paper profile to run (of 14)")
    ap.add_argument("--duration", type=float, default=20.0, help="sim time of each run, s")
    args = ap.parse_args(argv)
    exps = experiments()[: args.runs]
    sim_base = {"command_timeout": LOCKSTEP_COMMAND_TIMEOUT_S, "duration": args.duration}
    floor = measure_floor(5000, variant="events_spin_once", controller="events")["round_trips_per_s"]
    rows: dict[str, list[tuple[str, float, float, float]]] = {"fresh processes": [], "one session": []}
    with tempfile.TemporaryDirectory(prefix="bench-session-") as tmp:
        out = Path(tmp)
        for e in exps:
            ctl, sim = e.values()
            t0 = time.monotonic()
            result = run_experiment(out / "fresh" / e.name, controller=ctl, sim={**sim_base, **sim}, progress=False)
            rows["fresh processes"].append(_row(e.name, time.monotonic() - t0, result.sim_stats))
        t_session = time.monotonic()
        with Session(out / "session", sim=sim_base) as session:
            started = time.monotonic() - t_session
            for e in exps:
                ctl, sim = e.values()
                t0 = time.monotonic()
                result = session.run(out / "runs" / e.name, controller=ctl, sim=sim)
                rows["one session"].append(_row(e.name, time.monotonic() - t0, result.sim_stats))
        session_total = time.monotonic() - t_session
    print(f"floor (two minimal rclpy processes, EventsExecutor): {floor:,.0f} round trips/s\n")
    print("| how | run | wall s | recorded steps/s | % of floor | wall beyond the steps, s |")
    print("| --- | --- | --- | --- | --- | --- |")
    for how, table in rows.items():
        for name, wall, rate, extra in table:
            print(f"| {how} | {name} | {wall:.1f} | {rate:,.0f} | {100 * rate / floor:.0f} % | {extra:.1f} |")
    for how, table in rows.items():
        walls, rates, extras = ([r[i] for r in table] for i in (1, 2, 3))
        print(
            f"\n{how}: {sum(walls):.1f} s for {len(table)} runs; steps/s min / median / max "
            f"{min(rates):,.0f} / {statistics.median(rates):,.0f} / {max(rates):,.0f} "
            f"({100 * statistics.median(rates) / floor:.0f} % of the floor); beyond the steps "
            f"median {statistics.median(extras):.1f} s a run"
        )
    print(f"the session: {started:.1f} s to start its processes, {session_total:.1f} s in all")


if __name__ == "__main__":
    main()
