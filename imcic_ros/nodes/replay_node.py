"""`imcic replay BAG`: republish a recorded run at its recorded timing, like
`ros2 bag play --clock`, so that other ROS 2 tools can be pointed at a recorded run.

The recorded CDR bytes go out unchanged (no deserialise/serialise round trip) on the topics
as recorded (a run recorded under the namespace /arm2 goes out on /arm2/joint_states ... and
its clock on /arm2/clock), each topic with the QoS its publisher offered when it was recorded,
from node `imcic_replay`. Log times are sim time (the recorder runs with use_sim_time), so a
message logged at t goes out at wall time (t − t_first − start)/rate after the replay begins.
What is published is planned from the bag first (`bags.replay_plan`).
"""

from __future__ import annotations

import importlib
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosReliability
from rosbags.rosbag2 import Reader

from imcic_ros.bags.replay_plan import ReplayPlan, open_reader, plan_replay
from imcic_ros.core.sim_time import NS_PER_S
from imcic_ros.errors import ParameterError

if TYPE_CHECKING:
    from rclpy.context import Context
    from rclpy.qos import QoSProfile

__all__ = ["NODE_NAME", "message_type", "replay", "replay_qos"]

#: Name of the node that publishes the replayed topics.
NODE_NAME = "imcic_replay"

#: Wall time between two progress reports, s.
PROGRESS_INTERVAL_S = 0.1
#: How long the end of a replay waits for reliable subscribers to acknowledge the last
#: messages before the node goes away, s.
ACK_TIMEOUT_S = 5.0
#: Once a first subscriber has matched, how long its other subscriptions may still take to
#: match, s: discovery brings a participant's endpoints within a few ms of each other.
DISCOVERY_SETTLE_S = 0.5


def replay(
    bag: Path,
    rate: float = 1.0,
    start: float = 0.0,
    topics: Sequence[str] | None = None,
    clock: bool = True,
    progress: Callable[[float, float], None] | None = None,
    context: Context | None = None,
    *,
    wait_for_subscribers: float = 0.0,
) -> dict[str, int]:
    """Republish the bag at `bag` at its recorded sim timing; return messages published per topic.

    rate: speed factor (> 0; 2 = twice as fast). start: s of sim time from the bag's first
    message; earlier messages are skipped. topics: the topics to publish (default: all).
    clock: publish the clock: the recorded one (/clock, or NS/clock of a run recorded in the
    namespace NS), or, where it was not recorded or is not among `topics`, one from each
    message's log time just before that message, on the clock of the bag's run namespace;
    False publishes no clock at all. progress(t, duration): called about every 0.1 s and at the end with the
    position t in the bag and its duration, s of sim time. context: an initialised rclpy
    context to create the node in (default: a context of its own, shut down at the end).
    wait_for_subscribers: before the first message, wait up to this long (wall s) until every
    topic has a subscriber, or 0.5 s after the first subscriber appeared, so that a listener
    started before the replay does not miss its beginning.
    At the end it waits up to ACK_TIMEOUT_S for reliable subscribers to acknowledge the last
    messages. A KeyboardInterrupt (SIGINT) ends the replay early; the counts so far are returned.
    Raises ParameterError for a bad rate, start or topic and BagError for a path that is not a
    readable bag, both before anything is published.
    """
    if not (math.isfinite(rate) and rate > 0.0):
        raise ParameterError(f"rate = {rate} must be a finite number > 0 (1 = recorded speed, 2 = twice as fast)")
    if not (math.isfinite(start) and start >= 0.0):
        raise ParameterError(f"start = {start} s must be ≥ 0 (s of sim time from the bag's beginning)")
    if not (math.isfinite(wait_for_subscribers) and wait_for_subscribers >= 0.0):
        raise ParameterError(f"wait_for_subscribers = {wait_for_subscribers} s must be ≥ 0")
    bag = Path(bag)
    notes: list[str] = []
    reader = open_reader(bag, notes)
    try:
        plan = plan_replay(bag, reader, start, topics, clock, message_type)
        plan.notes = notes
        return _play(reader, plan, rate, progress, context, wait_for_subscribers)
    finally:
        reader.close()


def replay_qos(profiles: Sequence[Qos]) -> QoSProfile:
    """The QoS to republish a topic with, from the profiles its recorded publishers offered.

    Best effort if any recorded offer was, transient local only if every one was (as ros2 bag
    play adapts); history and depth as recorded. Without a recorded profile, or where a field was not
    recorded (unknown, system default), nodes.qos.QOS's: reliable, volatile, keep last
    10,000. Deadline, lifespan and liveliness stay at their defaults.
    """
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    from imcic_ros.nodes.qos import QOS

    if not profiles:
        return QoSProfile(history=QOS.history, depth=QOS.depth, reliability=QOS.reliability, durability=QOS.durability)
    reliability = ReliabilityPolicy.RELIABLE
    if any(p.reliability is QosReliability.BEST_EFFORT for p in profiles):
        reliability = ReliabilityPolicy.BEST_EFFORT
    durability = DurabilityPolicy.VOLATILE
    if all(p.durability is QosDurability.TRANSIENT_LOCAL for p in profiles):
        durability = DurabilityPolicy.TRANSIENT_LOCAL
    if any(p.history is QosHistory.KEEP_ALL for p in profiles):
        return QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=reliability, durability=durability)
    depths = [p.depth for p in profiles if p.history is QosHistory.KEEP_LAST and p.depth > 0]
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=max(depths) if depths else QOS.depth,
        reliability=reliability,
        durability=durability,
    )


