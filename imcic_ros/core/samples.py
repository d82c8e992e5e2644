"""The samples of one run, as arrays: what the in-process runner records and what a bag holds,
and σ of eq. (46) over them. The analysis (`imcic_ros.analysis`) builds its reports on these."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from imcic_ros.core.impedance import Impedance, impedance_error
from imcic_ros.errors import AnalysisError

__all__ = ["Samples"]

_TRUTH = ("x_true", "dx_true", "f_true")


def _empty() -> NDArray[np.float64]:
    return np.zeros((0, 2))


@dataclass
class Samples:
    """One run, N samples: t (N,) s; x, dx (N, 2) measured tip position m and velocity m/s;
    f_ext (N, 2) measured F_e N; xd, dxd, ddxd (N, 2) the reference in use; tau (N, 2) the
    command N·m. Optionally the simulator's truth, before the sensor chain: x_true m, dx_true
    m/s, f_true N, each (N, 2), all three or none ((0, 2)); a row of NaN is a sample whose
    truth was not recorded."""

    t: NDArray[np.float64]
    x: NDArray[np.float64]
    dx: NDArray[np.float64]
    f_ext: NDArray[np.float64]
    xd: NDArray[np.float64]
    dxd: NDArray[np.float64]
    ddxd: NDArray[np.float64]
    tau: NDArray[np.float64] = field(default_factory=_empty)
    x_true: NDArray[np.float64] = field(default_factory=_empty)
    dx_true: NDArray[np.float64] = field(default_factory=_empty)
    f_true: NDArray[np.float64] = field(default_factory=_empty)

    def __post_init__(self) -> None:
        n = len(self.t)
        for name in ("x", "dx", "f_ext", "xd", "dxd", "ddxd"):
            arr = getattr(self, name)
            if arr.shape != (n, 2):
                raise AnalysisError(f"samples.{name} has shape {arr.shape}, expected ({n}, 2)")
        given = [name for name in _TRUTH if len(getattr(self, name)) > 0]
        for name in given:
            arr = getattr(self, name)
            if arr.shape != (n, 2):
                raise AnalysisError(f"samples.{name} has shape {arr.shape}, expected ({n}, 2) or (0, 2)")
        if given and len(given) != len(_TRUTH):
            missing = [name for name in _TRUTH if name not in given]
            raise AnalysisError(
                f"samples.{', '.join(given)} given without {', '.join(missing)}: the truth is all three"
            )
        if n < 3:
            raise AnalysisError(f"a run needs at least 3 samples to be analysed, got {n}")
        if np.any(np.diff(self.t) <= 0.0):
            raise AnalysisError("sample times must be strictly increasing")

    @property
    def has_truth(self) -> bool:
        """Whether x_true, dx_true and f_true are given."""
        return len(self.x_true) == len(self.t)

    def slice(self, start: float, end: float) -> Samples:
        """The samples with start <= t < end (the truth with them, when given)."""
        m = (self.t >= start) & (self.t < end)
        tau = self.tau[m] if len(self.tau) == len(self.t) else self.tau
        truth = [getattr(self, name)[m] if self.has_truth else _empty() for name in _TRUTH]
        return Samples(
            self.t[m], self.x[m], self.dx[m], self.f_ext[m], self.xd[m], self.dxd[m], self.ddxd[m], tau, *truth
        )

    def acceleration(self) -> NDArray[np.float64]:
        """ẍ (N, 2), m/s², by central differences of ẋ."""
        return np.gradient(self.dx, self.t, axis=0, edge_order=2)

    def sigma(self, impedance: Impedance) -> NDArray[np.float64]:
        """σ(t) (N, 2), N, eq. (46), from the measured signals."""
        return impedance_error(
            impedance, self.xd, self.dxd, self.ddxd, self.x, self.dx, self.acceleration(), self.f_ext
        )

    def sigma_true(self, impedance: Impedance) -> NDArray[np.float64]:
        """σ(t) (N, 2), N, eq. (46), from the truth (ẍ by central differences of dx_true); NaN
        where the truth of a sample or of its neighbours is missing."""
        if not self.has_truth:
            raise AnalysisError("these samples hold no ground truth (x_true, dx_true, f_true)")
        ddx = np.gradient(self.dx_true, self.t, axis=0, edge_order=2)
        return impedance_error(impedance, self.xd, self.dxd, self.ddxd, self.x_true, self.dx_true, ddx, self.f_true)
