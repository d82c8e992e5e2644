"""What the two nodes share on the ROS side: parameter descriptors built from the one
declaration per parameter, conversions between ROS values/stamps and plain Python, and the
`main` wrapper of ros2/examples. Nothing here does maths.
"""

from __future__ import annotations

import contextlib
import gc
import math
import os
import signal
import sys
import time
from collections.abc import Callable, Iterable, Iterator, MutableMapping, Sequence
from pathlib import Path
from typing import Any, TypeVar

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.logging import LoggingSeverity
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from imcic_ros import interface
from imcic_ros.core.parameters import ParamSpec
from imcic_ros.core.sim_time import from_stamp, to_stamp
from imcic_ros.errors import ImcicError
from imcic_ros.interface import CLOCK, TopicQos, qualified
from imcic_ros.wire import UnsupportedEncoding, WireError, read_stamp_ns

T = TypeVar("T")

__all__ = [
    "DDS_PROFILE",
    "LATEST_QOS",
    "QOS",
    "FastLog",
    "RawIntake",
    "SimClock",
    "ThrottledWarnings",
    "declare",
    "descriptor",
    "finite",
    "qos_profile",
    "read_message",
    "run_node",
    "signals_noted",
    "stamp_msg",
    "stamp_seconds",
    "to_python",
    "unacknowledged",
    "usage",
    "use_dds_profile",
    "warn_if_clock_not_followed",
]


def qos_profile(qos: TopicQos) -> QoSProfile:
    """The rclpy QoSProfile of an `interface.TopicQos`: keep last `depth`, reliable or best
    effort, volatile."""
    reliability = ReliabilityPolicy.RELIABLE if qos.reliable else ReliabilityPolicy.BEST_EFFORT
    return QoSProfile(depth=qos.depth, reliability=reliability, history=HistoryPolicy.KEEP_LAST)


#: One QoS for both ends of every topic (interface.SENSOR_QOS): reliable, keep last 10,000.
#: Lockstep needs every state and command; the depth lets a reader that falls behind (a
#: recorder, a test probe) by up to ten seconds at 1 kHz catch up without a loss, as a reliable
#: writer overwrites unacknowledged samples once its history is full (with 100, a test probe on
#: a busy machine lost 7 % of the states; with 1,000, a recorder under heavy load ~1 %). Its
#: cost, a periodic stall, is taken away by the heartbeat of `DDS_PROFILE`. A loss that still
#: happens is not silent: the runners compare the bag with what the simulator published.
QOS = qos_profile(interface.SENSOR_QOS)

#: What the controller reads with (interface.LATEST_QOS): the newest state only. In lockstep
#: there is never more than one outstanding; in realtime a controller that fell behind skips
#: to the newest state instead of working through a backlog of stale ones.
LATEST_QOS = qos_profile(interface.LATEST_QOS)

_TYPES = {
    "double": ParameterType.PARAMETER_DOUBLE,
    "double_array": ParameterType.PARAMETER_DOUBLE_ARRAY,
    "string": ParameterType.PARAMETER_STRING,
    "string_array": ParameterType.PARAMETER_STRING_ARRAY,
    "integer": ParameterType.PARAMETER_INTEGER,
    "bool": ParameterType.PARAMETER_BOOL,
}


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """The ParameterDescriptor of `spec`: type, description with unit and range, bounds and
    `read_only`, the one runtime rule (`ros2 param describe` shows it, rclpy enforces it)."""
    d = ParameterDescriptor(
        name=spec.name,
        type=_TYPES[spec.kind],
        description=f"{spec.description} [{spec.unit}]" if spec.unit != "-" else spec.description,
        additional_constraints=f"allowed: {spec.range_text()}",
        read_only=spec.read_only,
    )
    if spec.kind == "double" and spec.minimum is not None and spec.maximum is not None:
        d.floating_point_range = [FloatingPointRange(from_value=spec.minimum, to_value=spec.maximum, step=0.0)]
    if spec.kind == "integer" and spec.minimum is not None and spec.maximum is not None:
        d.integer_range = [IntegerRange(from_value=int(spec.minimum), to_value=int(spec.maximum), step=1)]
    return d


