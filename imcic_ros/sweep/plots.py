"""The figures of a sweep, from its table: heatmaps per law and curves against each swept parameter.

- `heatmap_<figure>.png`: one column of panels per law, one row per value of a third swept
  parameter (if any); each cell the worst (largest) value of the figure over the parameters
  not on the panel's axes, written in the cell; grey where every run of the cell failed or
  never touched the wall (σ in contact then has no value).
- `curves_<figure>.png`: one panel per swept parameter, one line per law: the median over the
  other parameters, the band from the best to the worst.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import LogNorm, Normalize

from imcic_ros.analysis.plots import law_style
from imcic_ros.sweep.table import KEY_FIGURES, series_of, sweep_meta

__all__ = ["axis_label", "sweep_figures", "tick_label"]

#: Figures drawn: (column, file stem, log scale); their labels are the table's KEY_FIGURES.
PLOTTED: tuple[tuple[str, str, bool], ...] = (
    ("contact_lost_s", "contact_lost", False),
    ("sigma_true.contact.rms.norm", "sigma_true_contact_rms", True),
)


def tick_label(column: str, value: Any) -> str:
    """A swept value as a person reads it: encoder counts as bits, 0 as ideal."""
    if value is None:
        return "–"
    if column.endswith("encoder_resolution"):
        v = int(value)
        return "ideal" if v == 0 else f"{math.log2(v):g} bit" if v & (v - 1) == 0 else f"{v} counts"
    if isinstance(value, float):
        return f"{value:.3g}"
    return str(value)


def axis_label(column: str) -> str:
    """A column's axis label: the parameter's name (without the node), and a unit where known."""
    names = {
        "sim.payload_mass": "payload, kg",
        "sim.sensors.encoder_resolution": "encoder",
        "sim.actuator.delay_steps": "actuation delay, periods",
        "sim.sensors.delay_steps": "measurement delay, periods",
        "model_mass_error_pct": "model mass error, %",
    }
    return names.get(column, column.split(".", 1)[-1])


def _values(col: Sequence[Any], name: str = "") -> list[Any]:
    """The distinct values of a column in order; encoders from ideal (0) to the coarsest."""
    if name.endswith("encoder_resolution"):
        return sorted({v for v in col if v is not None}, key=lambda v: (v != 0, -v))
    return sorted({v for v in col if v is not None}, key=lambda v: (isinstance(v, str), v))


def _worst(vals: list[float]) -> float:
    finite = [v for v in vals if v is not None and math.isfinite(v)]
    return max(finite) if finite else math.nan


_VARIANT_COLORS = ("tab:olive", "tab:cyan", "tab:pink", "tab:brown", "tab:gray")


def _style(series: str, laws: Sequence[str]) -> dict[str, Any]:
    """A line's colour and label: its law's (`law_style`) for the first series of each law, a
    colour of its own for the law's variants."""
    law, _, rest = series.partition(", ")
    style = law_style(law)
    first = next(s for s in laws if s.partition(", ")[0] == law)
    if rest:
        style = {**style, "label": f"{style['label']}, {rest}"}
    if series != first:
        variants = [s for s in laws if s.partition(", ")[0] == law and s != first]
        style["color"] = _VARIANT_COLORS[variants.index(series) % len(_VARIANT_COLORS)]
    return style


def _numeric_axes(d: dict[str, list[Any]], swept: Sequence[str]) -> list[str]:
    out = []
    for col in swept:
        if col == "controller.law" or col not in d:
            continue
        vals = _values(d[col])
        if len(vals) > 1 and all(isinstance(v, (int, float)) for v in vals):
            out.append(col)
    return out


def sweep_figures(table: Any, out_dir: Path, heatmap_axes: Sequence[str] | None = None) -> dict[str, Path]:
    """Write the heatmaps and the curves of `table` into `out_dir`; `heatmap_axes` = (x, y[,
    facet]) columns (default: the first swept numeric columns)."""
    d = table.to_pydict()
    meta = sweep_meta(table)
    heads = meta.get("axes", meta.get("swept", []))
    numeric = _numeric_axes(d, [c for c in heads if not c.startswith("controller.model.link_masses")])
    d["series"] = series_of(d, meta)
    laws = list(dict.fromkeys(d["series"]))
    written: dict[str, Path] = {}
    out_dir.mkdir(parents=True, exist_ok=True)
    axes = list(heatmap_axes) if heatmap_axes else numeric[:3]
    labels = dict(KEY_FIGURES)
    for col, stem, log in PLOTTED:
        figure = (col, labels[col], log)
        if len(axes) >= 2:
            path = out_dir / f"heatmap_{stem}.png"
            others = [c for c in numeric if c not in axes]
            written[path.name] = _heatmaps(d, laws, (axes, others), figure, path)
        if numeric:
            path = out_dir / f"curves_{stem}.png"
            written[path.name] = _curves(d, laws, numeric, figure, path)
    return written


