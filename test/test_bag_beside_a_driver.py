"""A run recorded beside an arm's driver is analysed as its controller read it: the same
in-process run, written once the simulator's way (joint1/joint2, sim-time stamps, one stamp for
all) and once as a driver's run (`synthetic_bag.DriverLayout`: other joint names, elbow first,
wall-clock stamps, the wrench stamped 0.3 ms apart, a biased force, the tool frame, task time
after an approach), reports the same figures through both `read_recording` and the streaming
path, within float rounding. Each feature has its own test."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from imcic_ros.analysis import analyze, task_windows_from
from imcic_ros.analysis.streaming import NotStreamable
from imcic_ros.bags import BagError, analyze_bag, analyze_segments, read_recording
from imcic_ros.bags.controller_inputs import TaskClock
from imcic_ros.core.impedance import Impedance
from imcic_ros.core.parameters import CONTROLLER_NODE, SIM_NODE, defaults
from imcic_ros.core.sim_time import NS_PER_S as NS
from imcic_ros.sim.simulation import Run, simulate
from imcic_ros.synthetic_bag import DriverLayout, write_run

DURATION = 16.5  # s: free motion, impact, contact, rest, the slide (6–15 s) and the hold after it
WALL = 1_700_000_000 * NS  # a wall clock's stamps
NAMES = ("shoulder", "elbow")
#: Keys that name the bag, not the run.
_FILE_KEYS = ("bag", "name")
#: The segment's metadata, which `analyze` alone does not know.
_RUN_KEYS = ("segment", "t_start", "t_end", "group", "law", "payload_mass", "label", "profile", "notes")


@pytest.fixture(scope="module")
def run() -> Run:
    return simulate({}, {}, duration=DURATION)


@pytest.fixture(scope="module")
def plain(run: Run, tmp_path_factory: pytest.TempPathFactory) -> list[dict[str, Any]]:
    """The reports of the run written the simulator's way."""
    bag = write_run(tmp_path_factory.mktemp("plain") / "bag", run, markers=False)
    reports = [r.to_json() for r, _ in analyze_segments(bag)]
    assert len(reports) == 1 and reports[0]["first_contact_s"] is not None
    assert reports[0]["phases"]["rest"] and reports[0]["phases"]["slide"] and reports[0]["impact_force_n"] > 0
    assert "task_origin_s" not in reports[0]  # the simulator's task time is its stamps'
    return reports


def _driver_bag(
    tmp_path: Path,
    run: Run,
    layout: DriverLayout,
    controller: dict[str, Any] | None = None,
    sim: dict[str, Any] | None = None,
) -> Path:
    start = {"controller": controller or {}, "sim": sim or {}}
    return write_run(tmp_path / "bag", run, start, markers=False, driver=layout)


def _both_paths(bag: Path, monkeypatch: pytest.MonkeyPatch, streams: bool = True) -> list[list[dict[str, Any]]]:
    """The reports of `bag` read whole and block by block (small blocks; no fallback unless
    `streams` is false, when the streaming path must refuse it for `analyze_bag` to read it whole)."""
    from imcic_ros.analysis import streaming
    from imcic_ros.bags import streaming as bag_streaming

    monkeypatch.setattr(streaming, "BLOCK", 4096)
    monkeypatch.setattr(bag_streaming, "PAIR_EVERY", 2999)  # takes fall between any two messages of a step
    whole = [r.to_json() for r, _ in analyze_segments(bag)]
    if not streams:
        with pytest.raises(NotStreamable):
            bag_streaming.analyze_streaming(bag, None, None)
        return [whole, [r.to_json() for r in analyze_bag(bag)]]
    streamed = [r.to_json() for r in bag_streaming.analyze_streaming(bag, None, None)]
    return [whole, streamed]


def _trimmed_task(ctl: dict[str, Any]) -> dict[str, Any]:
    """The default task without its first knot (the rest at it), its times 1 s earlier."""
    return {
        "trajectory.times": [t - 1.0 for t in ctl["trajectory.times"][1:]],
        "trajectory.x": ctl["trajectory.x"][1:],
        "trajectory.y": ctl["trajectory.y"][1:],
    }


def _leaves(value: Any, path: str = "") -> dict[str, Any]:
    if isinstance(value, dict):
        return {k: v for key, item in value.items() for k, v in _leaves(item, f"{path}.{key}").items()}
    if isinstance(value, (list, tuple)):
        return {k: v for i, item in enumerate(value) for k, v in _leaves(item, f"{path}[{i}]").items()}
    return {path: value}


def _times_shifted(report: dict[str, Any], dt: float) -> dict[str, Any]:
    """`report` with its times (of the samples' clock) moved by `dt` s."""
    out = dict(report, t_start=report["t_start"] + dt, t_end=report["t_end"] + dt)
    if out["first_contact_s"] is not None:
        out["first_contact_s"] += dt
    out["contact_intervals"] = [[a + dt, b + dt] for a, b in report["contact_intervals"]]
    out["phases"] = {p: [[a + dt, b + dt] for a, b in spans] for p, spans in report["phases"].items()}
    out["task_windows"] = {k: v + dt for k, v in report["task_windows"].items()}
    return out


