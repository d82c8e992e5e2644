"""Parameter sweeps over the scenario (`imcic sweep`): many configurations of both nodes run with
the in-process runner on Dask, one tidy table of their reports, a summary and robustness maps.

grid.py   the configurations: a grid file (cross product), `--set` axes, a list design, a profile
run.py    running them on a Dask cluster (LocalCluster or a scheduler's address), each once, with
          the compiled runner, a batch per Dask task
cache.py  the results on disk by configuration hash, so an interrupted sweep resumes
table.py  the table (runs.parquet, runs.csv) and summary.md
plots.py  heatmaps per law and curves against each swept parameter
"""

from __future__ import annotations

from imcic_ros.sweep.cache import ResultCache, package_salt
from imcic_ros.sweep.grid import (
    Axis,
    Configuration,
    axis_from_assignment,
    configurations,
    read_grid,
    series_names,
    swept_names,
)
from imcic_ros.sweep.run import SweepResult, run_all, run_batch, run_configuration, sweep
from imcic_ros.sweep.table import build_table, column_of, read_table, summary_markdown

__all__ = [
    "Axis",
    "Configuration",
    "ResultCache",
    "SweepResult",
    "axis_from_assignment",
    "build_table",
    "column_of",
    "configurations",
    "package_salt",
    "read_grid",
    "read_table",
    "run_all",
    "run_batch",
    "run_configuration",
    "series_names",
    "summary_markdown",
    "sweep",
    "swept_names",
]
