"""Benchmark: `imcic sweep` throughput, runs of the 20 s task per second (issue 12).

- single run: the in-process runner and the analysis of one configuration, no Dask;
- Dask, 1 and 2 workers as threads of one process (a LocalCluster with processes=False: the
  runner is pure Python, so the second thread shows what the GIL leaves), and a LocalCluster of
  2 worker processes (the default of `imcic sweep` on this machine), each on the same
  configurations, the cluster started before the clock runs;
- the 1,000-run map: the robustness grid of `make sweep` (examples/sweep_robustness.yaml,
  4 x 7 x 3 x 3 x 4 = 1,008 runs) through `imcic_ros.sweep.sweep` on a LocalCluster of 2
  processes, cluster start-up, table and plots included; target (issue 12) <= 2 min per 1,000 runs.
Every figure is measured with a fresh cache (`--map-out DIR` keeps the map's, e.g. results/sweep,
which `make sweep` then finds complete). Prints figures; asserts nothing.
`python -m bench.bench_sweep [--repeats N] [--runs N] [--no-map] [--map-out DIR]` from the checkout.
"""

from __future__ import annotations

import argparse
import logging
import statistics
import tempfile
import time
from pathlib import Path

from imcic_ros.sweep import (
    Axis,
    Configuration,
    ResultCache,
    configurations,
    read_grid,
    run_all,
    run_configuration,
    sweep,
)
from imcic_ros.sweep.grid import swept_names

GRID = Path(__file__).resolve().parents[1] / "examples" / "sweep_robustness.yaml"
#: The heatmaps of `make sweep`.
HEATMAP = ("sim.payload_mass", "sim.sensors.encoder_resolution", "sim.actuator.delay_steps")


def _map_configs() -> tuple[list[Configuration], list[Axis]]:
    axes, runs = read_grid(GRID)
    return configurations(axes, runs, "realistic"), axes


def _sample(n: int) -> list[Configuration]:
    """n configurations spread evenly over the map (every law, sensor, delay and model error)."""
    configs, _ = _map_configs()
    step = len(configs) / n
    return [configs[int(i * step)] for i in range(n)]


def _stats(values: list[float]) -> str:
    return f"{min(values):.2f} / {statistics.median(values):.2f} / {max(values):.2f}"


def single(configs: list[Configuration], repeats: int) -> tuple[list[float], list[float]]:
    """(runs/s, CPU s per run) of the configurations one after the other in this process, per
    repeat."""
    run_configuration(configs[0])  # load the numba kernels once
    out, cpu = [], []
    for _ in range(repeats):
        start = time.perf_counter()
        cpu.extend(run_configuration(c)["cpu_s"] for c in configs)
        out.append(len(configs) / (time.perf_counter() - start))
    return out, cpu


def on_cluster(
    configs: list[Configuration], repeats: int, processes: bool, workers: int
) -> tuple[list[float], list[float]]:
    """(runs/s, CPU s per run) through Dask on a LocalCluster already up, each repeat with a
    fresh cache."""
    from distributed import LocalCluster

    with LocalCluster(
        n_workers=workers if processes else 1,
        threads_per_worker=1 if processes else workers,
        processes=processes,
        protocol="tcp",  # threads too: the sweep connects to the cluster by its address
        host="127.0.0.1",
        dashboard_address=None,
        silence_logs=logging.ERROR,
    ) as cluster:
        address = cluster.scheduler_address
        with tempfile.TemporaryDirectory() as tmp:  # warm-up: each worker loads the kernels
            run_all(configs[: 2 * workers], ResultCache(Path(tmp)), scheduler=address)
        out, cpu = [], []
        for _ in range(repeats):
            with tempfile.TemporaryDirectory() as tmp:
                start = time.perf_counter()
                outcome = run_all(configs, ResultCache(Path(tmp)), scheduler=address)
                out.append(len(configs) / (time.perf_counter() - start))
                cpu.extend(r["cpu_s"] for r in outcome.results)
        return out, cpu


def full_map(out: Path | None) -> tuple[int, float, int]:
    """(runs, wall s, failed) of the 1,008-run map on a LocalCluster of 2 processes, into `out`
    (which must hold no cache yet) or a temporary folder."""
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
    parser.add_argument("--runs", type=int, default=16, help="configurations per measurement (default 16)")
    parser.add_argument("--no-map", action="store_true", help="skip the 1,000-run map")
    parser.add_argument("--map-out", type=Path, help="keep the map's table, plots and cache in this folder")
    args = parser.parse_args()
    configs = _sample(args.runs)
    rows = [("single run, in-process (no Dask)", single(configs, args.repeats))]
    rows.append(("Dask, 1 worker (thread)", on_cluster(configs, args.repeats, processes=False, workers=1)))
    rows.append(("Dask, 2 workers (threads of one process)", on_cluster(configs, args.repeats, False, 2)))
    rows.append(("Dask LocalCluster, 2 worker processes", on_cluster(configs, args.repeats, True, 2)))
    base = statistics.median(rows[0][1][0])
    print(f"## `imcic sweep` throughput: {args.runs} runs of the 20 s task from the map, min / median / max of")
    print(f"{args.repeats} repeats (each with a fresh cache); CPU s per run: median of the runs' thread CPU time\n")
    print("| how | runs/s | × single run (median) | CPU s per run | runs/s with whole cores (processes / CPU s) |")
    print("| --- | --- | --- | --- | --- |")
    for (name, (values, cpu)), n in zip(rows, (1, 1, 1, 2)):  # threads share the GIL: one runs
        c = statistics.median(cpu)
        print(f"| {name} | {_stats(values)} | {statistics.median(values) / base:.2f} | {c:.3f} | {n / c:.2f} |")
    if not args.no_map:
        n, wall, failed = full_map(args.map_out)
        print(
            f"\n1,000-run map: {n} runs ({failed} refused or failed) in {wall:.1f} s on a LocalCluster of 2 processes "
            f"(start-up, table and plots included): {n / wall:.2f} runs/s, {1000 * wall / n:.1f} s per 1,000 runs "
            "(target <= 120 s)"
        )


if __name__ == "__main__":
    main()
