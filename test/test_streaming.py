"""`analysis.streaming.StreamingAnalysis` against `analysis.analyze` on the same samples: the
report of samples given block by block equals that of all of them at once, bit for bit, for any
block size (contact, rest and slide in the run, truth with gaps, no contact, no task windows)."""

from __future__ import annotations

import itertools
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from imcic_ros.analysis import Samples, TaskWindows, analyze
from imcic_ros.analysis.streaming import Block, NotStreamable, StreamingAnalysis, counted_median, nonuniform_gradient
from imcic_ros.core.impedance import Impedance
from imcic_ros.sim.simulation import simulate


@pytest.fixture(scope="module")
def run() -> Samples:
    """The scenario's 20 s: free motion, impact, rest, slide, retract; truth with a gap of 37 samples."""
    s = simulate({}, {}, duration=20.0).samples
    for a in (s.x_true, s.dx_true, s.f_true):
        a[12_345:12_382] = np.nan
    return s


def _streamed(s: Samples, block: int, pieces: int, imp: Impedance, **kw: object) -> StreamingAnalysis:
    stream = StreamingAnalysis(imp, truth=s.has_truth, block=block, **kw)  # type: ignore[arg-type]
    fields = [s.t, s.x, s.dx, s.f_ext, s.xd, s.dxd, s.ddxd, s.tau, s.x_true, s.dx_true, s.f_true]
    cuts = np.linspace(0, len(s.t), pieces + 1).astype(int)
    for a, b in itertools.pairwise(cuts.tolist()):
        stream.add(Block(*(f[a:b] if len(f) else f for f in fields)))
    return stream


@pytest.mark.parametrize(("block", "pieces"), [(4, 2000), (1000, 7), (65_536, 1), (5_000, 20_000), (19_999, 3)])
def test_a_run_given_in_blocks_reports_what_analyze_reports_of_it_at_once(
    run: Samples, block: int, pieces: int
) -> None:
    imp = Impedance()
    limit = 0.8 * float(np.max(np.abs(run.tau)))  # some samples at or over it, most under
    want = analyze(run, imp, contact_threshold=0.5, effort_limit=limit)
    got = _streamed(run, block, pieces, imp, contact_threshold=0.5, effort_limit=limit).report()
    assert want.first_contact_s is not None and want.phases.rest and want.phases.slide
    assert want.sigma_true is not None and want.sigma_true.contact.rms is not None
    assert want.saturated_steps == int(np.count_nonzero(np.max(np.abs(run.tau), axis=1) >= limit)) > 0
    assert got.to_json() == want.to_json()


def test_without_contact_or_task_windows_the_figures_are_the_same(run: Samples) -> None:
    free = run.slice(0.0, 4.0)
    imp = Impedance((5.0, 5.0), (300.0, 300.0), (100.0, 100.0))
    for windows in (None, TaskWindows(1.0, 1.5, 2.5, 3.0)):
        want = analyze(free, imp, contact_threshold=1e6, windows=windows)
        assert want.first_contact_s is None
        assert _streamed(free, 100, 37, imp, contact_threshold=1e6, windows=windows).report() == want
    late = run.slice(4.0, 20.0)  # the first sample in contact comes in the first block
    assert _streamed(late, 64, 50, imp, windows=None).report() == analyze(late, imp, windows=None)


def test_exactly_uniform_sample_times_are_refused_for_the_caller_to_analyse_at_once() -> None:
    n = 300
    t = np.arange(n) * 0.5  # exact in binary: every period the same, np.gradient's other formula
    rows = np.column_stack([np.sin(t), np.cos(t)])
    s = Samples(t, rows, rows, rows, rows, rows, rows, rows)
    with pytest.raises(NotStreamable):
        _streamed(s, 16, 10, Impedance()).report()
    assert _streamed(s, 1000, 10, Impedance()).report() == analyze(s, Impedance())  # one block: analyze itself


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(1e-4, 1e-2), min_size=2, max_size=40),
    st.lists(st.floats(-1e3, 1e3), min_size=3, max_size=41),
)
def test_the_differences_are_np_gradients_bit_for_bit(steps: list[float], values: list[float]) -> None:
    n = min(len(steps) + 1, len(values))
    t = np.concatenate([[0.0], np.cumsum(steps)])[:n]
    if n < 3 or len(set(np.diff(t).tolist())) == 1:
        return
    f = np.column_stack([values[:n], values[::-1][:n]])
    assert np.array_equal(nonuniform_gradient(f, t), np.gradient(f, t, axis=0, edge_order=2))


