"""σ (eq. (46)) and the report figures of docs/interface.md, from arrays of recorded samples.

The same code serves the in-process runner and recorded bags: both hand over `Samples`.
`analyze` returns a typed `Report` (σ per phase as `ByPhase[PhaseStats]`); its producers add
the run's metadata with `dataclasses.replace`, and `Report.to_json()` / `Report.from_json` are
the JSON of `imcic analyze --json` and paper.json. The tables are `analysis.tables`.

The phases and the contact threshold are `analysis.phases`. ẍ, which the recording does not
hold, is the second-order central difference of ẋ (one-sided at the ends).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any, Generic, TypeVar

import numpy as np
from numpy.typing import NDArray

from imcic_ros.analysis.phases import (
    DEFAULT_TASK_WINDOWS,
    PHASES,
    TaskWindows,
    contact_intervals,
    mask,
    phase_intervals,
)
from imcic_ros.core.impedance import Impedance
from imcic_ros.core.samples import Samples
from imcic_ros.errors import AnalysisError

__all__ = ["ByPhase", "PhaseStats", "Report", "analyze", "saturated_count"]

T = TypeVar("T")
Vec2 = tuple[float, float]  # [x, y]
Interval = tuple[float, float]  # [start, end), s


def _pair(name: str, v: Any) -> tuple[float, float]:
    """A JSON pair [a, b] as a tuple of floats."""
    if not isinstance(v, (list, tuple)) or len(v) != 2:
        raise AnalysisError(f"report field {name} must be a pair [a, b], got {v!r}")
    return (float(v[0]), float(v[1]))


@dataclass(frozen=True)
class PhaseStats:
    """|σ| over one phase per axis [x, y], N: its RMS and its max; both None when the phase
    holds no samples."""

    rms: Vec2 | None = None
    max: Vec2 | None = None

    def to_json(self) -> dict[str, list[float] | None]:
        """{"rms": [x, y] | null, "max": [x, y] | null}."""
        rms, mx = self.rms, self.max
        return {"rms": None if rms is None else list(rms), "max": None if mx is None else list(mx)}

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> PhaseStats:
        """The inverse of `to_json`."""
        rms, mx = d.get("rms"), d.get("max")
        return cls(None if rms is None else _pair("rms", rms), None if mx is None else _pair("max", mx))


@dataclass(frozen=True)
class ByPhase(Mapping[str, T], Generic[T]):
    """One value per phase of PHASES, read as an attribute (`sigma.contact`) or, in the order of
    PHASES, as a read-only mapping (`sigma["contact"]`, `sigma.items()`)."""

    free: T
    impact: T
    contact: T
    rest: T
    slide: T

    @classmethod
    def of(cls, value: Callable[[str], T]) -> ByPhase[T]:
        """`value(phase)` for each phase."""
        return cls(*(value(p) for p in PHASES))

    def __getitem__(self, phase: str) -> T:
        if phase not in PHASES:
            raise KeyError(f"no phase {phase!r}: the phases are {', '.join(PHASES)}")
        return getattr(self, phase)

    def __iter__(self) -> Iterator[str]:
        return iter(PHASES)

    def __len__(self) -> int:
        return len(PHASES)


#: The run's metadata with a plain JSON value, in the order of the JSON (notes follow them).
_RUN_KEYS = (
    "bag",
    "name",
    "segment",
    "t_start",
    "t_end",
    "task_origin_s",
    "group",
    "law",
    "payload_mass",
    "label",
    "profile",
)
#: The keys that `to_json` always writes (their value may be null).
_FIGURE_KEYS = (
    "impedance",
    "max_free_deviation_mm",
    "first_contact_s",
    "contact_threshold_n",
    "impact_force_n",
    "contact_lost_s",
    "contact_intervals",
    "task_windows",
    "phases",
    "sigma",
    "samples",
    "duration_s",
)
_OPTIONAL_KEYS = (*_RUN_KEYS, "notes", "sigma_true", "max_abs_torque_nm", "saturated_steps")


@dataclass(frozen=True, kw_only=True)
class Report:
    """The report of one run (docs/interface.md, "Reports"), its fields in the order of its JSON.

    The run's metadata is None where its producer does not know it, and its key is then left
    out of the JSON: `analyze` knows the samples only; `imcic_ros.paper` adds name, group, law,
    payload_mass, label, profile (and saturated_steps offline); a bag's segments
    (`imcic_ros.bags.timeline.segment_report`) bag, name, segment, t_start, t_end, task_origin_s (a run
    on task time), group, law, payload_mass, label, notes. Set them with `dataclasses.replace`.
    """

    # --- the run: None = not known, left out of the JSON
    bag: str | None = None  # the bag folder the segment was read from
    name: str | None = None
    segment: int | None = None  # index of the segment between parameter changes
    t_start: float | None = None  # s, the samples' time (sim time, or task time): the segment's first sample
    t_end: float | None = None  # s, the samples' time: the segment's last sample
    #: s of stamp, the stamp of task time 0 where the samples' time is the controller's task time
    #: (a run beside an arm's driver: its stamps are the wall clock's); None where it is the stamps'
    task_origin_s: float | None = None
    group: str | None = None  # "laws", "impedance" (the paper's experiments 1, 2) or "bag"
    law: str | None = None
    payload_mass: float | None = None  # kg
    label: str | None = None  # the run's name in tables
    profile: str | None = None  # the named profile of the run (core/profiles.py)
    notes: tuple[str, ...] | None = None  # what reading the bag had to say (a recovery)
    # --- the figures
    impedance: Impedance  # the desired impedance σ is measured against
    max_free_deviation_mm: float | None  # max ‖x − x_d‖ before the first contact, mm
    first_contact_s: float | None  # s; None: no contact
    contact_threshold_n: float  # contact is F_e,y above this, N
    impact_force_n: float | None  # max F_e,y over the impact phase, N
    contact_lost_s: float | None  # time without contact in the slide, s
    contact_intervals: tuple[Interval, ...]  # the runs of samples in contact, [first, last] s
    task_windows: TaskWindows | None
    phases: ByPhase[tuple[Interval, ...]]  # each phase as half-open intervals, s
    sigma: ByPhase[PhaseStats]  # σ of eq. (46) from the measurements, N
    sigma_true: ByPhase[PhaseStats] | None = None  # σ from the true state, where the samples have it
    samples: int  # number of samples analysed
    duration_s: float  # s
    max_abs_torque_nm: Vec2 | None = None  # max |τ| per joint, N·m, where the samples have τ
    #: steps at the effort limit: the controller's own count in-process; from a bag, the samples
    #: whose applied τ is at ±effort_limit on a joint (`analyze`'s `effort_limit`)
    saturated_steps: int | None = None

    def to_json(self) -> dict[str, Any]:
        """The JSON object of the report (`imcic analyze --json`, the "runs" of paper.json):
        the report keys of docs/interface.md and the fields above; a field of the run, `notes`, `sigma_true`,
        `max_abs_torque_nm` or `saturated_steps` that is None is left out, any other None is
        null."""
        out: dict[str, Any] = {k: v for k in _RUN_KEYS if (v := getattr(self, k)) is not None}
        if self.notes is not None:
            out["notes"] = list(self.notes)
        out["impedance"] = self.impedance.as_dict()
        out["max_free_deviation_mm"] = self.max_free_deviation_mm
        out["first_contact_s"] = self.first_contact_s
        out["contact_threshold_n"] = self.contact_threshold_n
        out["impact_force_n"] = self.impact_force_n
        out["contact_lost_s"] = self.contact_lost_s
        out["contact_intervals"] = [list(c) for c in self.contact_intervals]
        out["task_windows"] = None if self.task_windows is None else asdict(self.task_windows)
        out["phases"] = {p: [list(s) for s in spans] for p, spans in self.phases.items()}
        out["sigma"] = {p: s.to_json() for p, s in self.sigma.items()}
        if self.sigma_true is not None:
            out["sigma_true"] = {p: s.to_json() for p, s in self.sigma_true.items()}
        out["samples"] = self.samples
        out["duration_s"] = self.duration_s
        if self.max_abs_torque_nm is not None:
            out["max_abs_torque_nm"] = list(self.max_abs_torque_nm)
        if self.saturated_steps is not None:
            out["saturated_steps"] = self.saturated_steps
        return out

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> Report:
        """The report of a JSON object of `to_json`'s form (one of the "runs" of paper.json or
        of `imcic analyze --json`)."""
        missing = [k for k in _FIGURE_KEYS if k not in d]
        unknown = sorted(set(d) - {*_FIGURE_KEYS, *_OPTIONAL_KEYS})
        if missing or unknown:
            raise AnalysisError(
                f"not a report: {f'missing {missing}' if missing else ''}"
                f"{'; ' if missing and unknown else ''}{f'unknown keys {unknown}' if unknown else ''}; "
                f"a report has {', '.join(_FIGURE_KEYS)} and may have {', '.join(_OPTIONAL_KEYS)}"
            )

        def opt(key: str, conv: Callable[[Any], Any]) -> Any:
            return None if d.get(key) is None else conv(d[key])

        def stats(by_phase: Mapping[str, Any]) -> ByPhase[PhaseStats]:
            return ByPhase.of(lambda p: PhaseStats.from_json(by_phase[p]))

        try:
            return cls(
                bag=opt("bag", str),
                name=opt("name", str),
                segment=opt("segment", int),
                t_start=opt("t_start", float),
                t_end=opt("t_end", float),
                task_origin_s=opt("task_origin_s", float),
                group=opt("group", str),
                law=opt("law", str),
                payload_mass=opt("payload_mass", float),
                label=opt("label", str),
                profile=opt("profile", str),
                notes=opt("notes", lambda v: tuple(str(n) for n in v)),
                impedance=Impedance(d["impedance"]["mass"], d["impedance"]["damping"], d["impedance"]["stiffness"]),
                max_free_deviation_mm=opt("max_free_deviation_mm", float),
                first_contact_s=opt("first_contact_s", float),
                contact_threshold_n=float(d["contact_threshold_n"]),
                impact_force_n=opt("impact_force_n", float),
                contact_lost_s=opt("contact_lost_s", float),
                contact_intervals=tuple(_pair("contact_intervals", c) for c in d["contact_intervals"]),
                task_windows=opt("task_windows", lambda w: TaskWindows(**{k: float(v) for k, v in w.items()})),
                phases=ByPhase.of(lambda p: tuple(_pair(f"phases.{p}", s) for s in d["phases"][p])),
                sigma=stats(d["sigma"]),
                sigma_true=opt("sigma_true", stats),
                samples=int(d["samples"]),
                duration_s=float(d["duration_s"]),
                max_abs_torque_nm=opt("max_abs_torque_nm", lambda v: _pair("max_abs_torque_nm", v)),
                saturated_steps=opt("saturated_steps", int),
            )
        except (KeyError, TypeError, ValueError, AttributeError) as err:
            raise AnalysisError(f"not a report: {type(err).__name__} {err} (write it with Report.to_json)") from err

    # Scripts that read a report as a dict (report["law"]) read on.
    def __getitem__(self, key: str) -> Any:
        """`to_json()[key]`, the JSON value: the dict access of the untyped reports, kept for
        scripts written against them (new code reads the attributes)."""
        return self.to_json()[key]

    def get(self, key: str, default: Any = None) -> Any:
        """`to_json().get(key, default)`, as `__getitem__`."""
        return self.to_json().get(key, default)

    def __contains__(self, key: object) -> bool:
        return key in self.to_json()


def _stats(sig: NDArray[np.float64], finite_only: bool = False) -> PhaseStats:
    if finite_only:  # samples without recorded truth are NaN: they are not part of the figure
        sig = sig[np.all(np.isfinite(sig), axis=1)]
    if len(sig) == 0:
        return PhaseStats()
    rms, mx = np.sqrt(np.mean(sig**2, axis=0)), np.max(np.abs(sig), axis=0)
    return PhaseStats((float(rms[0]), float(rms[1])), (float(mx[0]), float(mx[1])))


def analyze(
    samples: Samples,
    impedance: Impedance,
    *,
    contact_threshold: float = 0.0,
    windows: TaskWindows | None = DEFAULT_TASK_WINDOWS,
    effort_limit: float | Sequence[float] | None = None,
) -> Report:
    """The report of one run's samples, without the run's metadata (set it on the report with
    `dataclasses.replace`).

    `impedance` is the desired impedance σ is measured against; contact is
    F_e,y > `contact_threshold` (N); `windows` are the task's (default: the scenario's default
    task; None: no knot beyond the wall). `sigma_true` is reported when the samples hold the
    truth, over the same phases (those of the measured contact). With `effort_limit` (N·m, the
    controller's), `saturated_steps` counts the samples whose τ reached ±effort_limit on either
    joint: the controller clips a torque beyond it to exactly the limit.
    """
    if not (math.isfinite(contact_threshold) and contact_threshold >= 0.0):
        raise AnalysisError(f"contact threshold must be a finite number >= 0 N, got {contact_threshold!r}")
    t = samples.t
    dt = float(np.median(np.diff(t)))
    t_end = float(t[-1]) + dt
    sigma = samples.sigma(impedance)
    contact = samples.f_ext[:, 1] > contact_threshold
    first = int(np.argmax(contact)) if bool(np.any(contact)) else None
    t_c = float(t[first]) if first is not None else None
    spans = phase_intervals(float(t[0]), t_end, t_c, windows)
    phases = {p: mask(t, spans[p]) for p in PHASES}
    dev = np.linalg.norm(samples.x - samples.xd, axis=1)
    free, impact, slide = phases["free"], phases["impact"], phases["slide"]
    sigma_true = None
    if samples.has_truth:
        sig_true = samples.sigma_true(impedance)
        sigma_true = ByPhase.of(lambda p: _stats(sig_true[phases[p]], finite_only=True))
    torque, saturated = None, None
    if len(samples.tau) == len(t):
        tau_max = np.max(np.abs(samples.tau), axis=0)
        torque = (float(tau_max[0]), float(tau_max[1]))
        if effort_limit is not None:
            saturated = saturated_count(samples.tau, effort_limit)
    return Report(
        impedance=impedance,
        max_free_deviation_mm=float(np.max(dev[free]) * 1e3) if np.any(free) else None,
        first_contact_s=t_c,
        contact_threshold_n=float(contact_threshold),
        impact_force_n=float(np.max(samples.f_ext[impact, 1])) if np.any(impact) else None,
        contact_lost_s=float(np.count_nonzero(slide & ~contact) * dt) if np.any(slide) else None,
        contact_intervals=tuple(contact_intervals(t, contact)),
        task_windows=windows,
        phases=ByPhase.of(lambda p: tuple(spans[p])),
        sigma=ByPhase.of(lambda p: _stats(sigma[phases[p]])),
        sigma_true=sigma_true,
        samples=len(t),
        duration_s=float(t[-1] - t[0] + dt),
        max_abs_torque_nm=torque,
        saturated_steps=saturated,
    )


def saturated_count(tau: NDArray[np.float64], effort_limit: float | Sequence[float]) -> int:
    """Rows of τ (N·m, one row a step) at ±`effort_limit` (one for all joints, or one per joint)
    or beyond on either joint."""
    return int(np.count_nonzero(np.any(np.abs(tau) >= np.asarray(effort_limit, dtype=float), axis=1)))
