"""The figures' line envelope: what a line plot needs at figure resolution, nothing lost."""

from __future__ import annotations

import numpy as np
import pytest

from imcic_ros.analysis.plots import line_envelope


def test_theline_envelope_keeps_each_buckets_extremes_in_time_order_and_the_tail() -> None:
    rng = np.random.default_rng(3)
    t = np.arange(20_001) * 1e-3
    y = np.abs(rng.standard_normal(t.size)) * np.exp(rng.uniform(-8, 8, t.size))
    y[12_345] = 1e9  # a single spike survives
    te, ye = line_envelope(t, y, buckets=1500)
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
    te, ye = line_envelope(t, y, buckets=1500)
    assert te is t and ye is y


@pytest.mark.process  # a process pool of two
def test_the_paper_figures_drawn_in_two_processes_are_the_same_files(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from imcic_ros.analysis.plots import PAPER_FIGURES, paper_figures
    from imcic_ros.paper import Experiment, run_in_process

    short = {"duration": 1.0}
    exps = [
        Experiment(f"{law}_payload{pl:g}", "laws", {"law": law}, {**short, "payload_mass": pl})
        for law in ("imc_tde", "pb_ic")
        for pl in (0.0, 6.0)
    ] + [Experiment(f"imc_tde_impedance_{k}", "impedance", {"law": "imc_tde"}, short) for k in "ab"]
    results = [run_in_process(e) for e in exps]
    one, two = tmp_path / "one", tmp_path / "two"
    one.mkdir()
    two.mkdir()
    written = paper_figures(one, results, jobs=1), paper_figures(two, results, jobs=2)
    assert set(written[0]) == set(written[1]) == set(PAPER_FIGURES)
    for name in PAPER_FIGURES:
        assert (one / name).read_bytes() == (two / name).read_bytes(), name
