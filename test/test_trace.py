"""The step marks of the nodes (imcic_ros.nodes.trace) behind bench_ros's latency budget."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from ros_probe import exe

from imcic_ros.nodes.trace import ENV, StepTrace, load


def test_marks_are_saved_per_name_and_stamp_and_an_unset_trace_writes_nothing(tmp_path: Path) -> None:
    trace = StepTrace("/ns/imcic_sim", str(tmp_path))
    trace.mark("state_out", 1_000_000, at_ns=5)
    trace.mark("state_out", 2_000_000, at_ns=7)
    trace.mark("state_out", 2_000_000, at_ns=9)  # a state answered twice keeps its first mark
    trace.mark("command_in", 1_000_000)
    path = trace.save()
    assert path == tmp_path / "ns_imcic_sim.npz"
    marks = load(path)
    assert marks["state_out"] == {1_000_000: 5, 2_000_000: 7}
    assert list(marks["command_in"]) == [1_000_000]
    off = StepTrace("/imcic_sim", "")
    off.mark("state_out", 1)
    assert not off.enabled and off.save() is None


@pytest.mark.ros
def test_both_nodes_mark_every_step_of_a_lockstep_run_in_order(
    ros_env: dict[str, str], start_process: Any, tmp_path: Path
) -> None:
    env = dict(ros_env, **{ENV: str(tmp_path)})
    ctl = start_process(exe("controller_node"), env=env, name="controller")
    sim = start_process([*exe("sim_node"), "--ros-args", "-p", "duration:=0.3"], env=env, name="sim")
    assert sim.wait(timeout=60) == 0, start_process.log(sim)
    start_process.stop(ctl)
    sim_marks, ctl_marks = load(tmp_path / "imcic_sim.npz"), load(tmp_path / "imcic_controller.npz")
    steps = set(sim_marks["state_out"])
    assert len(steps) == 301, "t = 0 … 0.3 s"
    answered = steps - {max(steps)}  # the last state is published, not stepped
    for name in ("state_in", "wrench_in", "command_out_begin", "command_out"):
        assert set(ctl_marks[name]) >= answered, name
    assert set(sim_marks["command_in"]) >= answered
    for k in answered:  # one clock for both processes: each stage after the one before
        chain = (
            sim_marks["state_out_begin"][k],
            ctl_marks["wrench_in"][k],  # the wrench goes first
            ctl_marks["state_in"][k],
            ctl_marks["command_out_begin"][k],
            sim_marks["command_in"][k],
        )
        assert list(chain) == sorted(chain), k
        # A publish call returns once every reader has the message: the reader may be first.
        assert sim_marks["state_out"][k] > sim_marks["state_out_begin"][k]
        assert ctl_marks["command_out"][k] > ctl_marks["command_out_begin"][k]
