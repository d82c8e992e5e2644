"""The phases of a run and what counts as contact.

Contact means F_e,y > the contact threshold: 0 N for ideal sensors; for a noisy, quantised
force signal `default_contact_threshold` (5 σ_noise + one resolution step), so that noise in
free space is not taken for the first contact.

Phases (docs/interface.md, docs/scenario.md), all as half-open time intervals [start, end) in s:
`free` before the first contact; `impact` the first 0.5 s of contact; `contact` from 0.5 s
after the first contact to the end of the slide; inside the task, `rest` (pressed against the
wall without sliding: approach end → slide start, slide end → retract start) and `slide`
(slide start → slide end). The task's windows come from its own knots (`task_windows`), the
contact phases from the measured contact.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from imcic_ros.core.parameters import CONTROLLER_NODE, SIM_NODE, defaults
from imcic_ros.errors import AnalysisError

__all__ = [
    "DEFAULT_TASK_WINDOWS",
    "IMPACT_WINDOW_S",
    "PHASES",
    "TaskWindows",
    "contact_intervals",
    "contact_threshold_from",
    "default_contact_threshold",
    "mask",
    "phase_intervals",
    "task_windows",
    "task_windows_from",
]

PHASES = ("free", "impact", "contact", "rest", "slide")
IMPACT_WINDOW_S = 0.5
#: Contact threshold in force-noise standard deviations: a Gaussian sample exceeds 5 σ with
#: probability 2.9e-7, about 1e-3 false contacts over a 4 s free approach at 1 kHz.
NOISE_SIGMAS = 5.0

@dataclass(frozen=True)
class TaskWindows:
    """The task's time windows from its knots, s (sim time): the approach ends at the first
    knot beyond the wall, the slide is the first to the last move between knots beyond it, the
    retract starts at the last knot beyond it."""

    approach_end: float
    slide_start: float
    slide_end: float
    retract_start: float

    @property
    def rest(self) -> list[tuple[float, float]]:
        """[approach_end, slide_start), [slide_end, retract_start): pressed without sliding."""
        return [(self.approach_end, self.slide_start), (self.slide_end, self.retract_start)]

    @property
    def slide(self) -> tuple[float, float]:
        """[slide_start, slide_end)."""
        return (self.slide_start, self.slide_end)


def task_windows(times: Sequence[float], xs: Sequence[float], ys: Sequence[float], wall_y: float) -> TaskWindows | None:
    """The windows of the task with knots (times s, xs m, ys m) against the wall y = wall_y m.

    Knots with y > wall_y are in contact. approach_end and retract_start are the times of the
    first and the last of them; between the two, every segment whose end points differ is a
    move, and the slide runs from the start of the first move to the end of the last. A task
    that only holds against the wall (no move) has an empty slide at its end,
    slide_start = slide_end = retract_start: all of its contact is rest. None when no knot is
    beyond the wall.
    """
    t = [float(v) for v in times]
    if not t or len(t) != len(xs) or len(t) != len(ys):
        raise AnalysisError(f"task knots must be non-empty and of one length, got {len(t)}, {len(xs)}, {len(ys)}")
    if any(b <= a for a, b in itertools.pairwise(t)):
        raise AnalysisError(f"task knot times must be strictly increasing, got {t}")
    inside = [i for i, y in enumerate(ys) if float(y) > wall_y]
    if not inside:
        return None
    first, last = inside[0], inside[-1]
    pts = [(float(x), float(y)) for x, y in zip(xs, ys)]
    moves = [i for i in range(first, last) if pts[i] != pts[i + 1]]
    if not moves:
        return TaskWindows(t[first], t[last], t[last], t[last])
    return TaskWindows(t[first], t[moves[0]], t[moves[-1] + 1], t[last])


def task_windows_from(controller: Mapping[str, Any], sim: Mapping[str, Any]) -> TaskWindows | None:
    """`task_windows` of the controller parameters `trajectory.times/x/y` against the
    simulator parameter `wall.y`."""
    return task_windows(
        controller["trajectory.times"], controller["trajectory.x"], controller["trajectory.y"], float(sim["wall.y"])
    )


def default_contact_threshold(noise_force: float, force_resolution: float) -> float:
    """The F_e,y (N) above which a measured force is contact: 5 × the force noise std (N)
    plus one force resolution step (N), since a quantised reading may round up; 0 for an
    ideal sensor."""
    for name, v in (("noise_force", noise_force), ("force_resolution", force_resolution)):
        if not (math.isfinite(v) and v >= 0.0):
            raise AnalysisError(f"{name} must be a finite number >= 0 N, got {v!r}")
    return NOISE_SIGMAS * float(noise_force) + float(force_resolution)


def contact_threshold_from(sim: Mapping[str, Any]) -> float:
    """`default_contact_threshold` of the simulator parameters `noise.force` and
    `sensors.force_resolution` (each 0 when absent)."""
    return default_contact_threshold(
        float(sim.get("noise.force", 0.0)), float(sim.get("sensors.force_resolution", 0.0))
    )


def _default_task_windows() -> TaskWindows | None:
    return task_windows_from(defaults(CONTROLLER_NODE), defaults(SIM_NODE))


#: The windows of the scenario's default task (0–1 rest, 1–5 approach, 5–6 hold, 6–15 slide,
#: 15–16 hold, 16–19 retract): approach_end 5, slide 6–15, retract_start 16.
DEFAULT_TASK_WINDOWS = _default_task_windows()


def contact_intervals(t: NDArray[np.float64], in_contact: NDArray[np.bool_]) -> list[tuple[float, float]]:
    """[(start, end)] of the runs of samples in contact, s."""
    out: list[tuple[float, float]] = []
    edges = np.flatnonzero(np.diff(np.concatenate([[0], in_contact.astype(np.int8), [0]])))
    for a, b in zip(edges[::2], edges[1::2]):
        out.append((float(t[a]), float(t[b - 1])))
    return out


def phase_intervals(
    t_start: float, t_end: float, first_contact: float | None, windows: TaskWindows | None
) -> dict[str, list[tuple[float, float]]]:
    """Each of PHASES as half-open intervals [a, b), s, cut to [t_start, t_end); empty ones
    left out. Without a first contact everything is free; without windows (no knot beyond the
    wall) `contact` runs to t_end and `rest`, `slide` are empty."""
    raw: dict[str, list[tuple[float, float]]] = {p: [] for p in PHASES}
    if first_contact is None:
        raw["free"] = [(t_start, t_end)]
    else:
        raw["free"] = [(t_start, first_contact)]
        raw["impact"] = [(first_contact, first_contact + IMPACT_WINDOW_S)]
        end = windows.slide_end if windows is not None else t_end
        raw["contact"] = [(first_contact + IMPACT_WINDOW_S, end)]
    if windows is not None:
        raw["rest"] = windows.rest
        raw["slide"] = [windows.slide]
    out: dict[str, list[tuple[float, float]]] = {}
    for p, spans in raw.items():
        cut = [(max(a, t_start), min(b, t_end)) for a, b in spans]
        out[p] = [(a, b) for a, b in cut if b > a]
    return out


def mask(t: NDArray[np.float64], spans: Sequence[tuple[float, float]]) -> NDArray[np.bool_]:
    m = np.zeros(len(t), dtype=bool)
    for a, b in spans:
        m |= (t >= a) & (t < b)
    return m
