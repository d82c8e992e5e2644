"""A realtime run of some minutes (marker `long`: `make test-long`): the nodes' memory stays
flat and the simulator reports each minute (the hour-equivalent figures come from
bench/bench_soak.py)."""

from __future__ import annotations

import pytest

from bench.bench_soak import soak_realtime

pytestmark = [pytest.mark.ros, pytest.mark.long]

MINUTES = 3.0


@pytest.mark.timeout(60 * MINUTES + 300)
def test_three_minutes_of_realtime_keep_both_nodes_memory_flat() -> None:
    rt = soak_realtime(MINUTES, 10.0)  # on a ROS domain of its own, its processes stopped by PID
    rss = [(t, a, b) for t, a, b in rt["samples"] if a and b]
    ref = next((a, b) for t, a, b in rss if t >= 60.0)  # start-up done
    last = rss[-1][1:]
    growth = (last[0] / ref[0] - 1.0, last[1] / ref[1] - 1.0)
    figures = f"RSS growth after the first minute: sim {growth[0]:+.1%}, controller {growth[1]:+.1%}; {rss}"
    print(figures)
    assert max(growth) < 0.05, figures
    assert len(rt["minutes"]) >= MINUTES - 1, rt["minutes"]  # one report a minute
    # It ran at 1 kHz (less where the loop fell behind and restarted its schedule, on a busy machine).
    assert rt["stats"]["steps"] >= 0.5 * 60_000 * MINUTES, rt["stats"]
