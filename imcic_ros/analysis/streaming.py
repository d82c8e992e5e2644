"""The report of `analysis.report.analyze` over samples that arrive in blocks, in time order,
without holding them: the memory is that of one block, whatever the length of the run.

The figures are those of `analyze` on all the samples at once, bit for bit: ẍ by the same
second-order differences as `np.gradient` (its non-uniform formula, which is the one it takes
for recorded stamps; a run whose sample times turn out exactly uniform raises `NotStreamable`,
and its caller analyses it at once instead), sums of σ² in the order `np.mean` adds them
(row after row), the median sample period from a count of the distinct periods, and the phases
from the first contact, which a run in time order meets before any sample it decides. A run
that fits in one block is handed to `analyze` itself.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from imcic_ros.analysis.phases import (
    DEFAULT_TASK_WINDOWS,
    IMPACT_WINDOW_S,
    PHASES,
    TaskWindows,
    contact_intervals,
    phase_intervals,
)
from imcic_ros.analysis.report import ByPhase, PhaseStats, Report, analyze, saturated_count
from imcic_ros.core.impedance import Impedance, impedance_error
from imcic_ros.core.samples import Samples
from imcic_ros.errors import AnalysisError

__all__ = ["BLOCK", "Block", "NotStreamable", "StreamingAnalysis", "counted_median", "nonuniform_gradient"]

BLOCK = 65_536  # samples analysed at a time (~10 MB of arrays)
Array = NDArray[np.float64]


class NotStreamable(AnalysisError):
    """The samples cannot be analysed block by block with `analyze`'s figures (exactly uniform
    sample times): analyse them at once."""


class Block(NamedTuple):
    """Consecutive samples of a run: the fields of `Samples` (truth (0, 2) when there is none)."""

    t: Array
    x: Array
    dx: Array
    f_ext: Array
    xd: Array
    dxd: Array
    ddxd: Array
    tau: Array
    x_true: Array
    dx_true: Array
    f_true: Array


def _join(blocks: list[Block]) -> Block:
    return Block(*(np.concatenate(parts) for parts in zip(*blocks)))


def _rows(b: Block, sel: slice) -> Block:
    return Block(*(a[sel] if len(a) else a for a in b))


def nonuniform_gradient(f: Array, t: Array) -> Array:
    """np.gradient(f, t, axis=0, edge_order=2) with its formula for non-uniform spacing."""
    h = np.diff(t)
    out = np.empty_like(f)
    dx1, dx2 = h[0:-1, None], h[1:, None]
    a = -(dx2) / (dx1 * (dx1 + dx2))
    b = (dx2 - dx1) / (dx1 * dx2)
    c = dx1 / (dx2 * (dx1 + dx2))
    out[1:-1] = a * f[:-2] + b * f[1:-1] + c * f[2:]
    d1, d2 = h[0], h[1]
    out[0] = -(2.0 * d1 + d2) / (d1 * (d1 + d2)) * f[0] + (d1 + d2) / (d1 * d2) * f[1] + -d1 / (d2 * (d1 + d2)) * f[2]
    d1, d2 = h[-2], h[-1]
    out[-1] = (
        d2 / (d1 * (d1 + d2)) * f[-3] + -(d2 + d1) / (d1 * d2) * f[-2] + (2.0 * d2 + d1) / (d2 * (d1 + d2)) * f[-1]
    )
    return out


class _Stats:
    """|σ| of one phase: Σσ² row after row (as np.mean adds them), max |σ|, count."""

    def __init__(self, finite_only: bool = False) -> None:
        self.finite_only = finite_only
        self.total = np.zeros((1, 2))
        self.max: Array | None = None
        self.n = 0

    def add(self, sig: Array) -> None:
        if self.finite_only:
            sig = sig[np.all(np.isfinite(sig), axis=1)]
        if not len(sig):
            return
        self.total = np.sum(np.concatenate([self.total, sig**2]), axis=0, keepdims=True)
        mx = np.max(np.abs(sig), axis=0)
        self.max = mx if self.max is None else np.max(np.stack([self.max, mx]), axis=0)
        self.n += len(sig)

    def result(self) -> PhaseStats:
        if self.max is None:
            return PhaseStats()
        rms = np.sqrt(self.total[0] / self.n)
        return PhaseStats((float(rms[0]), float(rms[1])), (float(self.max[0]), float(self.max[1])))


class StreamingAnalysis:
    """`analyze(samples, impedance, contact_threshold=..., windows=..., effort_limit=...)` of
    samples given block by block (`add`, in time order), then `report()`. `truth`: the samples
    carry x_true, dx_true, f_true (NaN rows where a sample has none), as `Samples.has_truth`;
    `block`: samples analysed at a time (default BLOCK)."""

    def __init__(
        self,
        impedance: Impedance,
        *,
        contact_threshold: float = 0.0,
        windows: TaskWindows | None = DEFAULT_TASK_WINDOWS,
        truth: bool = False,
        block: int | None = None,
        effort_limit: float | Sequence[float] | None = None,
    ) -> None:
        self.impedance, self.threshold, self.windows, self.truth = impedance, contact_threshold, windows, truth
        self.effort_limit = effort_limit
        self.block = max(4, BLOCK if block is None else block)
        self._held: list[Block] = []  # samples not analysed yet
        self._held_n = 0
        self._context: Block | None = None  # the last two samples analysed (for ẍ of the next)
        self._streamed = False
        self.n = 0
        self.t0: float | None = None
        self.t_last = 0.0
        self._periods: Counter[float] = Counter()
        self._uniform: float | None = None  # the one period so far, None once there are two
        self._contact_t: float | None = None  # the first contact's time
        self._sigma = {p: _Stats() for p in PHASES}
        self._sigma_true = {p: _Stats(finite_only=True) for p in PHASES}
        self._dev_max: np.float64 | None = None
        self._impact_max: np.float64 | None = None
        self._lost = 0
        self._any_slide = False
        self._intervals: list[tuple[float, float]] = []
        self._open: tuple[float, float] | None = None  # a contact interval still running
        self._tau_max: Array | None = None
        self._saturated: int | None = None

    def add(self, block: Block) -> None:
        """The next samples of the run (after every sample given before)."""
        if not len(block.t):
            return
        self._held.append(block)
        self._held_n += len(block.t)
        self.n += len(block.t)
        if self._held_n > self.block:
            self._analyse(final=False)

    def report(self) -> Report:
        """The report of every sample given (the figures of `analyze`)."""
        if not self._streamed:  # one block: the samples themselves
            if self.n < 3:
                raise AnalysisError(f"a run needs at least 3 samples to be analysed, got {self.n}")
            b = _join(self._held)
            samples = Samples(*b)
            return analyze(
                samples,
                self.impedance,
                contact_threshold=self.threshold,
                windows=self.windows,
                effort_limit=self.effort_limit,
            )
        self._analyse(final=True)
        if self._uniform is not None:
            raise NotStreamable("the sample times are exactly uniform: np.gradient takes its other formula")
        assert self.t0 is not None
        dt = counted_median(self._periods)
        first, t_c = self.t0, self._contact_t
        windows = self.windows
        spans = phase_intervals(first, self.t_last + dt, t_c, windows)
        if self._open is not None:
            self._intervals.append(self._open)
            self._open = None
        sigma_true = ByPhase.of(lambda p: self._sigma_true[p].result()) if self.truth else None
        tau = self._tau_max
        return Report(
            impedance=self.impedance,
            max_free_deviation_mm=None if self._dev_max is None else float(self._dev_max * 1e3),
            first_contact_s=t_c,
            contact_threshold_n=float(self.threshold),
            impact_force_n=None if self._impact_max is None else float(self._impact_max),
            contact_lost_s=float(self._lost * dt) if self._any_slide else None,
            contact_intervals=tuple(self._intervals),
            task_windows=windows,
            phases=ByPhase.of(lambda p: tuple(spans[p])),
            sigma=ByPhase.of(lambda p: self._sigma[p].result()),
            sigma_true=sigma_true,
            samples=self.n,
            duration_s=float(self.t_last - first + dt),
            max_abs_torque_nm=None if tau is None else (float(tau[0]), float(tau[1])),
            saturated_steps=self._saturated,
        )

    def _analyse(self, final: bool) -> None:
        """Analyse the held samples, but for the last one unless `final` (its ẍ needs the next)."""
        held = _join(self._held)
        ctx = self._context
        window = held if ctx is None else _join([ctx, held])
        k = 0 if ctx is None else len(ctx.t)
        end = len(window.t) if final else len(window.t) - 1
        if end <= k:
            return
        if len(window.t) < 3:
            raise AnalysisError(f"a run needs at least 3 samples to be analysed, got {self.n}")
        self._streamed = True
        ddx = nonuniform_gradient(window.dx, window.t)[k:end]
        ddx_true = nonuniform_gradient(window.dx_true, window.t)[k:end] if self.truth else None
        self._periods.update(np.diff(window.t[max(k - 1, 0) : end]).tolist())
        self._update(_rows(window, slice(k, end)), ddx, ddx_true)
        self._context = _rows(window, slice(max(end - 2, 0), end))
        self._held = [_rows(window, slice(end, None))] if end < len(window.t) else []
        self._held_n = len(window.t) - end

    def _update(self, b: Block, ddx: Array, ddx_true: Array | None) -> None:
        t = b.t
        if self.t0 is None:
            self.t0 = float(t[0])
            d = np.diff(t)
            self._uniform = float(d[0]) if len(d) else None
        self.t_last = float(t[-1])
        periods = set(self._periods)
        if self._uniform is not None and periods != {self._uniform}:
            self._uniform = None
        imp = self.impedance
        sigma = impedance_error(imp, b.xd, b.dxd, b.ddxd, b.x, b.dx, ddx, b.f_ext)
        contact = b.f_ext[:, 1] > self.threshold
        if self._contact_t is None:
            hits = np.flatnonzero(contact)
            n_free = int(hits[0]) if len(hits) else len(t)
            if len(hits):
                self._contact_t = float(t[n_free])
        else:
            n_free = 0
        free = np.zeros(len(t), dtype=bool)
        free[:n_free] = True
        masks = {"free": free, **self._phase_masks(t)}
        sig_true = None
        if ddx_true is not None:
            sig_true = impedance_error(imp, b.xd, b.dxd, b.ddxd, b.x_true, b.dx_true, ddx_true, b.f_true)
        for p in PHASES:
            m = masks[p]
            self._sigma[p].add(sigma[m])
            if sig_true is not None:
                self._sigma_true[p].add(sig_true[m])
        if n_free:
            dev = np.max(np.linalg.norm(b.x[:n_free] - b.xd[:n_free], axis=1))
            self._dev_max = dev if self._dev_max is None else np.maximum(self._dev_max, dev)  # NaN wins, as in np.max
        if np.any(masks["impact"]):
            f = np.max(b.f_ext[masks["impact"], 1])
            self._impact_max = f if self._impact_max is None else np.maximum(self._impact_max, f)
        slide = masks["slide"]
        self._any_slide = self._any_slide or bool(np.any(slide))
        self._lost += int(np.count_nonzero(slide & ~contact))
        self._contact_runs(t, contact)
        if len(b.tau) == len(t):
            mx = np.max(np.abs(b.tau), axis=0)
            self._tau_max = mx if self._tau_max is None else np.max(np.stack([self._tau_max, mx]), axis=0)
            if self.effort_limit is not None:
                self._saturated = (self._saturated or 0) + saturated_count(b.tau, self.effort_limit)

    def _phase_masks(self, t: Array) -> dict[str, NDArray[np.bool_]]:
        """impact, contact, rest and slide of samples at `t`: the phases as `analyze` cuts them
        (every sample lies inside the run's [t_start, t_end), so the cut changes no member)."""
        none = np.zeros(len(t), dtype=bool)

        def within(spans: list[tuple[float, float]]) -> NDArray[np.bool_]:
            m = none.copy()
            for a, b in spans:
                m |= (t >= a) & (t < b)
            return m

        t_c, w = self._contact_t, self.windows
        out = {"impact": none, "contact": none, "rest": none, "slide": none}
        if t_c is not None:
            out["impact"] = within([(t_c, t_c + IMPACT_WINDOW_S)])
            end = w.slide_end if w is not None else np.inf
            out["contact"] = within([(t_c + IMPACT_WINDOW_S, end)])
        if w is not None:
            out["rest"] = within(w.rest)
            out["slide"] = within([w.slide])
        return out

    def _contact_runs(self, t: Array, contact: NDArray[np.bool_]) -> None:
        runs = contact_intervals(t, contact)
        if self._open is not None:
            if runs and bool(contact[0]):
                runs[0] = (self._open[0], runs[0][1])
            else:
                self._intervals.append(self._open)
            self._open = None
        if runs and bool(contact[-1]):
            self._open = runs.pop()
        self._intervals.extend(runs)


def counted_median(counts: Counter[float]) -> float:
    """np.median of the values counted in `counts`."""
    values = sorted(counts)
    n = sum(counts.values())
    if n == 0:
        raise AnalysisError("no sample periods: a run needs at least 3 samples")
    middle = [(n - 1) // 2, n // 2]
    out: list[float] = []
    seen = 0
    for v in values:
        c = counts[v]
        while middle and middle[0] < seen + c:
            out.append(v)
            middle.pop(0)
        seen += c
    return float(np.mean(np.array(out)))