def declare(node: Any, specs: Iterable[ParamSpec]) -> None:
    """Declare every spec on `node` with its default and descriptor."""
    node.declare_parameters("", [(s.name, s.default, descriptor(s)) for s in specs])


def to_python(value: Any) -> Any:
    """A ROS parameter value as plain Python (array.array → list)."""
    if isinstance(value, (str, bytes, bool, int, float)) or value is None:
        return value
    return list(value)


def stamp_seconds(stamp: Any) -> float:
    """builtin_interfaces/Time → s, the one conversion both nodes and the offline runner use."""
    return from_stamp(int(stamp.sec), int(stamp.nanosec))


def stamp_msg(msg_stamp: Any, t: float) -> None:
    """Write sim time t (s) into a builtin_interfaces/Time in place."""
    msg_stamp.sec, msg_stamp.nanosec = to_stamp(t)


def read_message(raw: bytes, read: Callable[[bytes], T], msg_type: type, convert: Callable[[Any], T]) -> T:
    """The fields of a raw subscription's payload, read by an `imcic_ros.wire` reader; a payload
    in an encoding that the reader does not handle goes through rclpy's own deserialization
    into `msg_type` and `convert` (slower, every encoding). Raises WireError if malformed."""
    try:
        return read(raw)
    except UnsupportedEncoding:
        from rclpy.serialization import deserialize_message

        try:
            return convert(deserialize_message(raw, msg_type))
        except Exception as err:  # rclpy raises plain RuntimeError/TypeError on bad payloads
            raise WireError(f"rclpy could not deserialize it either: {err}") from err


def finite(values: Iterable[float]) -> bool:
    """True if every value is a finite number."""
    return all(math.isfinite(v) for v in values)


#: Longest single wait of an executor, s. Always pass a timeout: rclpy 7.1's EventsExecutor
#: busy-waits in `spin()` and in `spin_once()` without one, holding the GIL.
SPIN_TIMEOUT_S = 0.01


#: After the driving node of a composition ends, how long its companions still spin, s.
COMPANION_DRAIN_S = 0.2


def spin_for(executor: Any, seconds: float = SPIN_TIMEOUT_S) -> None:
    """Run every callback that comes within `seconds`, all inside the executor's C++ loop (it
    waits on a Future that nothing completes): `spin_once` returns to Python after each
    callback, which at 1 kHz and several messages a step cost the recorder about a sixth of
    its CPU (the loop and `rclpy.ok()` around each call). With a timeout it waits without
    spinning (idle CPU 0.00 s per second, measured)."""
    from rclpy.task import Future

    executor.spin_until_future_complete(Future(), timeout_sec=seconds)


#: The Fast DDS XML profile of the nodes: see the comment in the file.
DDS_PROFILE = Path(__file__).with_name("fastdds_profile.xml")
_PROFILE_VARIABLES = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")


def unacknowledged(publishers: Sequence[Any], timeout_s: float, ok: Callable[[], bool]) -> list[Any]:
    """Wait until every reader of each of `publishers` has acknowledged what it was sent, or
    `timeout_s` in all (while `ok()`); return the publishers still waiting. A reader that is
    behind (a recorder on a busy machine, or one whose UDP datagram was dropped and is sent
    again at the writer's next heartbeat) would otherwise lose the tail of the run when the
    writer's process goes away. One deadline for all, in short slices; a publisher whose
    readers have all gone (a killed reader leaves when discovery drops it) is not waited for."""
    from rclpy.duration import Duration

    pending = list(publishers)
    deadline = time.monotonic() + timeout_s
    slice_ = Duration(seconds=0.05)
    while pending and ok() and time.monotonic() < deadline:
        pending = [p for p in pending if p.get_subscription_count() > 0 and not p.wait_for_all_acked(slice_)]
    return pending


