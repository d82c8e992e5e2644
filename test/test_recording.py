"""Runs recorded by recorder_node and read back: rosbags, the mcap readers, the analysis,
recovery after SIGKILL, segments at a law switch, and bags that are not runs."""

from __future__ import annotations

import os
import signal
import statistics
import time
from pathlib import Path
from typing import Any

import pytest
from rcl_interfaces.msg import ParameterEvent
from ros_probe import Probe, exe
from rosgraph_msgs.msg import Clock

from imcic_ros.analysis import analyze
from imcic_ros.bags import BagError, analyze_bag, open_bag
from imcic_ros.bags.writer import GROUND_TRUTH_TOPIC, TOPICS, typestore
from imcic_ros.core.impedance import Impedance
from imcic_ros.sim.simulation import simulate

pytestmark = pytest.mark.ros


def _record(start_process: Any, ros_env: dict[str, str], bag: Path, duration: float, *sim_args: str) -> tuple[Any, Any]:
    rec = start_process([*exe("recorder_node"), "--ros-args", "-p", f"output:={bag}"], env=ros_env, name="recorder")
    ctl = start_process(exe("controller_node"), env=ros_env, name="controller")
    sim = start_process(
        # A lockstep run that waits for every command (the default 0.1 s is short on a loaded
        # machine, and a zero-torque step would make it another run than the in-process one).
        [
            *exe("sim_node"),
            "--ros-args",
            "-p",
            f"duration:={duration}",
            "-p",
            "wait_for_subscribers:=2",
            "-p",
            "command_timeout:=10.0",
            *sim_args,
        ],
        env=ros_env,
        name="sim",
    )
    return rec, (ctl, sim)


def test_recorded_run_reads_back_everywhere_and_its_analysis_equals_the_in_process_runner(
    ros_env: dict[str, str], start_process: Any, tmp_path: Path
) -> None:
    bag = tmp_path / "run"
    rec, (ctl, sim) = _record(start_process, ros_env, bag, 4.5)
    assert sim.wait(timeout=120) == 0
    assert start_process.stop(rec) == 0
    start_process.stop(ctl)
    assert (bag / "metadata.yaml").is_file()

    from rosbags.highlevel import AnyReader

    # Log times are sim time: a /clock is logged at its own time, every other message at the
    # last /clock that came before it, so within one period of its stamp in most cases (the
    # simulator sends a state before the clock of the same step; the controller's answers to a
    # state can come after the next step's clock). Not in all: a reliable
    # reader holds back what arrived after a lost sample until the sample is sent again (tens
    # of ms), which puts a message after later clocks, or a clock after later messages.
    gaps: dict[str, list[int]] = {}
    logged: dict[str, list[int]] = {}
    with AnyReader([bag], default_typestore=typestore()) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        for conn, log_ns, raw in reader.messages(connections=reader.connections):
            msg = reader.deserialize(raw, conn.msgtype)  # every message decodes
            stamp = msg.clock if conn.topic == "/clock" else getattr(getattr(msg, "header", None), "stamp", None)
            logged.setdefault(conn.topic, []).append(log_ns)
            if stamp is not None and conn.topic != "/imcic/markers":
                gaps.setdefault(conn.topic, []).append(stamp.sec * 1_000_000_000 + stamp.nanosec - log_ns)
    assert set(gaps.pop("/clock")) == {0}
    for topic, seen in gaps.items():
        assert abs(statistics.median(seen)) <= 1_000_000, (topic, statistics.median(seen))
    for topic, times in logged.items():  # the bag's order is the log time's: sim time of the run
        assert 0 <= times[0] and times[-1] <= 4_500_000_000, (topic, times[0], times[-1])
    # The sim published 4501 states (t = 0 … 4.5 s); none was lost on the way to the bag.
    for topic in (
        "/joint_states",
        "/ft_sensor/wrench",
        "/clock",
        "/effort_controller/commands",
        "/imcic/reference",
        "/imcic/impedance_error",
        GROUND_TRUTH_TOPIC,
    ):
        assert counts[topic] == 4501, (topic, counts[topic])
    assert counts["/parameter_events"] >= 2 and set(counts) <= set(TOPICS)

    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with (bag / "run.mcap").open("rb") as f:
        decoded = [
            m
            for _, _, _, m in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
                topics=["/joint_states"]
            )
        ]
    assert len(decoded) == 4501 and list(decoded[-1].name) == ["joint1", "joint2"]

    (report,) = analyze_bag(bag)
    offline = analyze(simulate({}, {}, duration=4.501).samples, Impedance())  # t = 0 … 4.5 s, as the bag
    for key in ("max_free_deviation_mm", "impact_force_n", "first_contact_s", "samples"):
        assert getattr(report, key) == pytest.approx(getattr(offline, key), rel=1e-12), key
    for phase in ("free", "impact"):
        assert report.sigma[phase].rms == pytest.approx(offline.sigma[phase].rms, rel=1e-9)
    assert report.law == "imc_tde" and report.payload_mass == 0.0 and report.notes == ()
    # Ideal sensors by default: the measurement is the truth, so σ from either is the same
    # (4.5 s: the rest and the slide are still to come).
    assert report.contact_threshold_n == 0.0 and report.phases.slide == ()
    assert report.sigma_true is not None
    for phase in ("free", "impact", "contact"):
        for stat in ("rms", "max"):
            got, want = getattr(report.sigma_true[phase], stat), getattr(report.sigma[phase], stat)
            assert got == pytest.approx(want, rel=1e-9), (phase, stat)