def _heatmaps(
    d: dict[str, list[Any]],
    laws: list[str],
    axes_others: tuple[Sequence[str], Sequence[str]],
    figure: tuple[str, str, bool],
    path: Path,
) -> Path:
    """The heatmaps of figure (column, label, log scale) over axes (x, y[, facet]), the worst
    over the `others`, into `path`."""
    (axes, others), (col, label, log) = axes_others, figure
    x_col, y_col = axes[0], axes[1]
    facet = axes[2] if len(axes) > 2 else None
    xs, ys = _values(d[x_col], x_col), _values(d[y_col], y_col)
    fs = _values(d[facet], facet) if facet else [None]
    n = len(d[col])
    grids = {}
    for law in laws:
        for f in fs:
            grid = np.full((len(ys), len(xs)), np.nan)
            for iy, yv in enumerate(ys):
                for ix, xv in enumerate(xs):
                    vals = [
                        d[col][i]
                        for i in range(n)
                        if d["series"][i] == law
                        and d[x_col][i] == xv
                        and d[y_col][i] == yv
                        and (facet is None or d[facet][i] == f)
                    ]
                    grid[iy, ix] = _worst(vals)
            grids[(law, f)] = grid
    finite = np.concatenate([g[np.isfinite(g)] for g in grids.values()]) if grids else np.array([])
    if log:
        pos = finite[finite > 0]
        lo, hi = (float(pos.min()), float(pos.max())) if len(pos) else (1e-3, 1.0)
        norm: Any = LogNorm(vmin=lo, vmax=max(hi, lo * 10))
    else:
        norm = Normalize(vmin=0.0, vmax=float(finite.max()) if len(finite) and finite.max() > 0 else 1.0)
    cmap = plt.get_cmap("magma_r").with_extremes(bad="0.85")
    fig, panels = plt.subplots(
        len(fs),
        len(laws),
        figsize=(max(2.9, 0.5 * len(xs) + 0.6) * len(laws) + 1.2, max(2.4, 0.32 * len(ys) + 1.4) * len(fs) + 0.9),
        squeeze=False,
        sharex=True,
        sharey=True,
    )
    image = None
    for r, f in enumerate(fs):
        for c, law in enumerate(laws):
            ax = panels[r][c]
            grid = grids[(law, f)]
            shown = np.where(np.isnan(grid) | (grid > 0), grid, norm.vmin) if log else grid
            image = ax.imshow(np.ma.masked_invalid(shown), origin="lower", aspect="auto", cmap=cmap, norm=norm)
            for iy in range(len(ys)):
                for ix in range(len(xs)):
                    v = grid[iy, ix]
                    text = "–" if not math.isfinite(v) else f"{v:.2g}" if abs(v) < 100 else f"{v:.0f}"
                    dark = math.isfinite(v) and norm(max(v, norm.vmin) if log else v) > 0.55
                    ax.text(ix, iy, text, ha="center", va="center", fontsize=7, color="w" if dark else "k")
            ax.set_xticks(range(len(xs)), [tick_label(x_col, v) for v in xs], fontsize=7)
            ax.set_yticks(range(len(ys)), [tick_label(y_col, v) for v in ys], fontsize=7)
            if r == 0:  # the label on two lines: the panels are narrow
                ax.set_title(_style(law, laws)["label"].replace(", ", ",\n", 1), fontsize=9)
            if r == len(fs) - 1:
                ax.set_xlabel(axis_label(x_col), fontsize=8)
            if c == 0:
                prefix = f"{axis_label(facet)} = {tick_label(facet, f)}\n" if facet else ""
                ax.set_ylabel(prefix + axis_label(y_col), fontsize=8)
    worst = f"; worst over {', '.join(axis_label(o) for o in others)}" if others else ""
    fig.suptitle(f"{label}{worst} (grey: no value: failed, or no contact)", fontsize=10)
    if image is not None:
        fig.colorbar(image, ax=panels, shrink=0.8, label=label)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def _curves(
    d: dict[str, list[Any]], laws: list[str], numeric: Sequence[str], figure: tuple[str, str, bool], path: Path
) -> Path:
    """The curves of figure (column, label, log scale) against each column of `numeric`, into `path`."""
    col, label, log = figure
    n = len(d[col])
    cols = min(3, len(numeric))
    rows = -(-len(numeric) // cols)
    fig, panels = plt.subplots(rows, cols, figsize=(4.4 * cols, 3.4 * rows + 0.8), squeeze=False, sharey=True)
    for ax in panels.flat[len(numeric) :]:
        ax.set_visible(False)
    for ax, x_col in zip(panels.flat, numeric):
        xs = _values(d[x_col], x_col)
        pos = list(range(len(xs)))
        for law in laws:
            med, lo, hi = [], [], []
            for xv in xs:
                vals = [
                    v for i in range(n) if d["series"][i] == law and d[x_col][i] == xv and (v := d[col][i]) is not None
                ]
                vals = [v for v in vals if math.isfinite(v)]
                med.append(float(np.median(vals)) if vals else math.nan)
                lo.append(min(vals) if vals else math.nan)
                hi.append(max(vals) if vals else math.nan)
            style = _style(law, laws)
            ax.plot(pos, med, marker="o", ms=3, lw=1.4, **style)
            ax.fill_between(pos, lo, hi, color=style["color"], alpha=0.12)
        ax.set_xticks(pos, [tick_label(x_col, v) for v in xs], fontsize=8)
        ax.set_xlabel(axis_label(x_col))
        if log and any(v is not None and v > 0 for v in d[col]):
            ax.set_yscale("log")
        ax.grid(alpha=0.3)
    for row in panels:
        row[0].set_ylabel(label)
    handles, names = panels.flat[0].get_legend_handles_labels()
    fig.legend(handles, names, loc="lower center", ncol=min(len(names), 5), fontsize=8, frameon=False)
    fig.suptitle(f"{label}: median over the other swept parameters, band from best to worst", fontsize=10)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
