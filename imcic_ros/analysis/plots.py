"""Figures like the paper's Figs. 7–10, drawn with matplotlib (Agg, no display needed)."""

from __future__ import annotations

import gc
import multiprocessing
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.ticker import NullLocator

from imcic_ros.analysis import Report, Samples
from imcic_ros.core.laws import LAWS

__all__ = [
    "ENVELOPE_BUCKETS",
    "PAPER_FIGURES",
    "law_style",
    "line_envelope",
    "paper_figures",
    "run_figures",
    "save_figure",
]

FLOOR = 1e-4  # N: |σ| is drawn on a log axis; exact zeros are lifted to this floor


def law_style(law: str) -> dict[str, Any]:
    """The line colour and legend label of `law`: its class's `color` and `title`; a name the
    registry does not know (an old bag) is drawn in matplotlib's next colour under its name."""
    cls = LAWS.get(law)
    return {"color": cls.color, "label": cls.title} if cls else {"color": None, "label": law}


#: Buckets of `line_envelope`: about two per pixel column of a 6-inch axis at 110 dpi.
ENVELOPE_BUCKETS = 1500


def line_envelope(t: np.ndarray, y: np.ndarray, buckets: int = ENVELOPE_BUCKETS) -> tuple[np.ndarray, np.ndarray]:
    """The points of (t, y) a line plot needs at figure resolution: the lowest and the highest
    sample of each of `buckets` equal runs of samples, in time order (the tail that does not
    fill a bucket as it is). A 20 s run has 20,000 samples, 13 to a bucket: the drawing is the
    same (peaks and dips are kept), and a log axis draws in a third of the time."""
    n = len(t) // buckets * buckets
    if len(t) < 4 * buckets:
        return t, y
    tb, yb = t[:n].reshape(buckets, -1), y[:n].reshape(buckets, -1)
    lo, hi = yb.argmin(axis=1), yb.argmax(axis=1)
    first, second = np.minimum(lo, hi), np.maximum(lo, hi)
    rows = np.arange(buckets)
    tt = np.column_stack([tb[rows, first], tb[rows, second]]).ravel()
    yy = np.column_stack([yb[rows, first], yb[rows, second]]).ravel()
    return np.concatenate([tt, t[n:]]), np.concatenate([yy, y[n:]])


def _log_line(ax: Any, t: np.ndarray, y: np.ndarray, **style: Any) -> None:
    """|σ| on a log axis: its envelope (`line_envelope`), decades only (minor ticks on a log axis
    of many decades cost a second a figure and show nothing readable)."""
    ax.semilogy(*line_envelope(np.asarray(t), np.asarray(y)), **style)
    ax.yaxis.set_minor_locator(NullLocator())


def _contact_line(ax: Any, report: Report) -> None:
    if report.first_contact_s is not None:
        ax.axvline(report.first_contact_s, color="k", ls="--", lw=0.8)


#: The paper's figures, in two halves of about equal drawing time (for `paper_figures`' jobs).
PAPER_FIGURES = ("fig9_sigma.png", "fig7_paths.png", "fig10_impedance_sets.png", "fig8_force.png")
_HALVES = (PAPER_FIGURES[:2], PAPER_FIGURES[2:])

_forked: Sequence[tuple[Report, Samples]] = ()  # the results a forked worker of paper_figures draws


