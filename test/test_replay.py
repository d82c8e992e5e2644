"""`imcic replay`: small real bags written with rosbags, replayed over ROS 2 to a probe node
(each test on its own ROS_DOMAIN_ID, every process stopped by PID at teardown)."""

from __future__ import annotations

import itertools
import math
import os
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from ros_probe import RECORD_QOS, Probe
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from imcic_ros.cli import build_parser
from imcic_ros.errors import ImcicError, ParameterError
from imcic_ros.interface import SENSOR_QOS
from imcic_ros.nodes.replay_node import NODE_NAME, replay, replay_qos

JS, WRENCH, CLOCK = "/joint_states", "/ft_sensor/wrench", "/clock"
T0_NS = 500_000_000  # the test bags start at sim time 0.5 s, not 0
STEP_NS = 1_000_000  # 1 ms
TYPES = {JS: JointState, WRENCH: WrenchStamped, CLOCK: Clock}

#: `imcic replay` as a process: the command line's own entry point.
RUNNER = """
import sys
from imcic_ros.cli import main
sys.exit(main(sys.argv[1:]))
"""


def _qos(reliability: QosReliability, durability: QosDurability, depth: int = 1000) -> Qos:
    zero = QosTime(0, 0)
    return Qos(QosHistory.KEEP_LAST, depth, reliability, durability, zero, zero, QosLiveliness.AUTOMATIC, zero, False)