def message_type(msgtype: str) -> type | None:
    """The Python class of `pkg/msg/Name`, or None if that package is not installed."""
    package, _, name = msgtype.rpartition("/")
    try:
        cls = getattr(importlib.import_module(package.replace("/", ".")), name)
    except (ImportError, AttributeError, ValueError):
        return None
    return cls if isinstance(cls, type) else None


def _play(
    reader: Reader,
    plan: ReplayPlan,
    rate: float,
    progress: Callable[[float, float], None] | None,
    context: Context | None,
    wait_for_subscribers: float,
) -> dict[str, int]:
    """Create the node and its publishers, then publish on the recorded timeline."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rosgraph_msgs.msg import Clock

    from imcic_ros.nodes.dds import use_dds_profile
    from imcic_ros.nodes.qos import QOS

    counts = {topic: 0 for topic, _ in plan.msg_types}
    if plan.synth_clock:
        counts[plan.clock_topic] = 0
    if not plan.connections:
        return counts
    own = context is None
    ctx = rclpy.Context() if context is None else context
    if own:
        use_dds_profile()
        rclpy.init(context=ctx)
    node = None
    try:
        node = rclpy.create_node(NODE_NAME, context=ctx, start_parameter_services=False)
        log = node.get_logger()
        for note in plan.notes:
            log.warning(note)
        for skipped in plan.skipped:
            log.warning(f"not replaying {skipped}: message type not installed")
        pubs = {
            key: node.create_publisher(plan.msg_types[key], key[0], replay_qos(plan.profiles[key]))
            for key in plan.msg_types
        }
        pub_of = {cid: pubs[key] for cid, key in plan.key_of.items()}
        topic_of = {cid: key[0] for cid, key in plan.key_of.items()}
        clock_pub = node.create_publisher(Clock, plan.clock_topic, QOS) if plan.synth_clock else None
        everyone = [*pubs.values(), *([clock_pub] if clock_pub is not None else [])]
        duration = (plan.last_ns - plan.first_ns) / NS_PER_S
        ns_to_wall = 1.0 / (rate * NS_PER_S)
        last_clock = -1
        next_report = 0.0
        try:
            if wait_for_subscribers > 0.0:
                _await_subscribers(everyone, ctx, wait_for_subscribers, log)
            t0 = time.monotonic()
            for conn, t_ns, data in reader.messages(plan.connections, start=plan.begin_ns):
                delay = t0 + (t_ns - plan.begin_ns) * ns_to_wall - time.monotonic()
                if delay > 0.0:
                    time.sleep(delay)
                if not ctx.ok():
                    return counts
                if clock_pub is not None and t_ns > last_clock:
                    stamp = Clock()
                    stamp.clock.sec, stamp.clock.nanosec = divmod(t_ns, NS_PER_S)
                    clock_pub.publish(stamp)
                    counts[plan.clock_topic] += 1
                    last_clock = t_ns
                pub_of[conn.id].publish(data)
                counts[topic_of[conn.id]] += 1
                if progress is not None and (now := time.monotonic()) >= next_report:
                    progress((t_ns - plan.first_ns) / NS_PER_S, duration)
                    next_report = now + PROGRESS_INTERVAL_S
            if progress is not None:
                progress(duration, duration)
            _await_acks(everyone, ctx, ACK_TIMEOUT_S)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        return counts
    finally:
        if node is not None:
            node.destroy_node()
        if own:
            rclpy.try_shutdown(context=ctx)


def _await_subscribers(pubs: Sequence[Any], ctx: Context, timeout: float, log: Any) -> None:
    """Wait until every publisher has a subscriber, or DISCOVERY_SETTLE_S after the first one
    got one (a tool that listens to some topics only), or at most `timeout` s."""
    deadline = time.monotonic() + timeout
    settling = False
    while ctx.ok():
        matched = [p.get_subscription_count() > 0 for p in pubs]
        if all(matched):
            return
        if any(matched) and not settling:
            deadline = min(deadline, time.monotonic() + DISCOVERY_SETTLE_S)
            settling = True
        if time.monotonic() >= deadline:
            if not settling:
                log.warning(f"no subscriber after {timeout:g} s; starting anyway")
            return
        time.sleep(0.01)


def _await_acks(pubs: Sequence[Any], ctx: Context, timeout: float) -> None:
    """Wait up to `timeout` s until reliable subscribers have acknowledged every message, so
    that destroying the node loses none in flight. Fast DDS acknowledges on its heartbeat,
    every 3 s by default, so this can take that long; it waits in short slices so that
    SIGINT still ends it at once."""
    from rclpy.duration import Duration

    slice_ = Duration(nanoseconds=50_000_000)
    deadline = time.monotonic() + timeout
    pending = [p for p in pubs if p.get_subscription_count() > 0]
    while pending and ctx.ok() and time.monotonic() < deadline:
        pending = [p for p in pending if not p.wait_for_all_acked(slice_)]
