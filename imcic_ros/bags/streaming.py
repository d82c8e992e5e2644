"""The analysis of a recorded run block by block: its sensor messages paired as they are read
(`Pairing`: by stamp, or the nearest wrench within `wrench.max_age`, as `reader.read_recording`
pairs them), routed into the run's segments and analysed as they come (`SegmentStreams`,
`analysis.streaming.StreamingAnalysis`), so that the memory does not grow with the run. A bag
whose stamps go back in time on a topic raises `NotInOrder`; one whose first block holds no
task time that a later block does, or whose task starts again, raises `NotStreamable` (the
samples' time must be known from the first block on)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from imcic_ros.analysis import Report
from imcic_ros.analysis.streaming import Block, NotStreamable, StreamingAnalysis
from imcic_ros.bags.controller_inputs import ControllerInputs, TaskClock, base_forces, input_notes
from imcic_ros.bags.reader import WIDTHS, RunTopics, require_samples, stamp_times
from imcic_ros.bags.recovery import BagError, open_bag
from imcic_ros.bags.timeline import arm_of, impedance_of, segment_report, segment_settings, segment_spans
from imcic_ros.bags.writer import typestore
from imcic_ros.core.sim_time import NS_PER_S as NS
from imcic_ros.errors import ImcicError
from imcic_ros.interface import JOINT_NAMES

__all__ = ["LAG_NS", "PAIR_EVERY", "NotInOrder", "Pairing", "SegmentStreams", "analyze_streaming"]


class NotInOrder(ImcicError):
    """A message whose stamp is older than samples already analysed: the bag is not streamable."""


#: How far (ns of stamps) a topic may fall behind the others before its samples are taken as
#: missing (a later message for them makes the bag `NotInOrder`): a recorder lags by ~1 s.
LAG_NS = 10 * NS
#: Messages read between two pairings of what has come.
PAIR_EVERY = 8192


class Pairing:
    """The sensor messages of a run paired as they are read, in stamp order (`inputs.paired`): a
    stamp is done when every topic has gone past it (or fallen LAG_NS behind the others), and,
    pairing with the nearest wrench, when the wrenches have gone `inputs.window_ns` past it; of
    a stamp recorded more than once the last message counts, as in `read_recording`."""

    def __init__(self, truth: bool, inputs: ControllerInputs | None = None) -> None:
        self.kinds = ("joints", "wrench", "reference", *(("truth",) if truth else ()))
        self.inputs = inputs or ControllerInputs(JOINT_NAMES, JOINT_NAMES, None)
        self.window = self.inputs.window_ns or 0  # how far from a state its wrench may be
        self.pending: dict[str, dict[int, Sequence[float]]] = {k: {} for k in WIDTHS}
        self.newest = dict.fromkeys(WIDTHS, -1)
        self.done = -1  # every state below this has been handed on
        self.wrenches_done = -1  # a wrench below this may have been the nearest of a state handed on
        self.truth_missing = 0
        self.samples = 0
        self.unpaired = 0

    def add(self, kind: str, stamp: int, row: Sequence[float]) -> None:
        if stamp < (self.wrenches_done if kind == "wrench" else self.done):
            raise NotInOrder(f"a {kind} message stamped {stamp} ns after the samples up to {self.done} ns")
        self.pending[kind][stamp] = row
        if stamp > self.newest[kind]:
            self.newest[kind] = stamp

    def take(self, final: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
        """(stamps, joints, wrench, reference, truth (NaN where none)) of the stamps now done."""
        if final:
            limit = max(max(self.newest.values()) + 1, self.done)
        else:
            ahead = max(self.newest[k] for k in self.kinds)
            limit = min(max(self.newest[k], ahead - LAG_NS) for k in self.kinds) - self.window if ahead >= 0 else -1
        if limit <= self.done:
            return None
        self.done, self.wrenches_done = limit, limit + self.window
        taken = {k: self._taken(d, limit - (self.window if k == "wrench" else 0)) for k, d in self.pending.items()}
        js, wr, ref, gt = taken["joints"], taken["wrench"], taken["reference"], taken["truth"]
        wr = {**wr, **{s: r for s, r in self.pending["wrench"].items() if s < limit + self.window}}
        tables = [np.array(sorted(d), dtype=np.int64) for d in (js, wr, ref)]
        keys, at_wrench, unpaired = self.inputs.paired(*tables)
        self.unpaired += unpaired
        if not len(keys):
            return None
        self.samples += len(keys)
        nan = (np.nan,) * 6
        stamps = keys.tolist()
        truth = [gt.get(s, nan) for s in stamps]
        if "truth" in self.kinds:
            self.truth_missing += sum(1 for s in stamps if s not in gt)
        wrench_stamps = tables[1][at_wrench].tolist()
        return (
            keys,
            np.array([js[s] for s in stamps], dtype=float).reshape(-1, 6),
            np.array([wr[s] for s in wrench_stamps], dtype=float).reshape(-1, 2),
            np.array([ref[s] for s in stamps], dtype=float).reshape(-1, WIDTHS["reference"]),
            np.array(truth, dtype=float).reshape(-1, 6),
        )

    @staticmethod
    def _taken(pending: dict[int, Sequence[float]], limit: int) -> dict[int, Sequence[float]]:
        """The rows below `limit`, taken out of `pending`."""
        taken = {s: r for s, r in pending.items() if s < limit}
        for stamp in taken:
            del pending[stamp]
        return taken


class SegmentStreams:
    """Samples routed into the segments of a run, each analysed as it comes (StreamingAnalysis).
    The first block fixes the samples' time (the stamps', or the task time: `TaskClock`), and
    with it the run's timeline (`run.timeline`)."""

    def __init__(self, run: RunTopics, contact_threshold: float | None) -> None:
        self.run, self.truth = run, run.has_truth
        self.contact_threshold = contact_threshold
        self.clock = TaskClock()
        self.origin: int | None = None  # the samples' time is the stamp minus this, ns
        self.parameters, self.changes, self.notes = run.timeline()
        self.arm = arm_of(self.parameters)
        self.parts: list[tuple[float, float, dict[str, Any], dict[str, Any]]] = []
        self.streams: dict[int, StreamingAnalysis] = {}
        self.t0: float | None = None
        self.t_last = 0.0
        self._held: tuple[np.ndarray, ...] | None = None  # the last sample: its τ is the next one's effort

    def add(self, taken: tuple[np.ndarray, ...], final: bool = False) -> None:
        if self._held is not None:
            taken = tuple(np.concatenate([a, b]) for a, b in zip(self._held, taken))
        keys, js, wr, ref, gt = taken
        if not len(keys):
            return
        n = len(keys) if final else len(keys) - 1
        self._held = tuple(a[n:] for a in taken)
        if n == 0:
            return
        effort = js[:, 4:6]
        tau = effort[1 : n + 1] if not final else np.vstack([effort[1:], effort[-1:]])
        keys, js, wr, ref, gt = (a[:n] for a in (keys, js, wr, ref, gt))
        origin = self._origin(keys, ref[:, 6])
        t = stamp_times(keys - origin if origin else keys)
        q = js[:, 0:2].copy()
        x, dx = self.arm.tip_states(q, js[:, 2:4].copy())
        if self.truth:
            x_true, dx_true = self.arm.tip_states(gt[:, 0:2].copy(), gt[:, 2:4].copy())
            f_true = gt[:, 4:6].copy()
        else:
            x_true = dx_true = f_true = np.zeros((0, 2))
        reference = (ref[:, 0:2].copy(), ref[:, 2:4].copy(), ref[:, 4:6].copy())
        f_ext = base_forces(wr, q, t, self.parameters, self.changes)
        block = Block(t, x, dx, f_ext, *reference, tau, x_true, dx_true, f_true)
        if self.t0 is None:
            self.t0 = float(t[0])
            self.parts = segment_spans(self.parameters, self.changes, self.t0, np.inf)
        self.t_last = float(t[-1])
        bounds = np.array([start for start, _, _, _ in self.parts[1:]])
        which = np.searchsorted(bounds, t, side="right")  # start <= t < end
        for i in np.unique(which).tolist():
            if i not in self.streams:
                _, _, ctl, sim = self.parts[i]
                self.streams[i] = StreamingAnalysis(
                    impedance_of(ctl), truth=self.truth, **segment_settings(ctl, sim, self.contact_threshold)
                )
            sel = which == i
            self.streams[i].add(Block(*(a[sel] if len(a) else a for a in block)))

    def _origin(self, keys: np.ndarray, task_ns: np.ndarray) -> int:
        """The task origin of the run (ns), fixed by the first block: the timeline timed from it."""
        self.clock.see(keys, task_ns)
        if self.origin is None:
            self.origin = self.clock.origin
            if self.origin:
                self.parameters, self.changes, self.notes = self.run.timeline(self.origin)
        elif self.clock.origin != self.origin:
            raise NotStreamable("the task time starts after the first block: the samples' time is the whole run's")
        if self.clock.restarts:
            raise NotStreamable("the task starts again: each segment is on the time of its own task")
        return self.origin

    def flush(self) -> None:
        if self._held is not None and len(self._held[0]):
            held, self._held = self._held, None
            self.add(held, final=True)


