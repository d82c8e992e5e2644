"""The simulator's timing statistics: bounded in memory however long it runs."""

from __future__ import annotations

import numpy as np

__all__ = ["DurationHistogram"]


class DurationHistogram:
    """Wall-clock durations in 1 µs bins up to 100 ms (longer ones in the last bin): bounded
    memory however long the run, percentiles to the microsecond."""

    BINS = 100_000

    def __init__(self) -> None:
        self.counts = [0] * (self.BINS + 1)
        self.count = 0

    def add(self, seconds: float) -> None:
        self.counts[min(max(int(seconds * 1e6), 0), self.BINS)] += 1
        self.count += 1

    def percentile(self, p: float) -> float:
        """The p-th percentile, µs (the lower edge of its bin)."""
        cum = np.cumsum(self.counts)
        return float(np.searchsorted(cum, p / 100.0 * self.count))
