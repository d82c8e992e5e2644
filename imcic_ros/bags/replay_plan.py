"""What a replay of a bag publishes (`imcic replay`, `nodes.replay_node`): the request checked
against the bag before anything is published, and the plan that comes of it (the connections
to read, the topics and their recorded QoS, the time span, whether to generate a clock).

Which message types are installed is the ROS side's to say: `plan_replay` asks the
`message_type` it is given.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from rosbags.interfaces import Connection, ConnectionExtRosbag2, Qos
from rosbags.rosbag2 import Reader, ReaderError

from imcic_ros.bags.recovery import BagError, open_bag
from imcic_ros.bags.writer import run_namespaces
from imcic_ros.core.sim_time import NS_PER_S
from imcic_ros.errors import ImcicError, ParameterError
from imcic_ros.interface import CLOCK, MESSAGE_TYPES, qualified

__all__ = ["CLOCK_TOPIC", "CLOCK_TYPE", "ReplayPlan", "open_reader", "plan_replay"]

#: The clock of a run in the root namespace; a bag of a run under /arm2 has /arm2/clock.
CLOCK_TOPIC = qualified("", CLOCK)
CLOCK_TYPE = MESSAGE_TYPES[CLOCK]


@dataclass
class ReplayPlan:
    """What to publish: the connections to read, a publisher key per connection, and times in ns."""

    connections: list[Connection]
    key_of: dict[int, tuple[str, str]]  # connection id → (topic, msgtype)
    msg_types: dict[tuple[str, str], type]
    profiles: dict[tuple[str, str], list[Qos]]  # the QoS its recorded publishers offered
    synth_clock: bool  # publish a clock from each message's log time
    first_ns: int  # log time of the bag's first message
    begin_ns: int  # first_ns + start
    last_ns: int  # log time of the bag's last message
    clock_topic: str = CLOCK_TOPIC  # where the generated clock goes: the run's namespace's clock
    skipped: list[str] = field(default_factory=list)  # topics whose message type is not installed
    notes: list[str] = field(default_factory=list)  # what opening the bag had to say (a recovery)


def open_reader(bag: Path, notes: list[str]) -> Reader:
    """An open rosbags Reader of the bag folder `bag`, recovered first (`open_bag`) if its
    recorder was killed; what the recovery says goes into `notes`."""
    folder, note = open_bag(bag)
    if note:
        notes.append(note)
    reader = Reader(folder)
    try:
        reader.open()
    except (ReaderError, OSError, ValueError, KeyError) as err:
        raise BagError(f"cannot read the bag at {folder}: {err}") from err
    return reader


def plan_replay(
    bag: Path,
    reader: Reader,
    start: float,
    topics: Sequence[str] | None,
    clock: bool,
    message_type: Callable[[str], type | None],
) -> ReplayPlan:
    """Check the request (`nodes.replay_node.replay`'s `start`, `topics` and `clock`) against
    the bag open in `reader`; raise before anything is published. `message_type`: the class of
    a message type, or None if it is not installed."""
    conns = list(reader.connections)
    recorded = sorted({c.topic for c in conns})
    clocks = {c.topic for c in conns if c.msgtype == CLOCK_TYPE}  # /clock, or /arm2/clock ...
    if not conns or reader.end_time <= reader.start_time:
        raise BagError(f"the bag at {bag} holds no messages")
    first_ns, last_ns = reader.start_time, reader.end_time - 1  # rosbags' end_time is after the last
    duration = (last_ns - first_ns) / NS_PER_S
    begin_ns = first_ns + round(start * NS_PER_S)
    if begin_ns > last_ns:
        raise ParameterError(f"start = {start} s is past the bag's end: it holds {duration:.3f} s of sim time")
    if topics is not None:
        if not topics:
            raise ParameterError(f"no topics given; the bag holds {', '.join(recorded)}")
        unknown = sorted(set(topics) - set(recorded))
        if unknown:
            raise ParameterError(
                f"topic{'s' if len(unknown) > 1 else ''} {', '.join(unknown)} not in the bag; "
                f"it holds {', '.join(recorded)}"
            )
        if not clock and clocks & set(topics):
            named = ", ".join(sorted(clocks & set(topics)))
            raise ParameterError(f"{named} is among the topics but the clock is switched off (--no-clock)")
        wanted = set(topics)
    else:
        wanted = set(recorded) - (clocks if not clock else set())
    # A generated clock goes where the run's own clock was: the namespace of its run topics.
    namespaces = run_namespaces(recorded)
    clock_topic = qualified(namespaces[0], CLOCK) if len(namespaces) == 1 else CLOCK_TOPIC
    plan = ReplayPlan([], {}, {}, {}, False, first_ns, begin_ns, last_ns, clock_topic)
    for conn in conns:
        if conn.topic not in wanted:
            continue
        key = (conn.topic, conn.msgtype)
        if key not in plan.msg_types:
            cls = message_type(conn.msgtype)
            if cls is None:
                if topics is not None:
                    raise ImcicError(
                        f"cannot publish {conn.topic}: its message type {conn.msgtype} is not installed; "
                        "install its package or leave the topic out of --topics"
                    )
                plan.skipped.append(f"{conn.topic} ({conn.msgtype})")
                continue
            plan.msg_types[key] = cls
            profiles: list[Qos] = []
            for c in conns:
                if (c.topic, c.msgtype) == key and isinstance(c.ext, ConnectionExtRosbag2):
                    profiles.extend(c.ext.offered_qos_profiles)
            plan.profiles[key] = profiles
        plan.connections.append(conn)
        plan.key_of[conn.id] = key
    plan.synth_clock = clock and not any(m == CLOCK_TYPE for _, m in plan.msg_types)
    return plan