@given(st.lists(st.sampled_from([1e-3, 0.0009999999999999998, 0.0010000000000000009, 2e-3]), min_size=1))
def test_the_median_of_counted_periods_is_np_median(periods: list[float]) -> None:
    assert counted_median(Counter(periods)) == float(np.median(periods))


@pytest.fixture(scope="module")
def switched_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The scenario's 20 s written as the recorder writes it (imcic_ros.synthetic_bag), with a law
    switch in the rest (5.5 s) and a payload change in the slide (9 s): three segments, contact,
    rest and slide."""
    from imcic_ros.sim.simulation import Event
    from imcic_ros.synthetic_bag import simulate_and_write

    bag = tmp_path_factory.mktemp("streaming") / "switched"
    events = [Event(5.5, "controller", {"law": "pb_ic"}), Event(9.0, "sim", {"payload_mass": 3.0})]
    simulate_and_write(bag, 20.0, events=events, markers=False)
    return bag


# `make test` reads the bag in blocks of 1,000 (several blocks a segment: the streaming path);
# blocks of 65,536 (a segment in one block: what every other bag test of `make test` goes
# through) and of 5 (a minute here) in `make test-long` only.
@pytest.mark.parametrize(
    ("block", "pair_every"),
    [
        pytest.param(65_536, 8192, marks=pytest.mark.long),
        (1000, 300),
        pytest.param(5, 7, marks=pytest.mark.long),
    ],
)
def test_a_bag_read_block_by_block_reports_what_the_whole_run_in_memory_reports(
    switched_bag: Path, monkeypatch: pytest.MonkeyPatch, block: int, pair_every: int
) -> None:
    from imcic_ros.analysis import streaming
    from imcic_ros.bags import analyze_bag, analyze_segments
    from imcic_ros.bags import streaming as bag_streaming

    monkeypatch.setattr(streaming, "BLOCK", block)
    monkeypatch.setattr(bag_streaming, "PAIR_EVERY", pair_every)
    want = [r for r, _ in analyze_segments(switched_bag)]
    assert [(r.law, r.payload_mass) for r in want] == [("imc_tde", 0.0), ("pb_ic", 0.0), ("pb_ic", 3.0)]
    assert want[0].first_contact_s is not None and want[0].phases.rest and want[2].phases.slide
    got = bag_streaming.analyze_streaming(switched_bag, None, None)  # not the fallback
    assert [r.to_json() for r in got] == [r.to_json() for r in want]
    assert analyze_bag(switched_bag) == got


def test_a_bag_whose_stamps_go_back_is_analysed_in_memory_with_the_same_reports(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from rosbags.rosbag2 import Reader

    from imcic_ros.bags import analyze_bag, analyze_segments, streaming
    from imcic_ros.bags.writer import BagWriter
    from imcic_ros.synthetic_bag import simulate_and_write

    src, bag = tmp_path / "src", tmp_path / "late"
    simulate_and_write(src, 2.0, markers=False)
    out = BagWriter(bag)
    with Reader(src) as r:
        for c in r.connections:
            out.add(c.topic, c.msgtype, c.ext.offered_qos_profiles)
        messages = [(c.topic, t, bytes(raw)) for c, t, raw in r.messages()]
    late = next(m for m in messages if m[0] == "/imcic/reference" and m[1] == 100_000_000)
    for topic, t, raw in messages:
        if (topic, t) != late[:2]:
            out.write(topic, t, raw)
    out.write(late[0], 1_500_000_000, late[2])  # the reference of 0.1 s logged at 1.5 s
    out.close()
    monkeypatch.setattr(streaming, "PAIR_EVERY", 100)
    with pytest.raises(streaming.NotInOrder):
        streaming.analyze_streaming(bag, None, None)
    assert analyze_bag(bag) == [r for r, _ in analyze_segments(bag)]
