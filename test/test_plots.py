"""The figures' line envelope: what a line plot needs at figure resolution, nothing lost."""

from __future__ import annotations

import numpy as np

from imcic_ros.analysis.plots import _envelope


def test_the_envelope_keeps_each_buckets_extremes_in_time_order_and_the_tail() -> None:
    rng = np.random.default_rng(3)
    t = np.arange(20_001) * 1e-3
    y = np.abs(rng.standard_normal(t.size)) * np.exp(rng.uniform(-8, 8, t.size))
    y[12_345] = 1e9  # a single spike survives
    te, ye = _envelope(t, y, buckets=1500)
    assert np.all(np.diff(te) >= 0.0)  # in time order
    assert ye.max() == 1e9 and ye.min() == y[: 1500 * 13].min()
    per_bucket = y[: 1500 * 13].reshape(1500, 13)
    pairs = ye[:3000].reshape(1500, 2)
    assert np.array_equal(np.sort(pairs, axis=1), np.column_stack([per_bucket.min(1), per_bucket.max(1)]))
    assert np.array_equal(te[3000:], t[1500 * 13 :]) and np.array_equal(ye[3000:], y[1500 * 13 :])
    # every point drawn is a sample of the run
    assert set(te.tolist()) <= set(t.tolist())


def test_a_short_series_is_drawn_as_it_is() -> None:
    t, y = np.arange(5000.0), np.arange(5000.0)
    te, ye = _envelope(t, y, buckets=1500)
    assert te is t and ye is y
