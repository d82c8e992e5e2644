"""The paper's results folder: `paper.json` ({"runs": [...]}, docs/interface.md's keys),
`paper.md` (the tables beside the paper's figures) and `fig7_paths.png` …
`fig10_impedance_sets.png`. The same writer serves the offline runs and the runs recorded
through ROS."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from imcic_ros.analysis import Report, Samples
from imcic_ros.analysis.tables import paper_tables
from imcic_ros.errors import ImcicError
from imcic_ros.paper.definitions import PAPER_FIGURES

__all__ = ["markdown", "read_json", "write_json", "write_results"]


def markdown(reports: Sequence[Report]) -> str:
    """The results as Markdown (`analysis.tables.paper_tables`) beside PAPER_FIGURES."""
    return paper_tables(reports, PAPER_FIGURES)


def write_json(path: Path, reports: Sequence[Report]) -> Path:
    """{"runs": [each report's `to_json()`], "paper": PAPER_FIGURES} into `path`."""
    path.parent.mkdir(parents=True, exist_ok=True)
    runs = [r.to_json() for r in reports]
    path.write_text(json.dumps({"runs": runs, "paper": PAPER_FIGURES}, indent=2, default=_json_default) + "\n")
    return path


def read_json(path: Path) -> list[Report]:
    """The reports of a file that `write_json` wrote (paper.json)."""
    try:
        runs = json.loads(path.read_text())["runs"]
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise ImcicError(f'{path} is not a paper.json with its reports under "runs": {err}') from err
    return [Report.from_json(r) for r in runs]


def write_results(
    out_dir: Path, results: Sequence[tuple[Report, Samples]], json_path: Path | None = None, plots: bool = True
) -> dict[str, Path]:
    """Write paper.json, paper.md and the figures into `out_dir`; returns what was written."""
    out_dir.mkdir(parents=True, exist_ok=True)
    reports = [r for r, _ in results]
    written: dict[str, Path] = {}
    for path in {out_dir / "paper.json", *([json_path] if json_path else [])}:
        written[str(path)] = write_json(path, reports)
    md = out_dir / "paper.md"
    md.write_text(markdown(reports))
    written["paper.md"] = md
    if plots:
        from imcic_ros.analysis.plots import paper_figures

        written.update(paper_figures(out_dir, results))
    return written


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"{type(o).__name__} is not JSON serialisable")