def _assert_reports_match(
    got: list[dict[str, Any]], want: list[dict[str, Any]], origin_s: float | None = None, dt: float = 0.0
) -> None:
    """`got` are `want` (moved by `dt` s) within float rounding, with `task_origin_s` = origin_s."""
    assert len(got) == len(want)
    for g, w in zip(got, want):
        assert g.get("task_origin_s") == origin_s
        g = {k: v for k, v in g.items() if k not in (*_FILE_KEYS, "task_origin_s")}
        w = {k: v for k, v in _times_shifted(w, dt).items() if k not in _FILE_KEYS}
        gl, wl = _leaves(g), _leaves(w)
        assert gl.keys() == wl.keys()
        for key, expected in wl.items():
            value = gl[key]
            if isinstance(expected, float) and not isinstance(value, bool):
                np.testing.assert_allclose(value, expected, rtol=1e-9, atol=1e-12, err_msg=key)
            else:
                assert value == expected, key


def test_joints_are_read_by_the_controllers_joints_parameter_in_any_order(
    run: Run, plain: list[dict[str, Any]], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    layout = DriverLayout(joints=NAMES, elbow_first=True)
    bag = _driver_bag(tmp_path, run, layout, {"joints": list(NAMES)}, {"joints": list(NAMES)})
    for reports in _both_paths(bag, monkeypatch):
        _assert_reports_match(reports, plain)
        assert reports[0]["sigma_true"] == plain[0]["sigma_true"]  # the truth by the simulator's names
    unnamed = _driver_bag(tmp_path / "unnamed", run, layout)  # the controller's joints left at joint1/joint2
    with pytest.raises(BagError, match="shoulder"):
        read_recording(unnamed)


def test_wall_clock_stamps_are_analysed_on_the_task_time_of_the_references(
    run: Run, plain: list[dict[str, Any]], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    bag = _driver_bag(tmp_path, run, DriverLayout(stamp_offset_ns=WALL))
    for reports in _both_paths(bag, monkeypatch):
        _assert_reports_match(reports, plain, origin_s=WALL / NS)
    rec = read_recording(bag)
    assert rec.task_origin_ns == WALL
    np.testing.assert_array_equal(rec.samples.t, run.samples.t)  # the task time, exactly


@pytest.mark.parametrize("offset_ns", [300_000, -300_000])
def test_a_wrench_stamped_apart_is_paired_with_the_nearest_within_max_age(
    run: Run, plain: list[dict[str, Any]], tmp_path: Path, monkeypatch: pytest.MonkeyPatch, offset_ns: int
) -> None:
    # On the wall clock: a stamp is never before 0, and the wrench of the first state may be earlier.
    layout = DriverLayout(stamp_offset_ns=WALL, wrench_offset_ns=offset_ns)
    bag = _driver_bag(tmp_path, run, layout, {"wrench.pairing": "latest", "wrench.max_age": 0.01})
    for reports in _both_paths(bag, monkeypatch):
        _assert_reports_match(reports, plain, origin_s=WALL / NS)
        assert reports[0]["samples"] == plain[0]["samples"]
    by_stamp = _driver_bag(tmp_path / "stamp", run, layout)  # wrench.pairing stamp: no state has its wrench
    with pytest.raises(BagError, match="0 complete measurements"):
        read_recording(by_stamp)


def test_the_force_bias_is_taken_off_by_the_controllers_ft_offset(
    run: Run, plain: list[dict[str, Any]], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    bag = _driver_bag(tmp_path, run, DriverLayout(force_bias=(5.0, 5.0)), {"ft.offset": [5.0, 5.0]})
    for reports in _both_paths(bag, monkeypatch):
        _assert_reports_match(reports, plain)


def test_a_tare_during_the_run_changes_the_offset_from_its_time_on(
    run: Run, plain: list[dict[str, Any]], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    layout = DriverLayout(force_bias=(5.0, 5.0), tare=(2.0, (5.5, 7.0)))  # a drift of the bias, then a tare
    bag = _driver_bag(tmp_path, run, layout, {"ft.offset": [5.0, 5.0]})
    for reports in _both_paths(bag, monkeypatch):
        _assert_reports_match(reports, plain)  # one segment: a tare is no change of the experiment


def test_a_force_in_the_tool_frame_is_rotated_into_base_link(
    run: Run, plain: list[dict[str, Any]], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    layout = DriverLayout(tool_frame=True, force_bias=(1.0, -2.0))
    bag = _driver_bag(tmp_path, run, layout, {"wrench.frame": "tool", "ft.offset": [1.0, -2.0]})
    for reports in _both_paths(bag, monkeypatch):
        _assert_reports_match(reports, plain)


def test_a_run_beside_a_driver_reports_what_the_plain_run_reports(
    run: Run, plain: list[dict[str, Any]], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    layout = DriverLayout(
        joints=NAMES, elbow_first=True, stamp_offset_ns=WALL, wrench_offset_ns=300_000, force_bias=(0.0, 5.0)
    )
    controller = {"joints": list(NAMES), "wrench.pairing": "latest", "ft.offset": [0.0, 5.0], "use_sim_time": False}
    bag = _driver_bag(tmp_path, run, layout, controller, {"joints": list(NAMES)})
    for reports in _both_paths(bag, monkeypatch):
        _assert_reports_match(reports, plain, origin_s=WALL / NS)
        report, want = reports[0], plain[0]
        for key in ("first_contact_s", "impact_force_n", "max_free_deviation_mm"):
            np.testing.assert_allclose(report[key], want[key], rtol=1e-9, err_msg=key)


def test_an_approach_before_the_task_is_free_motion_at_negative_task_time(
    run: Run, plain: list[dict[str, Any]], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The run's first second (the arm at rest at the first knot) stands for an approach: the task
    # is the plain one without its first knot, its times 1 s earlier, and starts at the run's 1 s.
    task = {**_trimmed_task(defaults(CONTROLLER_NODE)), "reference.approach_time": 1.0}
    bag = _driver_bag(tmp_path, run, DriverLayout(stamp_offset_ns=WALL, task_start_ns=NS), task)
    for reports in _both_paths(bag, monkeypatch):
        _assert_reports_match(reports, plain, origin_s=(WALL + NS) / NS, dt=-1.0)
        assert reports[0]["t_start"] == -1.0 and reports[0]["phases"]["free"][0][0] == -1.0
    rec = read_recording(bag)
    assert np.count_nonzero(rec.samples.t < 0.0) == 1000  # the approach's samples, all of them analysed


def test_a_task_started_after_a_hold_is_its_segments_time(
    run: Run, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The controller holds for the run's first second, then runs the plain task without its
    # first knot (its times 1 s earlier): on sim time, as the simulator's own run would be.
    ctl = defaults(CONTROLLER_NODE)
    task = _trimmed_task(ctl)
    bag = _driver_bag(tmp_path, run, DriverLayout(hold_until=1.0), {**task, "reference.source": "hold"})
    for reports in _both_paths(bag, monkeypatch, streams=False):  # a task started again: not streamed
        assert [r["segment"] for r in reports] == [0, 1]
        hold, done = reports
        assert "task_origin_s" not in hold and hold["t_start"] == 0.0  # the hold: the stamps' time
        assert done["task_origin_s"] == 1.0 and done["t_start"] == 0.0
        assert any("restarted 1" in note for note in done["notes"])
        later = run.samples.slice(1.0, np.inf)
        offline = analyze(
            replace(later, t=later.t - 1.0),
            Impedance(ctl["impedance.mass"], ctl["impedance.damping"], ctl["impedance.stiffness"]),
            windows=task_windows_from({**ctl, **task}, defaults(SIM_NODE)),
            effort_limit=ctl["effort_limit"],  # N·m per joint
        ).to_json()
        _assert_reports_match([done], [offline | {k: done[k] for k in (*_FILE_KEYS, *_RUN_KEYS)}], origin_s=1.0)
        assert done["task_windows"]["approach_end"] == 4.0 and done["phases"]["slide"] == [[5.0, 14.0]]


def test_a_low_passed_force_is_said_in_the_notes(run: Run, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    bag = _driver_bag(tmp_path, run, DriverLayout(), {"ft.filter_cutoff": 50.0})
    for reports in _both_paths(bag, monkeypatch):
        assert any("ft.filter_cutoff" in note for note in reports[0]["notes"])


def test_the_task_origin_is_the_stamp_of_task_time_zero_and_none_for_the_simulators_runs() -> None:
    keys = np.arange(5, dtype=np.int64) * 1_000_000 + WALL
    clock = TaskClock()
    clock.see(keys, np.zeros(5))  # a bag recorded before the task time was written
    assert clock.origin == 0
    clock.see(keys - WALL, (keys - WALL).astype(float))  # the simulator's own run: task time = stamp
    assert clock.origin == 0 and clock.note() is None
    beside = TaskClock()
    beside.see(keys, (keys - WALL - 2_000_000).astype(float))  # an approach of 2 ms
    assert beside.origin == WALL + 2_000_000 and beside.restarts == 0
    beside.see(keys + 10_000_000, (keys - WALL).astype(float))  # activated again
    assert beside.origin == WALL + 2_000_000 and beside.restarts == 1 and "restarted 1" in (beside.note() or "")
    assert beside.origin_at(WALL + 9_000_000) == WALL + 2_000_000  # the first task's
    assert beside.origin_at(WALL + 11_000_000) == WALL + 10_000_000  # the second's