def paper_figures(out_dir: Path, results: Sequence[tuple[Report, Samples]], jobs: int = 2) -> dict[str, Path]:
    """Write fig7_paths, fig8_force, fig9_sigma and fig10_impedance_sets (PNG) into out_dir;
    with `jobs` > 1 in two forked processes, half the figures each (which inherit `results`
    instead of receiving a pickled copy): the same files in about half the time."""
    global _forked
    if jobs <= 1:
        return _draw(out_dir, results, set(PAPER_FIGURES))
    _forked = results
    # The children must not collect what they inherit: a process that has held ROS nodes (a test
    # process, a script) leaves objects whose finalisers touch the middleware's threads, which a
    # forked child does not have (a segfault in the child's garbage collection). gc.freeze puts
    # everything that exists now out of the collector's reach until unfreeze.
    gc.collect()
    gc.freeze()
    try:
        with ProcessPoolExecutor(max_workers=2, mp_context=multiprocessing.get_context("fork")) as pool:
            futures = [pool.submit(_draw_forked, out_dir, set(half)) for half in _HALVES]
            written: dict[str, Path] = {}
            for future in futures:
                written.update(future.result())
    finally:
        gc.unfreeze()
        _forked = ()
    return {name: written[name] for name in PAPER_FIGURES if name in written}


def _draw_forked(out_dir: Path, only: set[str]) -> dict[str, Path]:
    return _draw(out_dir, _forked, only)


def _draw(out_dir: Path, results: Sequence[tuple[Report, Samples]], only: set[str]) -> dict[str, Path]:
    """The paper figures named in `only`."""
    written: dict[str, Path] = {}
    # The figures show the four laws at their tuned gains; variants stay in the tables.
    laws = [(r, s) for r, s in results if r.group == "laws" and (r.name or "").startswith(f"{r.law}_payload")]
    payloads = sorted({r.payload_mass for r, _ in laws if r.payload_mass is not None})
    if laws and "fig7_paths.png" in only:
        fig, axes = plt.subplots(1, len(payloads), figsize=(6 * len(payloads), 5), squeeze=False)
        for ax, pl in zip(axes[0], payloads):
            first = True
            for r, s in laws:
                if r.payload_mass != pl:
                    continue
                if first:
                    ax.plot(s.xd[:, 0], s.xd[:, 1], "k--", lw=1, label="desired")
                    first = False
                ax.plot(s.x[:, 0], s.x[:, 1], lw=1.2, **law_style(r["law"]))
            ax.axhline(0.45, color="0.5", lw=3, alpha=0.5, label="wall (assumed y = 0.45 m)")
            ax.set(xlabel="x (m)", ylabel="y (m)", title=f"Fig. 7: x-y paths, payload {pl:g} kg", aspect="equal")
            ax.legend(fontsize=8)
        written["fig7_paths.png"] = save_figure(fig, out_dir / "fig7_paths.png")

    if laws and "fig8_force.png" in only:
        fig, axes = plt.subplots(len(payloads), 2, figsize=(12, 3.6 * len(payloads)), squeeze=False)
        for row, pl in zip(axes, payloads):
            for r, s in laws:
                if r.payload_mass != pl:
                    continue
                for ax in row:
                    ax.plot(s.t, s.f_ext[:, 1], lw=1, **law_style(r["law"]))
            contacts = [r.first_contact_s for r, _ in laws if r.payload_mass == pl and r.first_contact_s]
            if contacts:
                t_c = min(contacts)
                row[1].set_xlim(t_c - 0.05, t_c + 0.5)
            row[0].set(xlabel="t (s)", ylabel="F_e,y (N)", title=f"Fig. 8: contact force, payload {pl:g} kg")
            row[1].set(xlabel="t (s)", ylabel="F_e,y (N)", title="first 0.5 s of contact")
            row[0].legend(fontsize=8)
        written["fig8_force.png"] = save_figure(fig, out_dir / "fig8_force.png")

    if laws and "fig9_sigma.png" in only:
        fig, axes = plt.subplots(2, len(payloads), figsize=(6 * len(payloads), 7), squeeze=False, sharex=True)
        for col, pl in enumerate(payloads):
            for r, s in laws:
                if r.payload_mass != pl:
                    continue
                sig = np.maximum(np.abs(s.sigma(r.impedance)), FLOOR)
                for axis in range(2):
                    ax = axes[axis][col]
                    _log_line(ax, s.t, sig[:, axis], lw=0.8, **law_style(r["law"]))
                    _contact_line(ax, r)
            for axis, name in enumerate("xy"):
                axes[axis][col].set(ylabel=f"|σ_{name}| (N)", title=f"Fig. 9: |σ_{name}|, payload {pl:g} kg")
            axes[1][col].set_xlabel("t (s)")
            axes[0][col].legend(fontsize=8)
        written["fig9_sigma.png"] = save_figure(fig, out_dir / "fig9_sigma.png")

    imp = [(r, s) for r, s in results if r.group == "impedance"]
    if imp and "fig10_impedance_sets.png" in only:
        fig, axes = plt.subplots(2, 2, figsize=(12, 7), squeeze=False, sharex=True, sharey=True)
        for ax, (r, s) in zip(axes.flat, imp):
            sig = np.maximum(np.abs(s.sigma(r.impedance)), FLOOR)
            _log_line(ax, s.t, sig[:, 0], lw=0.8, label="|σ_x|")
            _log_line(ax, s.t, sig[:, 1], lw=0.8, label="|σ_y|")
            _contact_line(ax, r)
            md, bd, kd = (float(v[0]) for v in (r.impedance.mass, r.impedance.damping, r.impedance.stiffness))
            ax.set(
                title=f"({(r.name or '?')[-1]}) Md={md:g}, Bd={bd:g}, Kd={kd:g}",
                ylabel="N",
            )
            ax.legend(fontsize=8)
        for ax in axes[-1]:
            ax.set_xlabel("t (s)")
        fig.suptitle("Fig. 10: impedance error of the proposed law under four impedance sets")
        written["fig10_impedance_sets.png"] = save_figure(fig, out_dir / "fig10_impedance_sets.png")
    return written