@pytest.mark.serial  # a bound in wall-clock time
def test_bag_of_a_sigkilled_recorder_is_recovered_and_loses_at_most_one_second(
    probe: Probe, ros_env: dict[str, str], start_process: Any, tmp_path: Path
) -> None:
    # In realtime at 100 Hz of wall clock, which the recorder keeps up with even on a busy
    # machine: what it loses is then its own unflushed data (flush_period, 0.5 s). Behind a
    # loop that runs faster than it records (lockstep, or 1 kHz on a loaded machine), it also
    # loses what had not reached it yet (docs/runs.md).
    bag = tmp_path / "killed"
    clocks = probe.record(Clock, "/clock")
    rec, (_ctl, _sim) = _record(start_process, ros_env, bag, 8.0, "-p", "mode:=realtime", "-p", "rate_hz:=100.0")
    assert probe.spin_until(lambda: bool(clocks) and clocks[-1].clock.sec >= 3, 120.0)
    killed_at = clocks[-1].clock.sec + clocks[-1].clock.nanosec * 1e-9
    os.kill(rec.pid, signal.SIGKILL)
    rec.wait(timeout=10)
    assert not (bag / "metadata.yaml").exists()
    _, note = open_bag(bag)
    assert note is not None and "recovered" in note
    (report,) = analyze_bag(bag)
    assert report.t_end is not None and report.t_end > killed_at - 1.0, f"kept up to {report.t_end} s of {killed_at} s"
    assert (bag / "killed.mcap.truncated").is_file()
    assert open_bag(bag)[1] is None  # recovered once, a plain bag from then on


def test_law_switch_recorded_mid_run_is_analysed_as_two_segments(
    probe: Probe, ros_env: dict[str, str], start_process: Any, tmp_path: Path
) -> None:
    bag = tmp_path / "switch"
    clocks = probe.record(Clock, "/clock")
    # 10 s: the probe, behind the 1 kHz /clock on a loaded machine, may hear 4 s when the run is at 6.
    rec, (_ctl, sim) = _record(start_process, ros_env, bag, 10.0, "-p", "payload_mass:=6.0")
    assert probe.spin_until(lambda: bool(clocks) and clocks[-1].clock.sec >= 4, 120.0)
    assert probe.set_parameters("imcic_controller", {"law": "pb_ic"})[0].successful
    assert sim.wait(timeout=120) == 0
    start_process.stop(rec)
    reports = analyze_bag(bag)
    assert [r.law for r in reports] == ["imc_tde", "pb_ic"]
    assert [r.payload_mass for r in reports] == [6.0, 6.0]
    assert [r.segment for r in reports] == [0, 1] and reports[0].t_end is not None
    assert 4.0 <= reports[0].t_end == pytest.approx(reports[1].t_start, abs=2e-3)
    assert reports[0].first_contact_s == pytest.approx(3.907, abs=2e-3)  # the default law's, in-process too
    # In contact from the switch to the end: one contact interval spanning the segment.
    assert len(reports[1].contact_intervals) == 1


