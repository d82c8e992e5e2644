"""imcic_ros.experiment.host_pauses: the late steps found in the simulator's step marks, the
machine's pauses seen by the CPU watchers, and which late steps those pauses explain (the
realtime benchmark's attribution)."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest

from imcic_ros.experiment.host_pauses import LONG_PERIOD_S, Pauses, cpu_steal_ticks, explain, late_steps, watching

MS = 1_000_000


def _pauses(by_cpu: dict[int, list[tuple[float, float]]], periods: int = 1000) -> Pauses:
    """Pauses from (start ms, length ms) per CPU."""
    return Pauses(
        {cpu: periods for cpu in by_cpu},
        {cpu: np.array([int(s * MS) for s, _ in rows], dtype=np.int64) for cpu, rows in by_cpu.items()},
        {cpu: np.array([int(n * MS) for _, n in rows], dtype=np.int64) for cpu, rows in by_cpu.items()},
    )


def test_a_tick_interval_without_a_command_is_a_late_step_and_one_with_a_command_is_not() -> None:
    ticks = {k: k * MS for k in range(8)}  # states published at 0..7 ms (stamp k)
    # answers 0.3 ms after each state, but none to the states of 2 and 3 ms
    commands = {k: k * MS + 300_000 for k in (0, 1, 4, 5, 6)}
    late = late_steps(ticks, commands)
    assert late.tolist() == [[2 * MS, 3 * MS], [3 * MS, 4 * MS]]
    # Before the first command nothing counts as late, as in the simulator's late_steps.
    assert late_steps(ticks, {5: 5 * MS + 300_000}).tolist() == [[6 * MS, 7 * MS]]


def test_an_answer_arriving_after_the_next_tick_leaves_that_step_late_and_serves_the_next() -> None:
    ticks = {k: k * MS for k in range(5)}
    commands = {0: 300_000, 1: 1 * MS + 1_100_000, 3: 3 * MS + 400_000}
    # The answer to state 1 came at 2.1 ms: the step at 2 ms had none (late); the simulator applies
    # it at 3 ms (newer than the command in force: fresh), though state 2 was never answered.
    assert late_steps(ticks, commands).tolist() == [[1 * MS, 2 * MS]]


def test_late_steps_overlapping_a_pause_of_any_cpu_are_explained_and_the_others_are_not() -> None:
    late = np.array([[10 * MS, 11 * MS], [11 * MS, 12 * MS], [40 * MS, 41 * MS], [70 * MS, 71 * MS]])
    pauses = _pauses({0: [(9.5, 2.5)], 1: [(68.0, 1.5)]})
    # 10-11 and 11-12 inside CPU 0's pause, 70-71 within a period after CPU 1's; 40-41 in none
    assert explain(late, pauses.windows()) == 3
    assert explain(late, pauses.windows(), slack_ns=0) == 2
    assert explain(late, _pauses({0: []}).windows()) == 0


def test_pauses_of_the_two_cpus_merge_where_they_overlap_and_count_the_ticks_they_swallowed() -> None:
    pauses = _pauses({0: [(10.0, 5.0), (50.0, 1.5)], 1: [(12.0, 6.0)]}, periods=20_000)
    assert pauses.windows().tolist() == [[10 * MS, 18 * MS], [50 * MS, 51 * MS + 500_000]]
    assert pauses.long_share(0) == 2 / 20_000
    # ceil((length − 1.2 ms) / 1 ms) ticks: CPU 0: 4 + 1; any CPU: 7 (10-18 ms) + 1
    assert pauses.missed_share(0, 20.0) == 5 / 20_000
    assert pauses.missed_share_any(20.0) == 8 / 20_000
    assert LONG_PERIOD_S == 1.2e-3


@pytest.mark.process  # python -m imcic_ros.experiment.host_pauses
def test_the_watchers_run_on_every_cpu_and_see_a_stopped_watcher_as_a_pause_of_its_cpu() -> None:
    cpus = sorted(os.sched_getaffinity(0))
    with watching(priority=0) as watchers:
        time.sleep(0.2)
        stopped = watchers.processes[0]
        os.kill(stopped.popen.pid, signal.SIGSTOP)  # the watcher's CPU "taken away" for 50 ms
        time.sleep(0.05)
        os.kill(stopped.popen.pid, signal.SIGCONT)
        time.sleep(0.2)
    pauses = watchers.pauses
    assert pauses is not None and sorted(pauses.periods) == cpus
    for cpu in cpus:  # about 0.45 s at 1 kHz, less what the stop took
        assert 200 <= pauses.periods[cpu] <= 1000, pauses.periods
        assert all(n > LONG_PERIOD_S * 1e9 for n in pauses.lengths_ns[cpu])
    assert pauses.lengths_ns[cpus[0]].max() >= 50 * MS, pauses.lengths_ns
    assert all(0.0 <= v < 1.0 for v in pauses.steal.values()), pauses.steal


def test_steal_is_read_per_cpu_from_the_eighth_value_of_proc_stat(tmp_path: Path) -> None:
    stat = tmp_path / "stat"
    stat.write_text(
        "cpu  135982 0 36825 462821 442 0 263 2451 0 0\n"
        "cpu0 60046 0 18392 239217 119 0 55 1196 0 0\n"
        "cpu1 76384 0 18486 224096 324 0 208 1255 0 0\n"
        "intr 1 2 3\n"
    )
    assert cpu_steal_ticks(stat) == {0: 1196, 1: 1255}
    assert cpu_steal_ticks(tmp_path / "missing") == {}