def use_dds_profile(environ: MutableMapping[str, str] = os.environ) -> bool:
    """Point Fast DDS at `DDS_PROFILE` before rclpy.init, unless the user has chosen a profile
    file (either variable): theirs wins. Other middlewares ignore the variable. True if set."""
    if any(environ.get(v) for v in _PROFILE_VARIABLES):
        return False
    environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(DDS_PROFILE)
    return True


def sim_time_overrides(argv: Sequence[str]) -> list[Any]:
    """`use_sim_time: true` as a parameter override, unless the command line sets it: every
    node of a run lives on /clock (INTERFACE.md), and a user can still say otherwise."""
    from rclpy.parameter import Parameter

    return [] if any("use_sim_time" in a for a in argv) else [Parameter("use_sim_time", value=True)]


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


def make_executor(context: Any) -> Any:
    """The executor both nodes spin with: rclpy's EventsExecutor, whose wait is in C++. The
    SingleThreadedExecutor rebuilds its wait set in Python at every wake-up (~0.3 ms here),
    which alone would keep a 1 kHz lockstep loop below real time (bench/rclpy_floor.py)."""
    from rclpy.experimental import EventsExecutor

    return EventsExecutor(context=context)


def spin(executor: Any, context: Any, stop: Sequence[int] = ()) -> None:
    """Spin until shutdown, or until `stop` (the list of `signals_noted`) holds a signal,
    always with a timeout (see SPIN_TIMEOUT_S)."""
    import rclpy

    while not stop and rclpy.ok(context=context):
        spin_for(executor)


#: The namespace paragraph of every node's --help.
NAMESPACE_HELP = """\
Namespaces: topic names are relative, so `--ros-args -r __ns:=/arm2 -r /clock:=/arm2/clock`
moves this node under /arm2 (/arm2/joint_states, /arm2/effort_controller/commands, ...). The
clock needs its own remap: rclpy's time source listens on the absolute /clock, the simulator
publishes the namespace's clock. Give every node of a run the same two arguments, e.g.
`ros2 run imcic_ros sim_node --ros-args -r __ns:=/arm2 -r /clock:=/arm2/clock`, or move a whole
experiment with `run_experiment(..., namespace="/arm2")` / `imcic run --namespace /arm2`."""


def usage(doc: str, node: str, specs: Iterable[ParamSpec]) -> str:
    """`--help` of a node executable: its docstring, how to move it into a namespace, and its
    parameters."""
    lines = [doc.strip(), "", NAMESPACE_HELP, ""]
    lines.append(f"Parameters of {node} (--ros-args -p NAME:=VALUE, or --params-file FILE):")
    for s in specs:
        lines.append(f"  {s.name} = {s.default!r}  {s.description}; allowed: {s.range_text()}")
    return "\n".join(lines)