def test_paths_that_are_not_runs_get_clear_errors(tmp_path: Path) -> None:
    with pytest.raises(BagError, match="no such folder"):
        analyze_bag(tmp_path / "nothing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(BagError, match=r"neither metadata\.yaml nor an \.mcap"):
        analyze_bag(tmp_path / "empty")
    from rosbags.rosbag2 import StoragePlugin, Writer

    store = typestore()
    foreign = tmp_path / "foreign"
    with Writer(foreign, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection("/chatter", "std_msgs/msg/String", typestore=store)
        msg = store.types["std_msgs/msg/String"](data="hello")
        w.write(conn, 1, bytes(store.serialize_cdr(msg, "std_msgs/msg/String")))
    with pytest.raises(BagError, match=r"not a run of imcic_ros: it has no /joint_states.*its topics: /chatter"):
        analyze_bag(foreign)


def test_recorder_and_controller_each_read_the_clock_once_and_follow_it(
    probe: Probe, ros_env: dict[str, str], start_process: Any, tmp_path: Path
) -> None:
    """rclpy's TimeSource would give each node a /clock reader of its own, with a Python
    callback per message; the recorder reads /clock for the bag, and that reader is its clock
    (nodes.sim_clock.SimClock): one reader per node. Their node clocks still follow /clock:
    the recorder's snapshot of the parameters and the controller's /parameter_events carry
    the sim time."""
    rec = start_process([*exe("recorder_node"), "--ros-args", "-p", f"output:={tmp_path / 'bag'}"], env=ros_env)
    ctl = start_process(exe("controller_node"), env=ros_env, name="controller")
    clock = probe.publisher(Clock, "/clock")

    def readers() -> dict[str, int]:
        counts: dict[str, int] = {}
        for info in probe.node.get_subscriptions_info_by_topic("/clock"):
            counts[info.node_name] = counts.get(info.node_name, 0) + 1
        return counts

    # Each node is in the graph with the TimeSource's /clock reader first, which its SimClock
    # then removes and replaces; the probe hears of each change on its own, and under load a
    # moment apart. So the count is read once the nodes are up (the recorder has the
    # controller's parameters: it runs, and has long met the node) and the /clock readers of
    # the graph have stayed the same for a second.
    assert probe.spin_until(
        lambda: "recorded the parameters of /imcic_controller" in start_process.log(rec), 30.0
    ), start_process.log(rec)
    seen: dict[str, Any] = {"readers": None, "since": 0.0}

    def settled() -> bool:
        now = sorted((i.node_name, bytes(i.endpoint_gid)) for i in probe.node.get_subscriptions_info_by_topic("/clock"))
        if now != seen["readers"]:
            seen.update(readers=now, since=time.monotonic())
        nodes = {name for name, _ in now}
        return {"imcic_recorder", "imcic_controller"} <= nodes and time.monotonic() - seen["since"] >= 1.0

    assert probe.spin_until(settled, 30.0), readers()
    assert readers()["imcic_recorder"] == 1 and readers()["imcic_controller"] == 1, readers()
    # The change is made now that the recorder has the controller's parameters: a change made
    # before it subscribed would be nowhere in the bag.
    events = probe.record(ParameterEvent, "/parameter_events")
    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = 7, 250_000_000
    for _ in range(20):  # best effort on the controller's side: a few, to be sure one arrives
        clock.publish(msg)
        probe.spin_for(0.05)
    assert probe.set_parameters("imcic_controller", {"effort_rate_limit": 4000.0})[0].successful
    assert probe.spin_until(lambda: any(e.node == "/imcic_controller" and e.changed_parameters for e in events), 10.0)
    (event,) = [e for e in events if e.node == "/imcic_controller" and e.changed_parameters]
    assert (event.stamp.sec, event.stamp.nanosec) == (7, 250_000_000)
    assert start_process.stop(rec) == 0
    start_process.stop(ctl)
    from rosbags.highlevel import AnyReader

    with AnyReader([tmp_path / "bag"], default_typestore=typestore()) as reader:
        logged = {c.topic: [t for _, t, _ in reader.messages(connections=[c])] for c in reader.connections}
    assert set(logged["/clock"]) == {7_250_000_000}
    # The change at 7.25 s; the snapshot of the controller's parameters at 0 or 7.25 s (when
    # the recorder found the node: before or after the first clock).
    assert 7_250_000_000 in set(logged["/parameter_events"]) <= {0, 7_250_000_000}
