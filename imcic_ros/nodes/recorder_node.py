"""`recorder_node` (node `imcic_recorder`): writes a run to a rosbag2 MCAP bag.

Records every topic of docs/interface.md plus /parameter_events and /rosout (parameter `topics`)
into the bag folder `output` (which must not exist), as the raw CDR bytes it receives, with
the QoS each topic's publishers offered, and log times in sim time (the node runs on /clock,
like `ros2 bag record --use-sim-time`): each message is logged at the last /clock that arrived
before it. Its readers are reliable with a deep history, so a recorder that falls behind
catches up instead of losing messages, and it takes what has arrived every INTAKE_PERIOD_S in
one batch, in the order of arrival (`nodes.intake.RawIntake`), not one executor callback per
message; the /clock it records is its clock too (`nodes.sim_clock.SimClock`: no second reader of
/clock, as rclpy's TimeSource would add). Every `flush_period` (wall
clock) the pending data goes to the operating system: a SIGKILL loses at most that much, and
`imcic analyze` recovers the bag. SIGINT and SIGTERM close it cleanly (summary, footer,
metadata.yaml). At exit it logs how many messages it wrote per topic (also stored in the
bag's metadata as custom data `imcic.counts`).

One recorder serves many runs: setting `output` while it runs closes the current bag and
starts the next one at the new path (`ros2 param set /imcic_recorder output runs/2`), with a
new snapshot of the nodes' parameters, at the first pause of the traffic (SWITCH_QUIET_S,
within SWITCH_MAX_S); '' closes it and records nothing until the next path. A path that
exists is refused and the current bag goes on. A topic that nobody publishes (e.g.
/imcic/markers, /imcic/ground_truth from an older simulator) is simply absent from the bag;
one whose message package is not installed is skipped with a warning, unless the analysis
needs it (RUN_NAMES).

Topic names are resolved in the recorder's namespace, and the bag holds the resolved names:
started with `--ros-args -r __ns:=/arm2 -r /clock:=/arm2/clock`, it records /arm2/joint_states
... (and the global /parameter_events and /rosout), and snapshots the parameters of
/arm2/imcic_controller and /arm2/imcic_sim.
"""

from __future__ import annotations

import contextlib
import json
import sys
import time
from collections.abc import Sequence
from functools import partial
from pathlib import Path
from typing import Any

import rclpy
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from imcic_ros.bags.writer import BagWriter, RecordingError, qos_of, run_topics, topic_type
from imcic_ros.core.parameters import RECORDER_NODE, RECORDER_PARAMS, merge, runtime_names, validate
from imcic_ros.errors import ImcicError, ParameterError
from imcic_ros.interface import (
    CLOCK,
    JOINT_STATES,
    PARAMETER_EVENTS,
    RECORDED_TOPICS,
    WRENCH,
    qualified,
)
from imcic_ros.nodes.executor import make_executor, spin, spin_for
from imcic_ros.nodes.intake import RawIntake
from imcic_ros.nodes.parameter_snapshot import SNAPSHOT_NODES, ParameterSnapshot, parameter_event
from imcic_ros.nodes.process import run_node, signals_noted, usage
from imcic_ros.nodes.ros_parameters import declare, to_python
from imcic_ros.nodes.sim_clock import SimClock, default_to_sim_time
from imcic_ros.wire import WireError, read_stamp_ns

__all__ = ["RecorderNode", "main"]

#: Volatile (compatible with every publisher's durability), reliable, 10 s at 1 kHz deep.
RECORD_QOS = QoSProfile(
    depth=10_000,
    reliability=ReliabilityPolicy.RELIABLE,
    history=HistoryPolicy.KEEP_LAST,
    durability=DurabilityPolicy.VOLATILE,
)

#: How often the recorder takes in what has arrived (wall s): a few steps of a lockstep run.
INTAKE_PERIOD_S = 0.005

#: An `output` switch waits for a pause this long in the traffic (wall s), SWITCH_MAX_S at most.
SWITCH_QUIET_S = 0.2
SWITCH_MAX_S = 2.0

#: On SIGINT/SIGTERM the recorder writes what has arrived until this long without a message
#: (wall s), DRAIN_MAX_S at most (less than the runners' 5 s before they send SIGTERM).
DRAIN_QUIET_S = 0.2
DRAIN_MAX_S = 4.0

