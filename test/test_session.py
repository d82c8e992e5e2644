"""One simulator, controller and recorder for many runs (experiment.Session), and the
recorder's bag-per-run `output` switch."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import yaml
from ros_probe import Probe, exe

from imcic_ros.analysis import analyze, contact_threshold_from, task_windows_from
from imcic_ros.bags import analyze_segments
from imcic_ros.errors import ParameterError
from imcic_ros.experiment import Session
from imcic_ros.sim.simulation import simulate

pytestmark = pytest.mark.ros

DURATION = 1.5
PB_IC_PAPER_GAINS = {"law": "pb_ic", "pb_ic.kp": [1e4, 1e4], "pb_ic.kv": [200.0, 200.0]}


def _in_process(controller: dict[str, Any], sim: dict[str, Any]) -> Any:
    """The in-process runner's report of the same run, t = 0 … DURATION as the bag holds it."""
    run = simulate(controller, {"duration": DURATION, **sim}, duration=DURATION + 0.001)
    return analyze(
        run.samples,
        run.controller.settings.law_config.impedance,
        contact_threshold=contact_threshold_from(run.sim_values),
        windows=task_windows_from(run.controller.values, run.sim_values),
    )


@pytest.mark.parametrize("composed", [False, True], ids=["three-processes", "composed"])
def test_runs_of_one_session_each_equal_a_fresh_in_process_run(
    composed: bool, ros_env: dict[str, str], tmp_path: Path
) -> None:
    # The payload and a PB-IC run with other gains come between two identical runs: if
    # anything of a run (law state, payload, gains, time, counters) carried over, the third
    # would differ from the first. Composed (the three nodes in one process), the runs are
    # the same to the bit.
    runs = [
        ({"law": "imc_tde"}, {"payload_mass": 0.0}),
        (PB_IC_PAPER_GAINS, {"payload_mass": 6.0}),
        ({"law": "imc_tde"}, {"payload_mass": 0.0}),
    ]
    sim_values = {"duration": DURATION, "command_timeout": 10.0}
    with Session(tmp_path / "session", sim=sim_values, composed=composed) as session:
        processes = set(session.pids)
        results = [session.run(tmp_path / f"run{i}", controller=c, sim=s) for i, (c, s) in enumerate(runs)]
        # A read-only parameter of the simulator belongs to the session: refused before anything.
        with pytest.raises(ParameterError, match=r"wall\.y cannot change between the runs of a session"):
            session.run(tmp_path / "other_wall", sim={"wall.y": 0.5})
        assert not (tmp_path / "other_wall").exists()
        # A bag folder that exists is refused too, and the session goes on.
        with pytest.raises(ParameterError, match="exists already"):
            session.run(tmp_path / "run0")
        again = session.run(tmp_path / "run3", controller={"law": "db_ic"})
    assert processes == ({"nodes"} if composed else {"sim", "controller", "recorder"})
    assert {p.stem for p in (tmp_path / "session" / "logs").glob("*.log")} == processes
    assert [r.sim_stats["run"] for r in (*results, again)] == [1, 2, 3, 4]
    for i, (result, (controller, sim)) in enumerate(zip(results, runs)):
        stats = result.sim_stats
        assert stats["steps"] == 1500 and stats["zero_torque_steps"] == 0 and stats["late_steps"] == 0
        meta = yaml.safe_load((result.bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        counts = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
        for topic in ("/joint_states", "/ft_sensor/wrench", "/imcic/reference", "/imcic/ground_truth"):
            assert counts[topic] == 1501, (result.bag, topic, counts[topic])
        # One clock per state (t = 0 … 1.5 s); after a reset, its clock (t = 0) comes first.
        assert counts["/clock"] == 1501 + (i > 0), (result.bag, counts["/clock"])
        (report, _), *rest = analyze_segments(result.bag)
        assert rest == [] and report.law == controller["law"] and report.payload_mass == sim["payload_mass"]
        assert report.profile == "paper"
        assert report.notes == ()  # both nodes' parameters are in the bag
        offline = _in_process(controller, sim)
        assert report.samples == offline.samples
        assert report.max_free_deviation_mm == pytest.approx(offline.max_free_deviation_mm, rel=1e-12)
        assert report.sigma["free"].rms == pytest.approx(offline.sigma["free"].rms, rel=1e-9)
        assert report.sigma["free"].max == pytest.approx(offline.sigma["free"].max, rel=1e-9)
    assert results[2].sim_stats["final_q"] == results[0].sim_stats["final_q"]
    assert results[1].sim_stats["final_q"] != results[0].sim_stats["final_q"]
    assert analyze_segments(again.bag)[0][0].law == "db_ic"


def test_recorder_output_switches_bags_and_refuses_a_path_that_exists(
    probe: Probe, ros_env: dict[str, str], start_process: Any, tmp_path: Path
) -> None:
    first, second, taken = tmp_path / "first", tmp_path / "second", tmp_path / "taken"
    taken.mkdir()
    rec = start_process([*exe("recorder_node"), "--ros-args", "-p", f"output:={first}"], env=ros_env, name="recorder")
    assert probe.spin_until(lambda: first.is_dir(), 60.0)
    (refused,) = probe.set_parameters("imcic_recorder", {"output": str(taken)})
    assert not refused.successful and "exists already" in refused.reason
    assert probe.get_parameters("imcic_recorder", ["output"]) == [str(first)]
    assert not (first / "metadata.yaml").exists()  # still recording the first bag
    (ok,) = probe.set_parameters("imcic_recorder", {"output": str(second)})
    assert ok.successful and second.is_dir()  # created at once, taken over at the next pause
    assert probe.spin_until(lambda: (first / "metadata.yaml").is_file(), 10.0)
    (idle,) = probe.set_parameters("imcic_recorder", {"output": ""})
    assert idle.successful
    assert probe.spin_until(lambda: (second / "metadata.yaml").is_file(), 10.0)
    assert start_process.stop(rec) == 0


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"sim": {"wait_for_subscribers": 1}}, "sim parameter wait_for_subscribers is set by the runner"),
        ({"controller": {"wait_for_subscribers": 1}}, "controller parameter wait_for_subscribers is set by"),
    ],
)
def test_what_the_session_sets_itself_is_refused_before_anything_starts(
    tmp_path: Path, kwargs: Any, message: str
) -> None:
    with pytest.raises(ParameterError, match=message):
        Session(tmp_path / "session", **kwargs)
    assert not (tmp_path / "session" / "logs").exists()