def _name(r: Report) -> str | None:
    """A run's legend entry: its name, else its law."""
    return r.name if r.name is not None else r.law


def save_figure(fig: Any, path: Path) -> Path:
    """`fig` laid out and written to `path` (PNG, 110 dpi), then closed."""
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def run_figures(out_dir: Path, results: Sequence[tuple[Report, Samples]]) -> dict[str, Path]:
    """For any runs (e.g. the segments of recorded bags): x-y paths, F_e,y and |σ| per axis
    over time, one line per run: paths.png, force.png, sigma.png."""
    out_dir.mkdir(parents=True, exist_ok=True)
    written: dict[str, Path] = {}
    fig, ax = plt.subplots(figsize=(6, 5))
    for r, s in results:
        ax.plot(s.x[:, 0], s.x[:, 1], lw=1.2, label=_name(r))
        ax.plot(s.xd[:, 0], s.xd[:, 1], "k--", lw=0.6)
    ax.set(xlabel="x (m)", ylabel="y (m)", title="x-y paths (dashed: desired)", aspect="equal")
    ax.legend(fontsize=8)
    written["paths.png"] = save_figure(fig, out_dir / "paths.png")
    fig, ax = plt.subplots(figsize=(9, 3.6))
    for r, s in results:
        ax.plot(s.t, s.f_ext[:, 1], lw=1, label=_name(r))
    ax.set(xlabel="t (s)", ylabel="F_e,y (N)", title="contact force")
    ax.legend(fontsize=8)
    written["force.png"] = save_figure(fig, out_dir / "force.png")
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for r, s in results:
        sig = np.maximum(np.abs(s.sigma(r.impedance)), FLOOR)
        for axis in range(2):
            _log_line(axes[axis], s.t, sig[:, axis], lw=0.8, label=_name(r))
            _contact_line(axes[axis], r)
    for axis, name in enumerate("xy"):
        axes[axis].set(ylabel=f"|σ_{name}| (N)")
    axes[1].set_xlabel("t (s)")
    axes[0].legend(fontsize=8)
    written["sigma.png"] = save_figure(fig, out_dir / "sigma.png")
    return written