class RecorderNode(Node):
    """Subscribes to the run's topics and writes what arrives."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(RECORDER_NODE, **kwargs)
        default_to_sim_time(self)
        declare(self, RECORDER_PARAMS)
        values = {s.name: validate(s, to_python(self.get_parameter(s.name).value)) for s in RECORDER_PARAMS}
        self.values = values
        unknown = [t for t in values["topics"] if topic_type(t) is None]
        if unknown:
            raise ParameterError(
                f"cannot record {unknown}: known topics are {', '.join(RECORDED_TOPICS)} "
                "(relative ones resolve in the recorder's namespace)"
            )
        # The bag holds the resolved names: a run under /arm2 is /arm2/joint_states ...
        self.topic_types = {self.resolve_topic_name(t): str(topic_type(t)) for t in values["topics"]}
        needed = run_topics(self.get_namespace())
        classes: dict[str, type] = {}
        for topic, msgtype in self.topic_types.items():
            try:
                classes[topic] = _message_class(msgtype)
            except ImportError as err:
                if topic in needed:
                    raise ParameterError(f"cannot record {topic}: {msgtype} is not installed ({err})") from err
                self.get_logger().warning(f"not recording {topic}: {msgtype} is not installed ({err})")
        self.bag: BagWriter | None = BagWriter(Path(values["output"])) if values["output"] else None
        self.unrecorded = 0  # messages that came while no bag was open
        # Log times: on sim time, the /clock recorded before each message in the order the
        # messages arrived (what the node's clock said when it came, without one clock reading
        # per message); on system time, when the middleware received it.
        # The recorded /clock is the node's time source too (SimClock: no second reader of it;
        # made before the readers below, so that the TimeSource's own reader is gone before the
        # recorded one exists and the node never has two).
        clock = self.resolve_topic_name(CLOCK)
        self._clock_topic = clock if clock in classes else None
        self._sim_clock = SimClock(self, read=self._clock_topic is None)
        # The sensor topics last. The simulator starts the run once its /joint_states and
        # /ft_sensor/wrench have their readers matched, and DDS announces a participant's
        # readers in the order they are created, over a reliable channel: when the simulator
        # has matched this recorder's sensor readers, it has matched all the others too, so
        # the first /clock and /imcic/ground_truth of the run are not lost to a reader that
        # was discovered a moment too late.
        sensors = {self.resolve_topic_name(t) for t in (JOINT_STATES, WRENCH)}
        self._intake = RawIntake(self, sorted(classes.items(), key=lambda item: item[0] in sensors), RECORD_QOS)
        self._sim_ns: int | None = None  # the last /clock taken in, ns
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(INTAKE_PERIOD_S, self._take_in, clock=steady)
        self._flush_period = float(values["flush_period"])
        self._last_flush = time.monotonic()
        self._broken = False  # a write failed: the bag cannot be closed cleanly
        self.create_timer(self._flush_period, self._flush_idle, clock=steady)
        self._snapshots: dict[str, ParameterSnapshot] = {}  # node → its snapshot, pending or done
        if PARAMETER_EVENTS in classes:
            self.create_timer(0.1, self._snapshot_parameters, clock=steady)
        self._classes = classes
        self._switch: tuple[BagWriter | None, float] | None = None  # the next bag, and when asked for
        self._last_message = time.monotonic()
        self.create_timer(SWITCH_QUIET_S / 4, self._switch_if_quiet, clock=steady)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        if self.bag is not None:
            self.get_logger().info(f"recording {len(classes)} topics to {self.bag.path}")
        else:
            self.get_logger().warning(
                f"no output: recording nothing until `ros2 param set {self.get_fully_qualified_name()} output PATH`"
            )

    def run(self) -> None:
        """Record until SIGINT or SIGTERM; then write what has already arrived (the messages
        waiting in the subscriptions: a recorder behind a fast lockstep loop by a second or
        more) until DRAIN_QUIET_S pass without a message, DRAIN_MAX_S at most, or a second
        signal comes. The bag is closed after this (`close`)."""
        executor = make_executor(self.context)
        executor.add_node(self)
        try:
            with signals_noted() as signals:
                spin(executor, self.context, signals)
                end = time.monotonic() + DRAIN_MAX_S
                while (
                    len(signals) < 2
                    and rclpy.ok(context=self.context)
                    and time.monotonic() < end
                    and time.monotonic() - self._last_message < DRAIN_QUIET_S
                ):
                    spin_for(executor)
                if len(signals) < 2 and not self._broken:
                    self._take_in()
                if signals and self.bag is not None:
                    self.get_logger().info(f"stopping on signal {signals[0]}: wrote what had arrived, closing the bag")
        finally:
            executor.remove_node(self)
            executor.shutdown()

    def _on_set_parameters(self, params: Sequence[Parameter]) -> SetParametersResult:
        """`output` while running. The next bag is created at once (a path that exists or
        cannot be written is refused, and the current bag goes on); the current one is closed
        (summary, footer, metadata.yaml) and the next one takes over at the first pause of
        SWITCH_QUIET_S in the traffic, or SWITCH_MAX_S after the request: messages still on
        their way when the request came (a run's last answers) go into the bag they belong
        to. With no bag open the switch is immediate. '' closes the current bag and records
        nothing. One switch at a time: a change while one is pending is refused."""
        changes = {p.name: to_python(p.value) for p in params if p.name in runtime_names(RECORDER_NODE)}
        try:
            new = merge(RECORDER_NODE, self.values, changes)
        except ImcicError as err:
            return SetParametersResult(successful=False, reason=str(err))
        if "output" in changes and new["output"] != self.values["output"]:
            if self._switch is not None:
                return SetParametersResult(
                    successful=False,
                    reason=f"the switch to {self.values['output'] or 'no bag'!r} is still pending "
                    f"(it happens at the next pause of the traffic, within {SWITCH_MAX_S:g} s): try again then",
                )
            try:
                bag = BagWriter(Path(new["output"])) if new["output"] else None
            except (OSError, ImcicError) as err:
                reason = err.strerror if isinstance(err, OSError) else str(err)
                return SetParametersResult(successful=False, reason=f"cannot record to {new['output']}: {reason}")
            self._switch = (bag, time.monotonic())
            if self.bag is None:
                self._switch_now()
        self.values = new
        return SetParametersResult(successful=True)

    def _switch_if_quiet(self) -> None:
        if self._switch is None:
            return
        now = time.monotonic()
        if now - self._last_message >= SWITCH_QUIET_S or now - self._switch[1] >= SWITCH_MAX_S:
            self._switch_now()

    def _switch_now(self) -> None:
        assert self._switch is not None
        if not self._broken:
            self._take_in()  # what has arrived belongs to the bag being closed
        bag, _ = self._switch
        self._switch = None
        if self.bag is not None and not self._broken:
            self.close()
        self.bag, self._broken, self._snapshots = bag, False, {}
        if bag is not None:
            self.get_logger().info(f"recording {len(self._classes)} topics to {bag.path}")

    def _snapshot_parameters(self) -> None:
        """Record every parameter of the run's nodes as they are when the recorder finds them
        (`parameter_snapshot`)."""
        if self.bag is None:
            return
        names = {qualified(ns, n) for n, ns in self.get_node_names_and_namespaces()}
        for node in (qualified(self.get_namespace(), n) for n in SNAPSHOT_NODES):
            if node in names and node not in self._snapshots:
                self._snapshots[node] = ParameterSnapshot(self, node, partial(self._write_snapshot, self.bag))
        for snapshot in self._snapshots.values():
            snapshot.poll()

    def _write_snapshot(self, bag: BagWriter, node: str, values: dict[str, Any]) -> bool:
        """A snapshot's answer into the bag it was made for (True), or nowhere: after a switch of
        `output` the next bag makes its own."""
        if self.bag is not bag:
            return False
        self.write_event(node, values)
        return True

    def write_event(self, node: str, values: dict[str, Any]) -> None:
        """Write `values` (name → rcl_interfaces ParameterValue) as `node`'s ParameterEvent."""
        if self.bag is None:
            return
        stamp_ns = self._log_time()
        self._on_message(PARAMETER_EVENTS, parameter_event(self.bag.types, node, values, stamp_ns), stamp_ns)

    def _take_in(self) -> None:
        """Write every message that has arrived since the last call, in the order of arrival."""
        batch = self._intake.take_all()
        if not batch:
            return
        self._last_message = time.monotonic()
        if self.bag is None:
            self.unrecorded += len(batch)
            return
        if self._sim_clock.active and self._clock_topic is None:  # /clock not recorded: its newest
            self._sim_ns = self._sim_clock.now_ns()
        for received_ns, topic, data in batch:
            if topic == self._clock_topic and self._sim_clock.active:
                with contextlib.suppress(WireError):
                    self._sim_ns = read_stamp_ns(data)
            self._on_message(topic, data, self._log_time(received_ns))
        if self._sim_ns is not None and self._clock_topic is not None:
            self._sim_clock.feed(self._sim_ns)

    def _log_time(self, received_ns: int | None = None) -> int:
        """The log time of a message received at `received_ns` (system clock) or now: on sim
        time the last /clock before it (0 before the first, as rclpy's clock says then)."""
        if not self._sim_clock.active:
            return time.time_ns() if received_ns is None else received_ns
        return 0 if self._sim_ns is None else self._sim_ns

    def _on_message(self, topic: str, data: bytes, stamp: int) -> None:
        assert self.bag is not None
        if not self.bag.has(topic):
            offered = [qos_of(info.qos_profile) for info in self.get_publishers_info_by_topic(topic)]
            self.bag.add(topic, self.topic_types[topic], offered)
        try:
            self.bag.write(topic, stamp, data)
            now = time.monotonic()
            if now - self._last_flush >= self._flush_period:
                self._last_flush = now
                self.bag.flush()
        except OSError as err:
            raise self._cannot_write(err, stamp) from err

    def _flush_idle(self) -> None:
        """The steady-clock backstop of the flush in `_on_message`, for when messages stop."""
        if self.bag is not None and time.monotonic() - self._last_flush >= self._flush_period:
            self._last_flush = time.monotonic()
            try:
                self.bag.flush()
            except OSError as err:
                raise self._cannot_write(err, self._log_time()) from err

    def _cannot_write(self, err: OSError, stamp_ns: int) -> RecordingError:
        """The error that ends the recording (the node exits with its reason, code 2): a full
        disk or a file-size limit. What reached the disk stays, and `imcic analyze` recovers it."""
        self._broken = True
        path = self.bag.path if self.bag is not None else self.values["output"]
        return RecordingError(
            f"cannot write the bag {path}: {err.strerror or err} (disk full, or a file size limit?); "
            f"recording stopped at t = {stamp_ns * 1e-9:.3f} s of sim time. The bag keeps what was written "
            "before: `imcic analyze` recovers it"
        )

    def destroy_node(self) -> None:
        self._intake.destroy()
        self._sim_clock.destroy()
        super().destroy_node()

    def close(self) -> None:
        """Close the bag being written, if any (and a next one that a pending switch opened),
        with what has arrived since the last intake."""
        if self.bag is not None and not self._broken:
            with contextlib.suppress(RecordingError):  # the disk is full: close what is there
                self._take_in()
        if self._switch is not None and self._switch[0] is not None:
            pending, self._switch = self._switch[0], None
            pending.close({"imcic.counts": json.dumps(pending.counts)})
        # Forgotten first: a close that a SIGINT interrupts is not tried again on a writer
        # half closed (the bag keeps what it has; `imcic analyze` recovers it if need be).
        bag, self.bag = self.bag, None
        if bag is None:
            return
        counts = dict(bag.counts)
        try:
            bag.close({"imcic.counts": json.dumps(counts)})
        except (OSError, ImcicError) as err:
            if not self._broken:
                raise
            self.get_logger().error(f"{bag.path} left open ({err}): `imcic analyze` recovers what it holds")
            return
        self.get_logger().info(f"closed {bag.path}: " + " ".join(f"{k}={v}" for k, v in counts.items()))


def _message_class(msgtype: str) -> type:
    package, _, name = msgtype.split("/")
    module = __import__(f"{package}.msg", fromlist=[name])
    cls: type = getattr(module, name)
    return cls


def main(args: Sequence[str] | None = None) -> int:
    """`ros2 run imcic_ros recorder_node --ros-args -p output:=BAG`; runs on sim time unless
    `use_sim_time` is given on the command line or in a parameter file."""
    argv = list(sys.argv if args is None else args)
    return run_node(
        RecorderNode,
        argv,
        usage(__doc__ or "", RECORDER_NODE, RECORDER_PARAMS),
        own_signals=True,
    )


if __name__ == "__main__":
    raise SystemExit(main())