def analyze_streaming(path: Path | str, contact_threshold: float | None, namespace: str | None) -> list[Report]:
    """The reports of `analyze.analyze_bag`, read block by block; NotInOrder or NotStreamable
    where a bag cannot be (`analyze.analyze_segments` then reads it whole)."""
    from rosbags.highlevel import AnyReader

    folder, note = open_bag(path)
    try:
        with AnyReader([folder], default_typestore=typestore()) as reader:
            run = RunTopics(folder, reader, namespace, note)
            pairing = Pairing(run.has_truth, run.inputs)
            parts = SegmentStreams(run, contact_threshold)
            for count, (conn, t_log, raw) in enumerate(reader.messages(connections=run.sensor_connections), 1):
                pairing.add(*run.decode(reader, conn, t_log, raw))
                if count % PAIR_EVERY == 0 and (taken := pairing.take()) is not None:
                    parts.add(taken)
            if (taken := pairing.take(final=True)) is not None:
                parts.add(taken)
            parts.flush()
    except (ImcicError, NotStreamable):
        raise
    except Exception as err:  # rosbags' own errors: a broken or foreign file
        raise BagError(f"cannot read {folder}: {err}") from err
    require_samples(folder, pairing.samples)
    parameters, changes, notes = parts.parameters, parts.changes, parts.notes
    notes += input_notes(run.inputs, parameters, changes, parts.clock, pairing.unpaired, pairing.samples)
    if pairing.truth_missing:
        notes.append(
            f"{run.truth_topic} has no message for {pairing.truth_missing} of {pairing.samples} samples: "
            "sigma_true leaves them out"
        )
    assert parts.t0 is not None
    real = segment_spans(parameters, changes, parts.t0, parts.t_last + 1e-9)
    origin = parts.clock.origin
    reports = []
    for i, (start, end, ctl, sim) in enumerate(real):
        stream = parts.streams.get(i)
        if stream is None or stream.n < 3:
            continue
        span = (start, min(end, parts.t_last))
        reports.append(segment_report(stream.report(), folder, len(real), i, span, ctl, sim, notes, origin))
    return reports
