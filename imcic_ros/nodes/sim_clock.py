"""A node's sim time: `use_sim_time` by default, the clock of the node's namespace, and the
newest /clock read as raw bytes when the node needs it (`SimClock`)."""

from __future__ import annotations

import contextlib
from collections.abc import Sequence
from typing import Any

from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from imcic_ros.interface import CLOCK, qualified
from imcic_ros.nodes.intake import RawIntake
from imcic_ros.wire import WireError, read_stamp_ns

__all__ = ["SimClock", "default_to_sim_time", "sim_time_overrides", "warn_if_clock_not_followed"]


def sim_time_overrides(argv: Sequence[str]) -> list[Any]:
    """`use_sim_time: true` as a parameter override, unless the command line sets it: every
    node of a run lives on /clock (docs/interface.md), and a user can still say otherwise."""
    from rclpy.parameter import Parameter

    return [] if any("use_sim_time" in a for a in argv) else [Parameter("use_sim_time", value=True)]


def default_to_sim_time(node: Any) -> None:
    """`use_sim_time: true` for a node whose command line and parameter files leave it unset:
    a run beside the simulator lives on /clock, and a parameter file that says false (beside a
    driver) is honoured. rclpy keeps the overrides it was given, of both kinds, in this
    attribute and offers no public query."""
    from rclpy.parameter import Parameter

    if "use_sim_time" not in getattr(node, "_parameter_overrides", {}):
        node.set_parameters([Parameter("use_sim_time", value=True)])


def warn_if_clock_not_followed(node: Any) -> bool:
    """Warn (and return True) if `node` runs on sim time in a namespace but its time source
    still listens on the root's /clock: rclpy's time source subscribes to the absolute /clock,
    so without `-r /clock:=/NS/clock` it would follow another run's simulator, or none."""
    namespace = node.get_namespace()
    if namespace == "/" or not node.get_parameter("use_sim_time").value:
        return False
    if node.resolve_topic_name(qualified("", CLOCK)) != qualified("", CLOCK):
        return False
    node.get_logger().warning(
        f"running on sim time in the namespace {namespace}, but on the root's /clock: add "
        f"`-r /clock:={qualified(namespace, CLOCK)}` to the --ros-args to follow this namespace's simulator"
    )
    return True


class SimClock:
    """A node's sim time (`use_sim_time`) from /clock read as raw bytes when the node needs it,
    instead of through rclpy's TimeSource.

    rclpy's TimeSource gives /clock a reader of its own and an executor callback for every
    message, which turns the bytes into a rosgraph_msgs/Clock and sets every clock of the node:
    in the recorder, ~75 µs of CPU a step at 1 kHz. With `read=True` this takes the newest
    /clock from a raw reader (best effort, depth 1, as rclpy's) at `now_ns()`, and sets the
    node's own clock (`node.get_clock()`, which stamps its /parameter_events) to it at `sync()`
    (~8 µs: the controller calls it before a parameter change and every 20 ms, not at every
    state); with `read=False` the owner reads /clock itself and hands the time to `feed`, which
    sets both (the recorder, which records /clock anyway). The TimeSource's reader is removed.
    Without `use_sim_time` nothing changes: `now_ns()` is None. The TimeSource still answers a
    later change of `use_sim_time`."""

    def __init__(self, node: Any, read: bool = True) -> None:
        from rosgraph_msgs.msg import Clock

        self.active = bool(node.get_parameter("use_sim_time").value)
        self._ns: int | None = None
        self._synced: int | None = None  # what the node's clock was last set to
        self._reader: RawIntake | None = None
        self._source = getattr(node, "_time_source", None)  # rclpy keeps it private
        if not self.active:
            return
        subscription = getattr(self._source, "_clock_sub", None)
        if subscription is not None:  # the TimeSource's own reader: this one replaces it
            node.destroy_subscription(subscription)
            self._source._clock_sub = None  # type: ignore[union-attr]
        self._msg = Clock()
        if read:
            qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST)
            self._reader = RawIntake(node, [(node.resolve_topic_name("/" + CLOCK), Clock)], qos)

    def now_ns(self) -> int | None:
        """The newest sim time, ns, or None before the first /clock (or without sim time)."""
        if self._reader is not None:
            batch = self._reader.take_all()
            if batch:
                with contextlib.suppress(WireError):
                    self._ns = read_stamp_ns(batch[-1][2])
        return self._ns

    def sync(self) -> None:
        """Set the node's clock to the newest sim time."""
        ns = self.now_ns()
        if ns is not None and ns != self._synced and self._source is not None:
            self._synced = ns
            self._msg.clock.sec, self._msg.clock.nanosec = divmod(ns, 1_000_000_000)
            self._source.clock_callback(self._msg)

    def feed(self, ns: int) -> None:
        """Sim time is `ns` now: for `now_ns()` and the node's clock."""
        if self.active:
            self._ns = ns
            self.sync()

    def destroy(self) -> None:
        if self._reader is not None:
            self._reader.destroy()
            self._reader = None
