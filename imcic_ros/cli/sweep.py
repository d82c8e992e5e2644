"""`imcic sweep`: many configurations in-process on Dask, one table of their reports, maps."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from imcic_ros.cli.common import progress
from imcic_ros.core.profiles import EXPERIMENT_PROFILES

__all__ = ["add_parsers"]

EPILOG = """\
grid file (YAML, the parameter-file shape, each value a list of the values to try):
  imcic_controller:
    law: [imc_tde, pb_ic]
    tde.mbar: [[1.5, 1.5], [2.485, 2.485]]   # an array parameter: a list of lists
  imcic_sim:
    payload_mass: [0.0, 3.0, 6.0]
  together:                                  # optional: parameters that change in step, one axis
    - imcic_sim:
        sensors.encoder_resolution: [0, 1048576, 131072]
        sensors.velocity: [ideal, difference, difference]
The cross product of the axes is the sweep (2 x 2 x 3 x 3 = 36 runs here). A YAML list instead
is a design of single runs, one mapping per run (crossed with any --set axes):
  - {imcic_controller: {law: pb_ic}, imcic_sim: {payload_mass: 6.0}}

output in OUT: runs.parquet and runs.csv (one row per run: every parameter of both nodes as
controller.NAME / sim.NAME, arrays as NAME[0], NAME[1]; every report figure; `error`, null or why
the run was refused or failed), summary.md, heatmap_*.png and curves_*.png, and cache/ (one
result per configuration hash and package version: a sweep run again, interrupted or grown,
runs only what is missing).

examples:
  imcic sweep --grid examples/sweep_robustness.yaml --out results/sweep
  imcic sweep --set controller:law=[pb_ic,imc_tde] --set sim:payload_mass=[0,5,10] --duration 8 --out /tmp/s
  imcic sweep --grid grid.yaml --out big --scheduler tcp://10.0.0.5:8786
"""


def _cmd_sweep(args: argparse.Namespace) -> int:
    from imcic_ros.errors import SweepError
    from imcic_ros.sweep import axis_from_assignment, configurations, read_grid, series_names, sweep, swept_names

    axes, runs = read_grid(Path(args.grid)) if args.grid else ([], [])
    extra = [axis_from_assignment(text) for text in args.set]
    given = {n for axis in extra for n in axis.names}
    axes = [a for a in axes if not set(a.names) <= given] + extra  # --set replaces the grid's axis
    if not axes and not runs:
        raise SweepError("nothing to sweep: give --grid FILE and/or --set NODE:NAME=[VALUES]")
    configs = configurations(axes, runs, args.profile, args.duration)
    heatmap = [_column(c) for c in args.heatmap] if args.heatmap else None
    where = args.scheduler or f"a LocalCluster of {args.workers or 'all the'} worker processes"
    print(f"imcic sweep: {len(configs)} runs under the {args.profile} profile on {where}", file=sys.stderr)
    update, close = progress("sweep", not args.quiet)
    try:
        result = sweep(
            configs,
            Path(args.out),
            swept=swept_names(axes, runs),
            axes=swept_names(axes, runs, heads=True),
            series=series_names(axes, runs),
            scheduler=args.scheduler,
            workers=args.workers,
            progress=update,
            plots=not args.no_plots,
            heatmap_axes=heatmap,
        )
    finally:
        close()
    print(
        f"{result.table.num_rows} runs ({result.ran} run now, {result.cached} from the cache, "
        f"{result.failed} failed or refused) in {result.elapsed_s:.1f} s; "
        f"wrote {', '.join(sorted(str(p) for p in result.written.values()))}"
    )
    return 0


def _column(text: str) -> str:
    """sim:payload_mass, sim.payload_mass or a table column → the table column."""
    from imcic_ros.sweep import column_of

    node, sep, name = text.replace(":", ".", 1).partition(".")
    if sep and node in ("sim", "controller"):
        try:
            return column_of(node, name)
        except KeyError:
            pass
    return text


def add_parsers(sub: Any) -> None:
    """`imcic sweep`."""
    p = sub.add_parser(
        "sweep",
        help="run a grid of configurations in-process on Dask: one table of reports, a summary, heatmaps",
        description="Run every configuration of a grid with the in-process runner (the nodes' maths) on a Dask "
        "cluster, cached by configuration, and write one tidy table of the reports, a summary and plots.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--grid", metavar="FILE", help="the grid (or list design) as YAML; see below")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NODE:NAME=[VALUES]",
        help="one more axis, NODE controller or sim (or the node name), VALUES YAML, e.g. sim:payload_mass=[0, 6] "
        "or controller:tde.mbar=[[1.5, 1.5], [2.0, 2.0]]; a single value sets the parameter in every run; "
        "it replaces the grid's axis of that parameter",
    )
    p.add_argument(
        "--profile",
        choices=EXPERIMENT_PROFILES,
        default="paper",
        help="the base every run starts from (imcic_ros/core/profiles.py; default: paper)",
    )
    p.add_argument("--duration", type=float, metavar="S", help="sim time per run, s (default: the profile's, 20 s)")
    p.add_argument("--out", required=True, metavar="DIR", help="the output folder (its cache/ is reused)")
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="a running Dask scheduler, e.g. tcp://host:8786, whose workers have this imcic_ros installed "
        "(default: a LocalCluster on this machine)",
    )
    p.add_argument(
        "--workers", type=int, metavar="N", help="processes of the LocalCluster (default: this machine's cores)"
    )
    p.add_argument(
        "--heatmap",
        nargs="+",
        metavar="PARAM",
        help="the heatmaps' x, y and optional facet parameters, e.g. sim:payload_mass sim:sensors.encoder_resolution "
        "sim:actuator.delay_steps (default: the first swept ones; an axis of `together` is named by its first)",
    )
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_sweep)
