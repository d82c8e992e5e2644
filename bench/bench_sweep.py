"""Benchmark: `imcic sweep` throughput, runs of the 20 s task per second.

Rows, each on configurations spread over the robustness map (every law, sensor, delay, model
error and payload), min / median / max over repeats, each with a fresh cache:
- floor: the plant alone (its compiled kernel in one compiled loop, the 20,000 steps of a run at
  the torques the run commanded), what a run would cost if sensors, controller, laws, set-up and
  analysis were free;
  every other row is also given as a fraction of it (the machine is a noisy shared VM: a ratio to
  a floor measured in the same minutes says more than a rate);
- single-run runner: `run_in_process` as the nodes' maths runs it, step by step in Python;
- compiled runner: `run_in_process(compiled=True)`, what `imcic sweep` runs (sim_node/compiled.py);
- Dask, 1 and 2 worker processes (LocalCluster, started before the clock runs): `run_all` with
  the compiled runner, a batch of configurations per task;
- the map: the robustness grid of `make sweep` (examples/sweep_robustness.yaml, 1,260 runs) through
  `imcic_ros.sweep.sweep` on a LocalCluster of 2 processes, cluster start-up, table and plots
  included; target <= 120 s per 1,000 runs.
Prints figures; asserts nothing. `python -m bench.bench_sweep [--repeats N] [--runs N]
[--map-repeats N] [--no-map] [--map-out DIR]` from the checkout.
"""

from __future__ import annotations

import argparse
import logging
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from numba import njit

from imcic_ros.paper import Experiment, run_in_process
from imcic_ros.sim.dynamics import rk4_period, stick_slip_period
from imcic_ros.sim.simulation import set_up
from imcic_ros.sweep import Axis, Configuration, ResultCache, configurations, read_grid, run_all, sweep
from imcic_ros.sweep.grid import swept_names
from sim_node.compiled import simulate_compiled

GRID = Path(__file__).resolve().parents[1] / "examples" / "sweep_robustness.yaml"
#: The heatmaps of `make sweep`.
HEATMAP = ("sim.payload_mass", "sim.sensors.encoder_resolution", "sim.actuator.delay_steps")


def _map_configs() -> tuple[list[Configuration], list[Axis]]:
    axes, runs = read_grid(GRID)
    return configurations(axes, runs, "realistic"), axes


def _sample(n: int) -> list[Configuration]:
    """n configurations spread evenly over the map."""
    configs, _ = _map_configs()
    step = len(configs) / n
    return [configs[int(i * step)] for i in range(n)]


def _stats(values: list[float]) -> str:
    return f"{min(values):.2f} / {statistics.median(values):.2f} / {max(values):.2f}"


def _repeat(repeats: int, runs: int, once: Callable[[], None]) -> list[float]:
    """runs/s of `once` (which makes `runs` runs), per repeat."""
    out = []
    for _ in range(repeats):
        start = time.perf_counter()
        once()
        out.append(runs / (time.perf_counter() - start))
    return out


@njit(cache=True)
def _plant_alone(c, stick_slip, x, taus, h, substeps):  # type: ignore[no-untyped-def]  # fmt: skip
    """The plant's kernel over the torques `taus` (n, 2) from the state x, in one compiled loop."""
    q1, q2, w1, w2 = x[0], x[1], x[2], x[3]
    for k in range(taus.shape[0]):
        if stick_slip:
            q1, q2, w1, w2 = stick_slip_period(c, q1, q2, w1, w2, taus[k, 0], taus[k, 1], h, substeps)
        else:
            q1, q2, w1, w2 = rk4_period(c, q1, q2, w1, w2, taus[k, 0], taus[k, 1], h, substeps)
    return q1 + q2 + w1 + w2


def floor(configs: list[Configuration], repeats: int) -> list[float]:
    """runs/s of the plant alone: each configuration's plant kernel stepped, in one compiled
    loop, through the torques its run commanded (found beforehand, not timed)."""
    jobs = []
    for c in configs:
        ctl, sim = c.values()
        try:
            run = simulate_compiled(ctl, sim)
        except Exception:  # a refused set has no plant to step
            continue
        plant = set_up(ctl, sim, None).world.plant
        stick = plant._kernel is stick_slip_period
        jobs.append(
            (
                plant._c,
                stick,
                np.array(plant._x),
                run.samples.tau.copy(),
                plant.params.period / plant.substeps,
                plant.substeps,
            )
        )

    def once() -> None:
        for job in jobs:
            _plant_alone(*job)

    once()  # compile
    return _repeat(repeats, len(jobs), once)