def write_bag(
    path: Path, steps: int = 200, step_ns: int = STEP_NS, wrench_qos: Qos | None = None
) -> dict[str, list[tuple[int, bytes]]]:
    """A bag like a recorded run: per step a /clock, a /joint_states and (every other step) a
    /ft_sensor/wrench, logged at their sim time; returns (log time ns, CDR bytes) per topic."""
    store = get_typestore(Stores.ROS2_JAZZY)
    t = store.types
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    conns = {
        CLOCK: writer.add_connection(CLOCK, "rosgraph_msgs/msg/Clock", typestore=store),
        JS: writer.add_connection(
            JS,
            "sensor_msgs/msg/JointState",
            typestore=store,
            offered_qos_profiles=[_qos(QosReliability.RELIABLE, QosDurability.VOLATILE)],
        ),
        WRENCH: writer.add_connection(
            WRENCH,
            "geometry_msgs/msg/WrenchStamped",
            typestore=store,
            offered_qos_profiles=[wrench_qos] if wrench_qos is not None else [],
        ),
    }
    written: dict[str, list[tuple[int, bytes]]] = {topic: [] for topic in conns}

    def put(topic: str, ns: int, msg: Any, msgtype: str) -> None:
        data = bytes(store.serialize_cdr(msg, msgtype))
        writer.write(conns[topic], ns, data)
        written[topic].append((ns, data))

    for k in range(steps):
        ns = T0_NS + k * step_ns
        stamp = t["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
        put(CLOCK, ns, t["rosgraph_msgs/msg/Clock"](clock=stamp), "rosgraph_msgs/msg/Clock")
        js = t["sensor_msgs/msg/JointState"](
            header=t["std_msgs/msg/Header"](stamp=stamp, frame_id=""),
            name=["joint1", "joint2"],
            position=np.array([math.sin(0.01 * k), math.cos(0.01 * k)]),
            velocity=np.array([0.01 * k, -0.02 * k]),
            effort=np.array([1.5 * k, -0.5]),
        )
        put(JS, ns, js, "sensor_msgs/msg/JointState")
        if k % 2 == 0:
            vec = t["geometry_msgs/msg/Vector3"]
            wrench = t["geometry_msgs/msg/WrenchStamped"](
                header=t["std_msgs/msg/Header"](stamp=stamp, frame_id="base_link"),
                wrench=t["geometry_msgs/msg/Wrench"](
                    force=vec(x=0.1 * k, y=-3.0 * k, z=0.0), torque=vec(x=0, y=0, z=k)
                ),
            )
            put(WRENCH, ns, wrench, "geometry_msgs/msg/WrenchStamped")
    writer.close()
    return written


def _ns(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _record_raw(probe: Probe, topics: tuple[str, ...] = (JS, WRENCH, CLOCK)) -> dict[str, list[bytes]]:
    """Raw subscriptions: what arrives is the CDR bytes as sent, so a replay that re-serialised
    (FastCDR leaves padding bytes uninitialised) would not compare equal to the bag."""
    got: dict[str, list[bytes]] = {}
    for topic in topics:
        store: list[bytes] = got.setdefault(topic, [])
        probe.node.create_subscription(TYPES[topic], topic, store.append, RECORD_QOS, raw=True)
    return got


def _in_thread(**kwargs: Any) -> tuple[threading.Thread, dict[str, Any]]:
    """replay(**kwargs) in a thread (its own rclpy context), so that the probe can spin meanwhile."""
    result: dict[str, Any] = {}

    def run() -> None:
        try:
            result["counts"] = replay(**kwargs)
        except BaseException as err:
            result["error"] = err

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread, result


def _finish(probe: Probe, thread: threading.Thread, result: dict[str, Any]) -> dict[str, int]:
    assert probe.spin_until(lambda: not thread.is_alive(), 60.0), "replay did not finish"
    if "error" in result:
        raise result["error"]
    counts: dict[str, int] = result["counts"]
    return counts


@pytest.mark.ros
def test_replay_republishes_every_message_in_order_with_the_recorded_bytes(
    probe: Probe, ros_env: dict[str, str], start_process: Any, tmp_path: Path
) -> None:
    bag = tmp_path / "run"
    written = write_bag(bag)
    got = _record_raw(probe)
    cmd = [sys.executable, "-c", RUNNER, "replay", str(bag), "--rate", "4", "--wait-for-subscribers", "20"]
    proc = start_process(cmd, env=ros_env, name="replay")
    assert probe.spin_until(lambda: proc.poll() is not None, 60.0), "replay did not finish"
    assert proc.returncode == 0, start_process.log(proc)
    assert probe.spin_until(lambda: all(len(got[t]) >= len(written[t]) for t in written), 10.0), {
        t: len(v) for t, v in got.items()
    }
    probe.spin_for(0.2)
    for topic, recorded in written.items():
        # Every message, in order, byte for byte: the recorded CDR went out unchanged.
        assert got[topic] == [data for _, data in recorded], topic
    clock = [_ns(deserialize_message(data, Clock).clock) for data in got[CLOCK]]
    assert clock == [ns for ns, _ in written[CLOCK]]
    assert all(b > a for a, b in itertools.pairwise(clock)), "/clock must be monotonic"
    log = start_process.log(proc)
    assert "published 500 messages on 3 topics" in log
    assert "s sim" in log  # the progress bar on stderr


@pytest.mark.ros
def test_topics_filter_publishes_only_those_with_a_clock_from_their_log_times(
    probe: Probe, ros_env: dict[str, str], tmp_path: Path
) -> None:
    bag = tmp_path / "run"
    written = write_bag(bag)
    got = _record_raw(probe)
    thread, result = _in_thread(bag=bag, rate=4.0, topics=[WRENCH], wait_for_subscribers=20.0)
    counts = _finish(probe, thread, result)
    assert counts == {WRENCH: 100, CLOCK: 100}
    assert probe.spin_until(lambda: len(got[WRENCH]) >= 100 and len(got[CLOCK]) >= 100, 10.0)
    probe.spin_for(0.3)
    assert got[JS] == []
    assert got[WRENCH] == [data for _, data in written[WRENCH]]
    # /clock was filtered out: a /clock precedes each message, from its log time.
    assert [_ns(deserialize_message(d, Clock).clock) for d in got[CLOCK]] == [ns for ns, _ in written[WRENCH]]


@pytest.mark.ros
def test_no_clock_publishes_no_clock_at_all(probe: Probe, ros_env: dict[str, str], tmp_path: Path) -> None:
    bag = tmp_path / "run"
    written = write_bag(bag, steps=50)
    got = _record_raw(probe)
    thread, result = _in_thread(bag=bag, rate=4.0, clock=False, wait_for_subscribers=20.0)
    assert _finish(probe, thread, result) == {JS: 50, WRENCH: 25}
    assert probe.spin_until(lambda: len(got[JS]) >= 50 and len(got[WRENCH]) >= 25, 10.0)
    probe.spin_for(0.3)
    assert got[CLOCK] == []
    assert got[JS] == [data for _, data in written[JS]]


@pytest.mark.ros
def test_waiting_for_subscribers_ends_soon_after_a_listener_of_some_topics_appeared(
    probe: Probe, ros_env: dict[str, str], tmp_path: Path
) -> None:
    bag = tmp_path / "run"
    written = write_bag(bag, steps=50)
    got = _record_raw(probe, topics=(JS,))
    began = time.monotonic()
    thread, result = _in_thread(bag=bag, rate=4.0, wait_for_subscribers=20.0)
    assert _finish(probe, thread, result) == {CLOCK: 50, JS: 50, WRENCH: 25}
    assert time.monotonic() - began < 10.0, "it waited for subscribers of every topic"
    assert probe.spin_until(lambda: len(got[JS]) >= 50, 10.0)
    assert got[JS] == [data for _, data in written[JS]]


@pytest.mark.ros
def test_start_skips_the_earlier_part(probe: Probe, ros_env: dict[str, str], tmp_path: Path) -> None:
    bag = tmp_path / "run"
    written = write_bag(bag)
    got = _record_raw(probe)
    reports: list[tuple[float, float]] = []
    thread, result = _in_thread(
        bag=bag, rate=4.0, start=0.15, progress=lambda t, d: reports.append((t, d)), wait_for_subscribers=20.0
    )
    counts = _finish(probe, thread, result)
    begin = T0_NS + 150 * STEP_NS
    expected = {topic: [data for ns, data in recorded if ns >= begin] for topic, recorded in written.items()}
    assert counts == {topic: len(v) for topic, v in expected.items()} == {CLOCK: 50, JS: 50, WRENCH: 25}
    assert probe.spin_until(lambda: all(len(got[t]) >= len(expected[t]) for t in expected), 10.0)
    probe.spin_for(0.3)
    assert got == expected
    assert _ns(deserialize_message(got[CLOCK][0], Clock).clock) == begin
    # Progress in s of sim time from the bag's beginning, of its whole duration.
    assert reports[0][0] >= 0.15 and reports[-1] == pytest.approx((0.199, 0.199))


class _VirtualTime:
    """`time` for the replay module: `sleep` advances `monotonic` at once (and is noted)."""

    def __init__(self) -> None:
        self.offset = 0.0
        self.slept: list[float] = []

    def monotonic(self) -> float:
        return time.monotonic() + self.offset

    def sleep(self, seconds: float) -> None:
        self.slept.append(seconds)
        self.offset += seconds

    def __getattr__(self, name: str) -> Any:
        return getattr(time, name)


@pytest.mark.ros
@pytest.mark.parametrize("rate", [1.0, 4.0, 0.5])
def test_the_replay_keeps_the_recorded_timeline_scaled_by_the_rate(
    rate: float, ros_node: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """On a virtual clock, not the wall clock (a loaded machine would decide the result): the
    last message goes out at its recorded time / rate after the first, and none before its
    time, so the waits add up to the span / rate less the real time the publishing took (at
    most), and never to more than the span / rate."""
    import imcic_ros.nodes.replay_node as replay_module

    bag = tmp_path / "run"
    write_bag(bag, steps=601, step_ns=10 * STEP_NS)  # 6 s of sim time
    clock = _VirtualTime()
    monkeypatch.setattr(replay_module, "time", clock)
    began = time.monotonic()
    replay(bag, rate=rate, context=ros_node.context)
    real = time.monotonic() - began
    span = 6.0 / rate
    assert span - real <= sum(clock.slept) <= span + 1e-6, (sum(clock.slept), span, real)


@pytest.mark.ros
@pytest.mark.parametrize(
    ("sig", "started_ignoring"),
    [(signal.SIGINT, False), (signal.SIGTERM, False), (signal.SIGINT, True)],
    ids=["SIGINT", "SIGTERM", "SIGINT-after-starting-with-it-ignored"],
)
def test_a_signal_stops_the_replay_cleanly_and_the_recorded_qos_is_offered(
    sig: signal.Signals,
    started_ignoring: bool,
    probe: Probe,
    ros_env: dict[str, str],
    start_process: Any,
    tmp_path: Path,
) -> None:
    """started_ignoring: the replay starts with SIGINT ignored, as a background job of a
    non-interactive shell does; `kill -INT` must stop it all the same."""
    bag = tmp_path / "run"
    write_bag(
        bag,
        steps=1000,
        step_ns=10 * STEP_NS,
        wrench_qos=_qos(QosReliability.BEST_EFFORT, QosDurability.TRANSIENT_LOCAL),
    )
    states = probe.record(JointState, JS)
    best_effort = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.BEST_EFFORT)
    probe.node.create_subscription(WrenchStamped, WRENCH, lambda m: None, best_effort)
    probe.record(Clock, CLOCK)
    ignore = "import signal; signal.signal(signal.SIGINT, signal.SIG_IGN)\n" if started_ignoring else ""
    cmd = [sys.executable, "-c", ignore + RUNNER, "replay", str(bag), "--wait-for-subscribers", "20", "--quiet"]
    proc = start_process(cmd, env=ros_env, name="replay")
    assert probe.spin_until(lambda: len(states) >= 20, 30.0), start_process.log(proc)

    def offered_now() -> dict[str, list[Any]]:
        return {
            topic: [i for i in probe.node.get_publishers_info_by_topic(topic) if i.node_name == NODE_NAME]
            for topic in (JS, WRENCH)
        }

    # Each publisher is discovered on its own: the joint states flowing says nothing yet of
    # the wrench's publisher in this node's graph (a loaded machine showed that gap).
    assert probe.spin_until(lambda: all(offered_now().values()), 10.0), offered_now()
    offered = offered_now()
    assert offered[WRENCH][0].qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
    assert offered[WRENCH][0].qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert offered[JS][0].qos_profile.reliability == ReliabilityPolicy.RELIABLE
    sent = time.monotonic()
    os.kill(proc.pid, sig)
    assert probe.spin_until(lambda: proc.poll() is not None, 10.0), "replay ignored the signal"
    assert time.monotonic() - sent < 5.0
    assert proc.returncode == 0, start_process.log(proc)
    assert "published" in start_process.log(proc)
    probe.spin_for(0.3)
    stopped_at = len(states)
    probe.spin_for(0.3)
    assert 20 <= len(states) == stopped_at < 1000


@pytest.mark.ros
def test_bad_input_gives_a_clear_error_and_publishes_nothing(
    probe: Probe, ros_env: dict[str, str], tmp_path: Path
) -> None:
    bag = tmp_path / "run"
    write_bag(bag, steps=20)
    got = _record_raw(probe)
    ctx = probe.node.context
    (tmp_path / "empty").mkdir()
    (tmp_path / "notes.txt").write_text("not a bag")
    for path in (tmp_path / "missing", tmp_path / "empty", tmp_path / "notes.txt"):
        with pytest.raises(ImcicError, match="no rosbag2 bag at"):
            replay(path, context=ctx)
    silent = Writer(tmp_path / "silent", version=9, storage_plugin=StoragePlugin.MCAP)
    silent.open()
    silent.add_connection(JS, "sensor_msgs/msg/JointState", typestore=get_typestore(Stores.ROS2_JAZZY))
    silent.close()
    with pytest.raises(ImcicError, match="holds no messages"):
        replay(tmp_path / "silent", context=ctx)
    with pytest.raises(
        ParameterError, match=r"/nope not in the bag; it holds /clock, /ft_sensor/wrench, /joint_states"
    ):
        replay(bag, topics=[JS, "/nope"], context=ctx)
    for rate in (0.0, -1.0, math.nan):
        with pytest.raises(ParameterError, match="must be a finite number > 0"):
            replay(bag, rate=rate, context=ctx)
    with pytest.raises(ParameterError, match="past the bag's end"):
        replay(bag, start=1.0, context=ctx)
    with pytest.raises(ParameterError, match="must be ≥ 0"):
        replay(bag, start=-0.1, context=ctx)
    with pytest.raises(ParameterError, match="--no-clock"):
        replay(bag, topics=[CLOCK], clock=False, context=ctx)
    probe.spin_for(1.0)
    assert got == {JS: [], WRENCH: [], CLOCK: []}
    assert NODE_NAME not in probe.node.get_node_names()


@pytest.mark.ros
def test_bag_without_metadata_is_recovered_or_refused(ros_env: dict[str, str], ros_node: Any, tmp_path: Path) -> None:
    """A recorder that was SIGKILLed leaves no metadata.yaml: imcic_ros.bags.open_bag recovers
    such a bag before it is replayed."""
    bag = tmp_path / "killed"
    write_bag(bag, steps=10)
    (bag / "metadata.yaml").unlink()
    assert replay(bag, rate=100.0, context=ros_node.context) == {CLOCK: 10, JS: 10, WRENCH: 5}
    assert (bag / "metadata.yaml").is_file()


def test_qos_follows_the_recorded_offers() -> None:
    assert replay_qos([]).reliability == ReliabilityPolicy.RELIABLE
    assert replay_qos([]).depth == SENSOR_QOS.depth  # nothing recorded: the loop's own QoS
    be = replay_qos([_qos(QosReliability.BEST_EFFORT, QosDurability.TRANSIENT_LOCAL, depth=7)])
    assert (be.reliability, be.durability, be.history, be.depth) == (
        ReliabilityPolicy.BEST_EFFORT,
        DurabilityPolicy.TRANSIENT_LOCAL,
        HistoryPolicy.KEEP_LAST,
        7,
    )
    mixed = replay_qos(
        [
            _qos(QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL),
            _qos(QosReliability.BEST_EFFORT, QosDurability.VOLATILE),
        ]
    )
    assert (mixed.reliability, mixed.durability) == (ReliabilityPolicy.BEST_EFFORT, DurabilityPolicy.VOLATILE)
    unknown = _qos(QosReliability.UNKNOWN, QosDurability.UNKNOWN, depth=0)._replace(history=QosHistory.UNKNOWN)
    fallback = replay_qos([unknown])
    assert (fallback.reliability, fallback.durability, fallback.depth) == (
        ReliabilityPolicy.RELIABLE,
        DurabilityPolicy.VOLATILE,
        SENSOR_QOS.depth,
    )


def test_parser_takes_the_documented_options() -> None:
    parser = build_parser()
    args = parser.parse_args(
        ["replay", "B", "--rate", "2", "--start", "1.5", "--topics", JS, WRENCH, "--no-clock", "--quiet"]
    )
    assert (args.bag, args.rate, args.start, args.topics, args.no_clock, args.quiet) == (
        "B",
        2.0,
        1.5,
        [JS, WRENCH],
        True,
        True,
    )
    defaults = parser.parse_args(["replay", "B"])
    assert (defaults.rate, defaults.start, defaults.topics, defaults.no_clock, defaults.quiet, defaults.loop) == (
        1.0,
        0.0,
        None,
        False,
        False,
        False,
    )
    assert callable(defaults.func)
    # `ros2 bag play`'s spellings mean the same.
    ros2 = parser.parse_args(["replay", "B", "-r", "2", "--start-offset", "1.5", "--clock", "-l", "--topics", JS])
    assert (ros2.rate, ros2.start, ros2.no_clock, ros2.loop, ros2.topics) == (2.0, 1.5, False, True, [JS])
    assert parser.parse_args(["replay", "B", "--clock", "100"]).clock_hz == 100.0


def test_the_command_raises_the_projects_error_for_cli_main_to_print(tmp_path: Path) -> None:
    args = build_parser().parse_args(["replay", str(tmp_path / "missing"), "--quiet"])
    with pytest.raises(ImcicError, match="no rosbag2 bag at"):
        args.func(args)


def test_imcic_replay_exits_2_with_the_reason_once_wired(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from imcic_ros import cli

    argv = ["replay", str(tmp_path / "missing"), "--quiet"]
    assert cli.main(argv) == 2
    assert "imcic replay: no rosbag2 bag at" in capsys.readouterr().err
