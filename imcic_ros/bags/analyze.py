"""The reports of a recorded run: one per segment between parameter changes
(`timeline`), from the bag alone, block by block (`streaming`) or with the whole run in memory."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from imcic_ros.analysis import Report, Samples, analyze
from imcic_ros.analysis.streaming import NotStreamable
from imcic_ros.bags.reader import read_recording, segments
from imcic_ros.bags.streaming import NotInOrder, analyze_streaming
from imcic_ros.bags.timeline import impedance_of, segment_report, segment_settings
from imcic_ros.core.sim_time import NS_PER_S as NS

__all__ = ["analyze_bag", "analyze_segments"]


def analyze_bag(
    path: Path | str, contact_threshold: float | None = None, namespace: str | None = None
) -> list[Report]:
    """One report per segment of the run in `path` (docs/interface.md's keys, with the run's `bag`,
    `segment`, `t_start`, `t_end` and `notes`). `contact_threshold` (N): F_e,y above it is
    contact; None takes `analysis.default_contact_threshold` of each segment's recorded
    `noise.force` and `sensors.force_resolution`. `namespace`: the run's, as in `read_recording`.

    The bag is read twice, its parameter events first (only the chunks that hold them), then its
    sensor topics, paired and analysed block by block (`bags.streaming`): the memory does not
    grow with the run, and the reports are those of `analyze_segments`, bit for bit. A bag whose
    stamps go back in time on a topic, or whose samples come exactly evenly spaced, is analysed
    by `analyze_segments` instead (the same reports, the memory of the whole run), and so is one
    whose task starts again (each segment is on the time of its own task)."""
    try:
        return analyze_streaming(path, contact_threshold, namespace)
    except (NotInOrder, NotStreamable):
        return [r for r, _ in analyze_segments(path, contact_threshold, namespace)]


def analyze_segments(
    path: Path | str, contact_threshold: float | None = None, namespace: str | None = None
) -> list[tuple[Report, Samples]]:
    """(report, samples) per segment of the run in `path`; `contact_threshold` and `namespace` as
    in `analyze_bag`. The whole run is held in memory (`read_recording`), for plots."""
    rec = read_recording(path, namespace)
    reports: list[tuple[Report, Samples]] = []
    parts = segments(rec)
    for i, (start, end, ctl, sim) in enumerate(parts):
        part = rec.samples.slice(start, end)
        if len(part.t) < 3:
            continue
        span = (start, min(end, float(rec.samples.t[-1])))
        # A segment is on the time of the task in force at its last sample: a task started
        # again (a new reference source, a re-activation) moves its time.
        origin = rec.task.origin_at(rec.task.origin + round(float(part.t[-1]) * NS))
        if origin != rec.task.origin:
            shift = (origin - rec.task.origin) / NS
            part = replace(part, t=part.t - shift)
            span = (span[0] - shift, span[1] - shift)
        report = analyze(part, impedance_of(ctl), **segment_settings(ctl, sim, contact_threshold))
        reports.append((segment_report(report, rec.path, len(parts), i, span, ctl, sim, rec.notes, origin), part))
    return reports