def in_process(configs: list[Configuration], repeats: int, compiled: bool) -> list[float]:
    """runs/s of run_in_process, one configuration after the other in this process."""
    exps = [Experiment("bench", "sweep", *c.values(), profile=c.profile) for c in configs]

    def once() -> None:
        for e in exps:
            try:
                run_in_process(e, compiled=compiled)
            except Exception:  # a refused set is a row too; its cost counts
                pass

    once()  # load the kernels
    return _repeat(repeats, len(exps), once)


def on_cluster(configs: list[Configuration], repeats: int, workers: int) -> list[float]:
    """runs/s through Dask on a LocalCluster of `workers` processes already up, each repeat
    with a fresh cache."""
    from distributed import LocalCluster

    with LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        silence_logs=logging.ERROR,
    ) as cluster:
        address = cluster.scheduler_address
        with tempfile.TemporaryDirectory() as tmp:  # warm-up: each worker loads the kernels
            run_all(configs[: 4 * workers], ResultCache(Path(tmp)), scheduler=address)

        def once() -> None:
            with tempfile.TemporaryDirectory() as tmp:
                run_all(configs, ResultCache(Path(tmp)), scheduler=address)

        return _repeat(repeats, len(configs), once)


def full_map(out: Path | None) -> tuple[int, float, int]:
    """(runs, wall s, failed) of the map on a LocalCluster of 2 processes, into `out` (which must
    hold no cache yet) or a temporary folder."""
    configs, axes = _map_configs()
    with tempfile.TemporaryDirectory() as tmp:
        folder = out or Path(tmp)
        if (folder / "cache").exists():
            raise SystemExit(f"{folder}/cache exists: the map would not be measured from scratch")
        start = time.perf_counter()
        swept, heads = swept_names(axes, []), swept_names(axes, [], heads=True)
        result = sweep(configs, folder, swept=swept, axes=heads, workers=2, heatmap_axes=HEATMAP)
        return len(configs), time.perf_counter() - start, result.failed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--runs", type=int, default=64, help="configurations per fast measurement (default 64)")
    parser.add_argument("--single-runs", type=int, default=6, help="configurations for the single-run runner")
    parser.add_argument("--map-repeats", type=int, default=3, help="times the whole map is run (default 3)")
    parser.add_argument("--no-map", action="store_true", help="skip the map")
    parser.add_argument("--map-out", type=Path, help="keep the first map's table, plots and cache in this folder")
    args = parser.parse_args()
    configs = _sample(args.runs)
    rows = [
        ("floor: the plant alone (compiled kernel), in-process", floor(configs, args.repeats)),
        ("single-run runner (Python loop), in-process", in_process(_sample(args.single_runs), args.repeats, False)),
        ("compiled runner, in-process (no Dask)", in_process(configs, args.repeats, True)),
        ("compiled, Dask LocalCluster, 1 worker process", on_cluster(configs, args.repeats, 1)),
        ("compiled, Dask LocalCluster, 2 worker processes", on_cluster(configs, args.repeats, 2)),
    ]
    base = statistics.median(rows[1][1])
    top = statistics.median(rows[0][1])
    print(f"## `imcic sweep` throughput: runs of the 20 s task from the map ({args.runs} configurations, the")
    print(f"single-run runner {args.single_runs}), min / median / max of {args.repeats} repeats\n")
    print("| how | runs/s | × single-run runner (median) | fraction of the floor (median) |")
    print("| --- | --- | --- | --- |")
    for name, values in rows:
        m = statistics.median(values)
        print(f"| {name} | {_stats(values)} | {m / base:.1f} | {m / top:.2f} |")
    if not args.no_map:
        walls = []
        for i in range(args.map_repeats):
            n, wall, failed = full_map(args.map_out if i == 0 else None)
            walls.append(wall)
        per_1000 = [1000 * w / n for w in walls]
        print(
            f"\nThe map: {n} runs ({failed} refused or failed) on a LocalCluster of 2 processes (start-up, table "
            f"and plots included), {args.map_repeats} times: {_stats(walls)} s, "
            f"{_stats([n / w for w in walls])} runs/s, {_stats(per_1000)} s per 1,000 runs (target <= 120 s)"
        )


if __name__ == "__main__":
    main()