@contextlib.contextmanager
def signals_noted() -> Iterator[list[int]]:
    """Inside, SIGINT and SIGTERM are only noted: the list yielded gets each one's number,
    for the caller's loop to stop at; the previous handlers come back after."""
    noted: list[int] = []
    previous = {sig: signal.signal(sig, lambda n, _f: noted.append(n)) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield noted
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def run_node(
    factory: Callable[[], Any],
    args: Sequence[str] | None = None,
    help_text: str | None = None,
    own_signals: bool = False,
    companions: Callable[[], Sequence[Any]] | None = None,
) -> int:
    """rclpy.init → spin the node from `factory` → shut down, as ros2/examples do; SIGINT and
    SIGTERM end it cleanly (ExternalShutdownException) with exit code 0. `-h`/`--help` before
    any `--ros-args` prints `help_text` instead. With `own_signals` rclpy installs no signal
    handlers: the node's `run()` handles SIGINT and SIGTERM itself (the recorder, which
    first writes what it has received), or, for a node without `run()`, the spin loop here
    stops within SPIN_TIMEOUT_S of the signal. That stop is quiet: rclpy's own handler shuts
    the context down under a running callback, whose next publish then fails ("[FATAL]
    Exception in 'subscriptions' callback: ... publisher's context is invalid" and a
    traceback on every Ctrl-C of the controller).

    `companions`: other nodes of this process (a composition, `imcic_ros.composed`), made
    first; the node from `factory` then runs with them on its executor (`run(executor)`), and
    after it ends they get COMPANION_DRAIN_S to handle what is still arriving (the
    controller's answer to the last state, the recorder's intake of it) before every node is
    closed and destroyed."""
    argv = list(sys.argv if args is None else args)
    own = argv[1 : argv.index("--ros-args")] if "--ros-args" in argv else argv[1:]
    if help_text is not None and ("-h" in own or "--help" in own):
        print(help_text)
        return 0

    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.executors import ExternalShutdownException
    from rclpy.impl.implementation_singleton import rclpy_implementation

    RCLError = rclpy_implementation.RCLError  # rclpy exports no name for it

    use_dds_profile()
    # From here on SIGINT and SIGTERM are a KeyboardInterrupt, which ends the node cleanly
    # below (the console scripts ended it at once before: imcic_ros/console.py); the node's
    # run() notes them instead while it runs (own_signals).
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.default_int_handler)
    node = None
    others: list[Any] = []
    try:
        # Inside the try: a Ctrl-C in rclpy.init still shuts the context down (finally).
        if own_signals:
            from rclpy.signals import SignalHandlerOptions

            rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
        else:
            rclpy.init(args=argv)
        if companions is not None:
            others = list(companions())
        node = factory()
        for n in (*others, node):
            warn_if_clock_not_followed(n)
        # Everything built so far lives for the whole run: keep it out of the collector's
        # scans, so that a full collection in the 1 kHz loop stays short.
        gc.collect()
        gc.freeze()
        run = getattr(node, "run", None)
        if others:
            executor = make_executor(node.context)
            for n in others:
                executor.add_node(n)
            try:
                node.run(executor)
                if rclpy.ok(context=node.context):
                    spin_for(executor, COMPANION_DRAIN_S)
            finally:
                for n in others:
                    executor.remove_node(n)
                executor.shutdown()
        elif run is not None:
            run()
        else:
            executor = make_executor(node.context)
            executor.add_node(node)
            try:
                with contextlib.ExitStack() as stack:
                    signals = stack.enter_context(signals_noted()) if own_signals else []
                    spin(executor, node.context, signals)
            finally:
                executor.remove_node(node)
                executor.shutdown()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RCLError:
        # SIGINT/SIGTERM shut the context down while the node was inside a call (a publish in
        # the simulator's loop raises "publisher's context is invalid"): a clean stop as well.
        if node is None or node.context.ok():
            raise
    except (ImcicError, ParameterException) as err:
        # A parameter that cannot be (a refused value, `duration:=10` for a double): the
        # reason, not a traceback.
        print(f"{Path(sys.argv[0]).name}: {err}", file=sys.stderr)
        return 2
    finally:
        for n in (*others, *([node] if node is not None else [])):
            close = getattr(n, "close", None)
            if close is not None:
                close()
            n.destroy_node()
        rclpy.try_shutdown()
    return 0


class FastLog:
    """A node's logger (`node.get_logger()`) without rclpy's lookup of the caller at every call.

    rclpy's `RcutilsLogger.log` finds its caller with `inspect.getframeinfo`, which reads the
    source file and scans `sys.modules`: in the simulator's process (857 modules) the first
    call took 82 ms and each later one 0.7 ms on a loaded machine, against 0.02 ms for the same
    message handed to rcutils directly. The simulator's lockstep loop says "no command ...:
    stepping with zero torque" in the middle of a controller's stall: that first call held the
    loop for most of a 0.5 s stall, so that it stepped one zero-torque step instead of five.
    The output is the same (rcutils's handler: console, /rosout, log file; the logger's name
    and severity threshold), with the caller's function, file and line from its frame. Falls
    back to the rclpy logger if this rclpy has no `rclpy_logging_rcutils_log`."""

    def __init__(self, logger: Any) -> None:
        from rclpy.impl.implementation_singleton import rclpy_implementation

        self._logger = logger
        self.name = logger.name
        self._emit = getattr(rclpy_implementation, "rclpy_logging_rcutils_log", None)

    def _log(self, severity: LoggingSeverity, message: str) -> None:
        if self._emit is None:
            self._logger.log(message, severity)
            return
        if not self._logger.is_enabled_for(severity):
            return
        frame = sys._getframe(2)  # the caller of debug/info/warning/error
        code = frame.f_code
        self._emit(severity, self.name, message, code.co_name, code.co_filename, frame.f_lineno)

    def debug(self, message: str) -> None:
        self._log(LoggingSeverity.DEBUG, message)

    def info(self, message: str) -> None:
        self._log(LoggingSeverity.INFO, message)

    def warning(self, message: str) -> None:
        self._log(LoggingSeverity.WARN, message)

    def error(self, message: str) -> None:
        self._log(LoggingSeverity.ERROR, message)


