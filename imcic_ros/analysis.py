"""σ (eq. (46)) and the figures of INTERFACE.md's "Reports", from arrays of recorded samples.

The same code serves the in-process runner and recorded bags: both hand over `Samples`.

Phases (INTERFACE.md): `free` before the first contact, `impact` the first 0.5 s of contact,
`contact` from 0.5 s after the first contact to t = 15 s. Contact means F_e,y > the contact
threshold (0 N by default; raise it for noisy force signals). ẍ, which the recording does not
hold, is the second-order central difference of ẋ (one-sided at the ends).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import AnalysisError
from .impedance import Impedance, impedance_error

__all__ = ["PHASES", "Samples", "analyze", "contact_intervals"]

PHASES = ("free", "impact", "contact")
IMPACT_WINDOW_S = 0.5
SLIDE_START_S = 6.0
SLIDE_END_S = 15.0


@dataclass
class Samples:
    """One run, N samples: t (N,) s; x, dx (N, 2) measured tip position m and velocity m/s;
    f_ext (N, 2) F_e N; xd, dxd, ddxd (N, 2) the reference in use; tau (N, 2) the command N·m."""

    t: NDArray[np.float64]
    x: NDArray[np.float64]
    dx: NDArray[np.float64]
    f_ext: NDArray[np.float64]
    xd: NDArray[np.float64]
    dxd: NDArray[np.float64]
    ddxd: NDArray[np.float64]
    tau: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 2)))

    def __post_init__(self) -> None:
        n = len(self.t)
        for name in ("x", "dx", "f_ext", "xd", "dxd", "ddxd"):
            arr = getattr(self, name)
            if arr.shape != (n, 2):
                raise AnalysisError(f"samples.{name} has shape {arr.shape}, expected ({n}, 2)")
        if n < 3:
            raise AnalysisError(f"a run needs at least 3 samples to be analysed, got {n}")
        if np.any(np.diff(self.t) <= 0.0):
            raise AnalysisError("sample times must be strictly increasing")

    def slice(self, start: float, end: float) -> Samples:
        """The samples with start <= t < end."""
        m = (self.t >= start) & (self.t < end)
        tau = self.tau[m] if len(self.tau) == len(self.t) else self.tau
        return Samples(self.t[m], self.x[m], self.dx[m], self.f_ext[m], self.xd[m], self.dxd[m], self.ddxd[m], tau)

    def acceleration(self) -> NDArray[np.float64]:
        """ẍ (N, 2), m/s², by central differences of ẋ."""
        return np.gradient(self.dx, self.t, axis=0, edge_order=2)

    def sigma(self, impedance: Impedance) -> NDArray[np.float64]:
        """σ(t) (N, 2), N, eq. (46)."""
        return impedance_error(
            impedance, self.xd, self.dxd, self.ddxd, self.x, self.dx, self.acceleration(), self.f_ext
        )


def contact_intervals(t: NDArray[np.float64], in_contact: NDArray[np.bool_]) -> list[tuple[float, float]]:
    """[(start, end)] of the runs of samples in contact, s."""
    out: list[tuple[float, float]] = []
    edges = np.flatnonzero(np.diff(np.concatenate([[0], in_contact.astype(np.int8), [0]])))
    for a, b in zip(edges[::2], edges[1::2]):
        out.append((float(t[a]), float(t[b - 1])))
    return out


def _stats(sig: NDArray[np.float64]) -> dict[str, list[float] | None]:
    if len(sig) == 0:
        return {"rms": None, "max": None}
    return {"rms": np.sqrt(np.mean(sig**2, axis=0)).tolist(), "max": np.max(np.abs(sig), axis=0).tolist()}


def analyze(
    samples: Samples,
    impedance: Impedance,
    metadata: dict[str, Any] | None = None,
    contact_threshold: float = 0.0,
) -> dict[str, Any]:
    """The report of one run: INTERFACE.md's keys, plus first_contact_s and contact_intervals.

    `metadata` (law, payload_mass, ...) is copied into the report; `impedance` is the desired
    impedance σ is measured against.
    """
    t = samples.t
    dt = float(np.median(np.diff(t)))
    sigma = samples.sigma(impedance)
    contact = samples.f_ext[:, 1] > contact_threshold
    first = int(np.argmax(contact)) if bool(np.any(contact)) else None
    t_c = float(t[first]) if first is not None else None
    dev = np.linalg.norm(samples.x - samples.xd, axis=1)
    free = t < t_c if t_c is not None else np.ones_like(t, dtype=bool)
    report: dict[str, Any] = dict(metadata or {})
    report["impedance"] = impedance.as_dict()
    report["max_free_deviation_mm"] = float(np.max(dev[free]) * 1e3) if np.any(free) else None
    report["first_contact_s"] = t_c
    phases: dict[str, NDArray[np.bool_]] = {"free": free}
    if t_c is not None:
        impact = (t >= t_c) & (t < t_c + IMPACT_WINDOW_S)
        phases["impact"] = impact
        phases["contact"] = (t >= t_c + IMPACT_WINDOW_S) & (t < SLIDE_END_S)
        report["impact_force_n"] = float(np.max(samples.f_ext[impact, 1]))
    else:
        phases["impact"] = np.zeros_like(free)
        phases["contact"] = np.zeros_like(free)
        report["impact_force_n"] = None
    slide = (t >= SLIDE_START_S) & (t < SLIDE_END_S)
    report["contact_lost_s"] = float(np.count_nonzero(slide & ~contact) * dt) if np.any(slide) else None
    report["contact_intervals"] = contact_intervals(t, contact)
    report["sigma"] = {p: _stats(sigma[phases[p]]) for p in PHASES}
    report["samples"] = len(t)
    report["duration_s"] = float(t[-1] - t[0] + dt)
    if len(samples.tau) == len(t):
        report["max_abs_torque_nm"] = np.max(np.abs(samples.tau), axis=0).tolist()
    return report