class RawIntake:
    """Raw (CDR) readers of several topics on one node, emptied in batches by `take_all`
    instead of one executor callback per message.

    rclpy's executors hand each message to Python separately: in the recorder, which reads 7
    messages a step at 1 kHz, that dispatch cost ~45 µs a message here, more than the MCAP
    write. These readers are rcl subscriptions of the node (in the graph, matched and
    acknowledged like any other, `ros2 topic info` counts them) that no executor sees; the
    owner calls `take_all` from a timer, and each call takes every message that has arrived
    since, in the order the middleware received them. Messages wait in the reader's history
    meanwhile (its `qos` depth)."""

    def __init__(self, node: Any, topics: Sequence[tuple[str, type]], qos: QoSProfile) -> None:
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
        from rclpy.type_support import check_is_valid_msg_type

        self._readers: list[tuple[str, Any, type]] = []
        try:
            for topic, msg_type in topics:
                check_is_valid_msg_type(msg_type)  # loads the type support the reader needs
                with node.handle:
                    handle = _rclpy.Subscription(node.handle, msg_type, topic, qos.get_c_qos_profile())
                self._readers.append((topic, handle, msg_type))
        except BaseException:
            self.destroy()
            raise

    def take_all(self) -> list[tuple[int, str, bytes]]:
        """Every message waiting, as (received time in ns of the system clock, topic, CDR bytes),
        sorted by the time the middleware received it (a stable sort: messages of one topic
        keep their order)."""
        batch: list[tuple[int, str, bytes]] = []
        for topic, handle, msg_type in self._readers:
            take = handle.take_message
            while (got := take(msg_type, True)) is not None:
                data, info = got
                batch.append((info["received_timestamp"], topic, data))
        batch.sort(key=_received)
        return batch

    def destroy(self) -> None:
        for _topic, handle, _msg_type in self._readers:
            handle.destroy_when_not_in_use()
        self._readers = []


def _received(item: tuple[int, str, bytes]) -> int:
    return item[0]


class SimClock:
    """A node's sim time (`use_sim_time`) from /clock read as raw bytes when the node needs it,
    instead of through rclpy's TimeSource.

    rclpy's TimeSource gives /clock a reader of its own and an executor callback for every
    message, which turns the bytes into a rosgraph_msgs/Clock and sets every clock of the node:
    measured in the recorder, ~75 µs of CPU a step at 1 kHz (4 interleaved pairs of 9 s
    recorded runs: 400 → 284 µs a step without it). With `read=True` this takes the newest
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


class ThrottledWarnings:
    """A node's warnings, each kind (`key`) at most once per `period` s of wall clock: a fault
    that repeats at 1 kHz is said once a second, not a thousand times."""

    def __init__(self, logger: Any, period: float = 1.0) -> None:
        self._logger = logger
        self._period = period
        self._last: dict[str, float] = {}

    def due(self, key: str) -> bool:
        """Would a warning of kind `key` be logged now?"""
        return time.monotonic() - self._last.get(key, -math.inf) >= self._period

    def __call__(self, key: str, text: str) -> None:
        if self.due(key):
            self._last[key] = time.monotonic()
            self._logger.warning(text)
