"""Run an experiment through the real ROS 2 nodes, as a user's script would.

`run_experiment` starts controller_node, recorder_node (optional) and sim_node as separate
processes on a ROS_DOMAIN_ID of their own (localhost discovery only), applies scheduled
parameter changes over the nodes' `set_parameters` services as sim time passes them, waits
for the simulator to end its run, then stops every process it started::

    from pathlib import Path
    from imcic_ros.runner import Change, run_experiment

    result = run_experiment(
        Path("runs/payload"),
        controller={"law": "imc_tde"},
        sim={"duration": 12.0},
        changes=[Change(2.0, "sim", {"payload_mass": 6.0}), Change(8.0, "controller", {"law": "pb_ic"})],
    )
    print(result.sim_stats["steps"], result.bag)

The simulator is started with `wait_for_subscribers` counting the runner's own node as well
(2 + recorder): it takes no step before the services that the changes call have been found.
A change lands when the node answers the call, a few milliseconds of sim time after its `t`
(the simulator does not wait for it); `RunResult.applied` gives the sim time of each answer.
Start-up values belong in `controller=` / `sim=`, not in a change at t = 0.
"""

from __future__ import annotations

import contextlib
import fcntl
import itertools
import json
import math
import os
import shlex
import shutil
import signal
import subprocess
import sys
import time
import zlib
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml

from .errors import ImcicError, ParameterError
from .parameters import CONTROLLER_NODE, SIM_NODE, defaults, merge
from .simulation import RUNTIME_SIM_PARAMS

__all__ = [
    "DOMAIN_IDS",
    "DOMAIN_LOCK_DIR",
    "AppliedChange",
    "Change",
    "ChangeRefusedError",
    "ExecutableNotFoundError",
    "RunError",
    "RunResult",
    "acquire_domain_id",
    "format_value",
    "node_command",
    "ros_arguments",
    "run_experiment",
]

PACKAGE = "imcic_ros"
RUN_NODE = "imcic_run"  # the runner's own in-process node

#: Valid ROS_DOMAIN_IDs on Linux are 0-101 (UDP port limits); 0 is everybody's default.
DOMAIN_IDS = range(1, 102)
#: Where the machine-wide domain locks live (the same folder as the tests' ros_env fixture).
DOMAIN_LOCK_DIR = Path(os.environ.get("IMCIC_DOMAIN_LOCK_DIR", "/tmp/ros-domain-id-locks"))

NodeKey = Literal["controller", "sim"]
_NODES: dict[str, str] = {"controller": CONTROLLER_NODE, "sim": SIM_NODE}

POLL_S = 0.01  # wall-clock period of the runner's loop
#: After the simulator's exit the recorder is stopped once its bag has not grown for QUIET_S
#: (it hands its data to the OS every flush_period, 0.5 s by default), or after SETTLE_MAX_S.
QUIET_S = 1.0
SETTLE_MAX_S = 60.0
CALL_TIMEOUT_S = 20.0  # longest wait for a set_parameters answer, wall clock
#: Stopping a process group: SIGINT, then SIGTERM, then SIGKILL, each with this much wall time.
STOP_STEPS: tuple[tuple[signal.Signals, float], ...] = (
    (signal.SIGINT, 15.0),
    (signal.SIGTERM, 5.0),
    (signal.SIGKILL, 5.0),
)
LOG_TAIL = 2000  # characters of a log quoted in an error


class RunError(ImcicError):
    """An experiment could not start, or did not run to its end as it should."""


class ExecutableNotFoundError(RunError):
    """A node executable of imcic_ros is not installed where ROS 2 or pip put it."""


class ChangeRefusedError(RunError):
    """A node refused a scheduled parameter change; `reasons` holds its answer per parameter."""

    def __init__(self, change: Change, reasons: Mapping[str, str]) -> None:
        self.change = change
        self.reasons = dict(reasons)
        text = "; ".join(f"{name} = {change.params[name]!r}: {why}" for name, why in reasons.items())
        super().__init__(f"/{_NODES[change.node]} refused the change at t = {change.t:g} s: {text}")


# ---- executables ------------------------------------------------------------------------------
def node_command(name: str) -> list[str]:
    """The command that runs executable `name` of imcic_ros: `ros2 run imcic_ros NAME` if `ros2`
    is on PATH, else the installed file itself (`<prefix>/lib/imcic_ros/NAME` of a colcon
    install, found through the ament index, or the console script next to this interpreter)."""
    if shutil.which("ros2"):
        return ["ros2", "run", PACKAGE, name]
    looked: list[str] = []
    try:
        from ament_index_python.packages import get_package_prefix

        prefix = Path(get_package_prefix(PACKAGE))
    except (ImportError, LookupError, OSError, ValueError) as err:
        looked.append(f"the ament index ({type(err).__name__}: {err})")
    else:
        candidate = prefix / "lib" / PACKAGE / name
        if _executable(candidate):
            return [str(candidate)]
        looked.append(str(candidate))
    candidate = Path(sys.executable).parent / name
    if _executable(candidate):
        return [str(candidate)]
    looked.append(str(candidate))
    raise ExecutableNotFoundError(
        f"cannot find the executable {name!r} of {PACKAGE}: no `ros2` on PATH, and no file at "
        + " or ".join(looked)
        + "; install the package (`make venv`, `pip install .`, or `colcon build` and source install/setup.bash)"
    )


def _executable(path: Path) -> bool:
    return path.is_file() and os.access(path, os.X_OK)


# ---- parameters on the command line ---------------------------------------------------------
def _double(value: Any) -> str:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"expected a number, got {value!r}")
    f = float(value)
    if not math.isfinite(f):
        raise ParameterError(f"a parameter value must be finite, got {value!r}")
    text = repr(f)
    mantissa, e, exponent = text.partition("e")
    if "." not in mantissa:
        mantissa += ".0"
    return mantissa + e + exponent


def _string(value: str) -> str:
    return "'" + value.replace("'", "''") + "'"  # YAML single-quoted: always a string


def format_value(value: Any) -> str:
    """`value` as the text of `-p name:=VALUE` that ROS parses back with the same type: a float
    always with a decimal point (2.0, 1.0e-05), a string quoted, a list as `[a, b]`."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return _double(value)
    if isinstance(value, str):
        return _string(value)
    if isinstance(value, (list, tuple)):
        items = list(value)
        if not items:
            raise ParameterError("an empty list has no ROS parameter type")
        if all(isinstance(v, bool) for v in items):
            return "[" + ", ".join(format_value(v) for v in items) + "]"
        if all(isinstance(v, int) and not isinstance(v, bool) for v in items):
            return "[" + ", ".join(str(v) for v in items) + "]"
        if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in items):
            return "[" + ", ".join(_double(v) for v in items) + "]"
        if all(isinstance(v, str) for v in items):
            return "[" + ", ".join(_string(v) for v in items) + "]"
        raise ParameterError(f"a ROS parameter list holds one type only, got {items!r}")
    raise ParameterError(f"{value!r} ({type(value).__name__}) is not a ROS parameter value")


def ros_arguments(params: Mapping[str, Any], params_file: Path | None = None) -> list[str]:
    """`--ros-args [--params-file F] -p name:=value ...`; the -p values come after the file
    because ROS lets the later source win."""
    args = ["--ros-args"]
    if params_file is not None:
        args += ["--params-file", str(params_file)]
    for name, value in params.items():
        args += ["-p", f"{name}:={format_value(value)}"]
    return args


def _flatten(section: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in section.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(_flatten(value, name + "."))
        else:
            out[name] = value
    return out


def _file_parameters(path: Path, node: str) -> dict[str, Any]:
    """The parameters that `path` gives `node` (wildcard sections first, then its own)."""
    try:
        doc = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as err:
        raise ParameterError(f"cannot read the parameter file {path}: {err}") from err
    if doc is None:
        return {}
    if not isinstance(doc, Mapping):
        raise ParameterError(f"{path}: expected `node_name: ros__parameters: ...` sections")
    out: dict[str, Any] = {}
    for key in ("/**", "**", node, f"/{node}"):
        section = doc.get(key)
        if isinstance(section, Mapping) and isinstance(section.get("ros__parameters"), Mapping):
            out.update(_flatten(section["ros__parameters"]))
    return out


def _known(node: str, values: Mapping[str, Any]) -> dict[str, Any]:
    names = defaults(node)
    return {k: v for k, v in values.items() if k in names}


# ---- changes and results --------------------------------------------------------------------
@dataclass(frozen=True)
class Change:
    """Set `params` on a node once sim time reaches `t` (s): `node` is "controller"
    (/imcic_controller) or "sim" (/imcic_sim, whose `payload_mass` alone changes at runtime)."""

    t: float
    node: NodeKey
    params: Mapping[str, Any]

    def __post_init__(self) -> None:
        if self.node not in _NODES:
            raise ParameterError(f"Change.node must be 'controller' or 'sim', got {self.node!r}")
        if isinstance(self.t, bool) or not isinstance(self.t, (int, float)) or not math.isfinite(self.t) or self.t < 0:
            raise ParameterError(f"Change.t must be a sim time >= 0 s, got {self.t!r}")
        if not self.params:
            raise ParameterError(f"the change at t = {self.t:g} s sets no parameter")
        object.__setattr__(self, "params", dict(self.params))


@dataclass(frozen=True)
class AppliedChange:
    """A change and the sim time (s) at which its node's answer arrived: it took effect in
    [change.t, sim_time]."""

    change: Change
    sim_time: float


@dataclass
class RunResult:
    """What a run left behind."""

    out: Path  #: the run's folder
    bag: Path | None  #: the rosbag2 folder (out/bag), None without recording
    sim_stats: dict[str, Any]  #: the simulator's counters (its stats_file, out/sim_stats.json)
    returncodes: dict[str, int]  #: exit code per process: "controller", "recorder", "sim"
    log_dir: Path  #: out/logs: NAME.log per process (its command line, then its output), ros/ for ROS's own
    wall_time_s: float  #: from the first process start to the last process gone
    duration: float  #: the simulator's `duration`, s of sim time
    domain_id: int  #: the ROS_DOMAIN_ID the run used
    commands: dict[str, list[str]] = field(default_factory=dict)  #: the command line per process
    applied: list[AppliedChange] = field(default_factory=list)  #: the changes, in the order applied

    @property
    def ok(self) -> bool:
        """True if every process exited with code 0."""
        return all(rc == 0 for rc in self.returncodes.values())

    def log(self, name: str) -> str:
        """The log of process `name` ("controller", "recorder" or "sim")."""
        return (self.log_dir / f"{name}.log").read_text(errors="replace")


# ---- the domain -----------------------------------------------------------------------------
_counter = itertools.count()


def acquire_domain_id(timeout: float = 60.0) -> tuple[int, int]:
    """Lock a free ROS_DOMAIN_ID machine-wide; return (domain_id, lock_fd). Closing the fd
    frees it; flock() locks die with the process, so a crash leaves nothing stale."""
    DOMAIN_LOCK_DIR.mkdir(parents=True, exist_ok=True)
    with contextlib.suppress(OSError):
        DOMAIN_LOCK_DIR.chmod(0o1777)
    start = zlib.crc32(f"{os.getpid()}:{time.time_ns()}:{next(_counter)}".encode())
    deadline = time.monotonic() + timeout
    while True:
        for i in range(len(DOMAIN_IDS)):
            domain = DOMAIN_IDS[(start + i) % len(DOMAIN_IDS)]
            fd = os.open(DOMAIN_LOCK_DIR / f"domain-{domain}.lock", os.O_CREAT | os.O_RDWR, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                return domain, fd
            except BlockingIOError:
                os.close(fd)
        if time.monotonic() > deadline:
            raise RunError(f"no free ROS_DOMAIN_ID in {DOMAIN_LOCK_DIR} after {timeout:g} s")
        time.sleep(0.5)


@contextlib.contextmanager
def reserved_domain(domain_id: int | None) -> Iterator[int]:
    if domain_id is not None:
        if isinstance(domain_id, bool) or not isinstance(domain_id, int) or not 0 <= domain_id <= 232:
            raise ParameterError(f"domain_id must be an integer in [0, 232] (0-101 on Linux), got {domain_id!r}")
        yield domain_id
        return
    domain, fd = acquire_domain_id()
    try:
        yield domain
    finally:
        os.close(fd)


@contextlib.contextmanager
def _environ(**values: str | None) -> Iterator[None]:
    """os.environ with `values` set (None: removed), restored afterwards."""
    saved = {k: os.environ.get(k) for k in values}
    try:
        for k, v in values.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


# ---- processes ------------------------------------------------------------------------------
@dataclass
class _Process:
    name: str
    popen: subprocess.Popen[bytes]
    log: Path
    done: bool = False  # the leader is reaped and its process group is empty

    def running(self) -> bool:
        if not self.done and self.popen.poll() is not None and not group_alive(self.popen.pid):
            self.done = True
        return not self.done

    def tail(self) -> str:
        try:
            return self.log.read_text(errors="replace")[-LOG_TAIL:]
        except OSError:
            return ""


def group_alive(pgid: int) -> bool:
    """True while any process of group `pgid` exists (zombies are reaped slowly here)."""
    try:
        os.killpg(pgid, 0)
        return True
    except ProcessLookupError:
        return False
    except PermissionError:
        return True


def _start(name: str, cmd: list[str], env: Mapping[str, str], logs: Path) -> _Process:
    """`cmd` in a session (process group) of its own, its output in logs/NAME.log."""
    log = logs / f"{name}.log"
    with open(log, "wb") as f:
        f.write(f"$ {shlex.join(cmd)}\n".encode())
        f.flush()
        popen = subprocess.Popen(
            cmd, env=dict(env), stdin=subprocess.DEVNULL, stdout=f, stderr=subprocess.STDOUT, start_new_session=True
        )
    return _Process(name, popen, log)


def _signal_all(procs: Sequence[_Process], sig: signal.Signals) -> None:
    for p in procs:
        if p.running():
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.popen.pid, sig)  # the child leads its own group: pgid = its PID


def _wait_all(procs: Sequence[_Process], seconds: float) -> bool:
    deadline = time.monotonic() + seconds
    while True:
        if not any(p.running() for p in procs):
            return True
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)


def _stop(procs: Sequence[_Process]) -> None:
    """SIGINT to every process group, then SIGTERM, then SIGKILL, until all are gone; a second
    interrupt while waiting goes straight to SIGKILL."""
    try:
        for sig, wait in STOP_STEPS:
            if not any(p.running() for p in procs):
                break
            _signal_all(procs, sig)
            _wait_all(procs, wait)
    except KeyboardInterrupt:
        _signal_all(procs, signal.SIGKILL)
        _wait_all(procs, 5.0)
        raise
    for p in procs:
        if p.running():
            raise RunError(f"{p.name} (pid {p.popen.pid}) survived SIGKILL")


@contextlib.contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """A SIGTERM to this process raises KeyboardInterrupt, so that the clean-up runs."""
    import threading

    def handler(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt(f"signal {signum}")

    install = threading.current_thread() is threading.main_thread() and signal.getsignal(signal.SIGTERM) in (
        signal.SIG_DFL,
        None,
    )
    previous = signal.signal(signal.SIGTERM, handler) if install else None
    try:
        yield
    finally:
        if install:
            signal.signal(signal.SIGTERM, previous)


# ---- the in-process node --------------------------------------------------------------------
class _Monitor:
    """The runner's own node `imcic_run`: sim time from /clock, and the parameter clients."""

    def __init__(self, domain: int, log_dir: Path) -> None:
        import rclpy
        from rcl_interfaces.srv import SetParameters
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from rclpy.signals import SignalHandlerOptions
        from rosgraph_msgs.msg import Clock

        self.sim_time: float | None = None
        self.gates: list[Any] = []
        self.context = rclpy.Context()
        with _environ(
            ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
            ROS_LOCALHOST_ONLY=None,
            ROS_LOG_DIR=os.environ.get("ROS_LOG_DIR", str(log_dir / "ros")),
        ):
            rclpy.init(args=[], context=self.context, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
            try:
                self.node = rclpy.create_node(
                    RUN_NODE,
                    context=self.context,
                    use_global_arguments=False,
                    enable_rosout=False,
                    start_parameter_services=False,
                )
            except BaseException:
                rclpy.try_shutdown(context=self.context)
                raise
        # Only the newest time matters: best effort, depth 1 (compatible with the reliable /clock).
        qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST)
        self.node.create_subscription(Clock, "/clock", self._on_clock, qos)
        self.clients = {
            key: self.node.create_client(SetParameters, f"/{name}/set_parameters") for key, name in _NODES.items()
        }
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def ready(self, key: NodeKey) -> bool:
        """True once the set_parameters service of node `key` is found."""
        return bool(self.clients[key].service_is_ready())

    def open_gate(self) -> None:
        """Subscribe to both sensor topics: the simulator waits for these subscribers too."""
        from geometry_msgs.msg import WrenchStamped
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState

        qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST)
        self.gates = [
            self.node.create_subscription(JointState, "/joint_states", lambda msg: None, qos, raw=True),
            self.node.create_subscription(WrenchStamped, "/ft_sensor/wrench", lambda msg: None, qos, raw=True),
        ]

    def close_gate(self) -> None:
        """Drop the gate subscriptions once the simulator runs (it checks only at start)."""
        for gate in self.gates:
            self.node.destroy_subscription(gate)
        self.gates = []

    def _on_clock(self, msg: Any) -> None:
        self.sim_time = msg.clock.sec + msg.clock.nanosec * 1e-9

    def spin(self) -> None:
        self.executor.spin_once(timeout_sec=POLL_S)

    def call(self, change: Change) -> Any | None:
        """Send `change` if its node's service is up; the future of the call, or None."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        client = self.clients[change.node]
        if not client.service_is_ready():
            return None
        req = SetParameters.Request(
            parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in change.params.items()]
        )
        return client.call_async(req)

    def close(self) -> None:
        import rclpy

        self.executor.remove_node(self.node)
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


# ---- the run --------------------------------------------------------------------------------
def _check_changes(changes: Sequence[Change], duration: float) -> list[Change]:
    """The changes in time order, each value normalised to its parameter's type; the checks
    that need no running node (names, types, ranges, runtime-changeable) are made here."""
    out = []
    for c in changes:
        if not isinstance(c, Change):
            raise ParameterError(f"expected a Change, got {c!r}")
        if c.t >= duration:
            raise ParameterError(f"the change at t = {c.t:g} s comes at or after the end of the run ({duration:g} s)")
        if c.node == "sim" and set(c.params) - RUNTIME_SIM_PARAMS:
            fixed = ", ".join(sorted(set(c.params) - RUNTIME_SIM_PARAMS))
            raise ParameterError(
                f"the change at t = {c.t:g} s: {fixed} of {SIM_NODE} cannot change while it runs "
                f"(only {', '.join(sorted(RUNTIME_SIM_PARAMS))}); set it in sim= instead"
            )
        try:
            values = merge(_NODES[c.node], {}, c.params)
        except ParameterError as err:
            raise ParameterError(f"the change at t = {c.t:g} s: {err}") from err
        out.append(Change(float(c.t), c.node, values))
    return sorted(out, key=lambda c: c.t)


def _progress_bar(duration: float, enabled: bool) -> Any:
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(
        total=duration,
        desc="sim time",
        unit="s",
        file=sys.stderr,
        bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.2f}/{total:.2f} s [{elapsed}<{remaining}]",
    )


def run_experiment(
    out: Path,
    controller: Mapping[str, Any] = {},
    sim: Mapping[str, Any] = {},
    changes: Sequence[Change] = (),
    params_file: Path | None = None,
    record: bool = True,
    domain_id: int | None = None,
    progress: bool = True,
    timeout: float | None = None,
) -> RunResult:
    """Run one experiment through controller_node, recorder_node (if `record`) and sim_node.

    `controller` and `sim` are start-up parameter overrides (after `params_file`, which both
    nodes load, in the form of config/scenario.yaml); `changes` are applied over the nodes'
    set_parameters services as sim time passes each `t`. Writes out/bag (the rosbag2 bag),
    out/logs/NAME.log and out/sim_stats.json. Uses `domain_id`, or a free ROS_DOMAIN_ID locked
    machine-wide, with localhost discovery only. Ends when the simulator exits after its
    `duration` (sim time; must be > 0); `timeout` (wall clock, default 120 s + 10 × duration)
    bounds the whole run. Every process started is stopped before this returns or raises.

    Raises ParameterError for a bad argument (before anything starts), ChangeRefusedError for a
    change a node refuses (with its reason), RunError for a node that fails or a run that does
    not end in time, ExecutableNotFoundError if a node is not installed.
    """
    out = Path(out).absolute()
    if params_file is not None:
        params_file = Path(params_file).absolute()
        if not params_file.is_file():
            raise ParameterError(f"parameter file {params_file} does not exist")
    file_sim = _file_parameters(params_file, SIM_NODE) if params_file else {}
    file_controller = _file_parameters(params_file, CONTROLLER_NODE) if params_file else {}

    duration_value = sim.get("duration", file_sim.get("duration", defaults(SIM_NODE)["duration"]))
    if isinstance(duration_value, (int, float)) and not isinstance(duration_value, bool) and duration_value <= 0:
        raise ParameterError(
            f"duration = {duration_value!r} s: run_experiment needs a duration > 0 (0 runs until stopped)"
        )
    sim_values = merge(SIM_NODE, {}, sim)
    merge(SIM_NODE, merge(SIM_NODE, defaults(SIM_NODE), _known(SIM_NODE, file_sim)), sim_values)
    duration = float(duration_value)
    controller_values = merge(CONTROLLER_NODE, {}, controller)
    merge(
        CONTROLLER_NODE,
        merge(CONTROLLER_NODE, defaults(CONTROLLER_NODE), _known(CONTROLLER_NODE, file_controller)),
        controller_values,
    )
    for reserved in ("stats_file", "wait_for_subscribers"):
        if reserved in sim_values:
            raise ParameterError(f"sim parameter {reserved} is set by run_experiment itself")
    schedule = _check_changes(changes, duration)
    if timeout is None:
        timeout = 120.0 + 10.0 * duration
    if not timeout > 0:
        raise ParameterError(f"timeout must be > 0 s, got {timeout!r}")

    bag = out / "bag" if record else None
    if bag is not None and bag.exists():
        raise ParameterError(f"{bag} exists already: give each run a new out folder")
    commands = {
        "controller": node_command("controller_node") + ros_arguments(controller_values, params_file),
    }
    if bag is not None:
        commands["recorder"] = node_command("recorder_node") + ros_arguments({"output": str(bag)}, params_file)
    stats_path = out / "sim_stats.json"
    # The simulator waits for the sensor topics' subscribers: controller, recorder, the runner's gate.
    sim_args = dict(sim_values, stats_file=str(stats_path), wait_for_subscribers=(2 if record else 1) + 1)
    commands["sim"] = node_command("sim_node") + ros_arguments(sim_args, params_file)

    logs = out / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    stats_path.unlink(missing_ok=True)

    procs: list[_Process] = []
    applied: list[AppliedChange] = []
    with reserved_domain(domain_id) as domain, _sigterm_as_interrupt():
        env = dict(os.environ)
        env.pop("ROS_LOCALHOST_ONLY", None)  # deprecated in Jazzy, conflicts with the range
        env.setdefault("AMENT_PREFIX_PATH", sys.prefix)
        env.update(
            ROS_DOMAIN_ID=str(domain),
            ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
            ROS_LOG_DIR=str(logs / "ros"),
            PYTHONUNBUFFERED="1",
        )
        monitor = _Monitor(domain, logs)
        bar = None
        started = time.monotonic()
        try:
            deadline = started + timeout
            for name, cmd in commands.items():
                procs.append(_start(name, cmd, env, logs))
            # Under the lockstep loop's load, discovery can lag by seconds: the services that
            # the changes call are found first, then the gate lets the simulator take its first step.
            for key in dict.fromkeys(c.node for c in schedule):
                _wait_for(monitor, procs, key, deadline)
            monitor.open_gate()  # the simulator's last awaited subscriber: it starts now
            by_name = {p.name: p for p in procs}
            bar = _progress_bar(duration, progress)
            _follow(monitor, by_name, schedule, applied, duration, deadline, bar)
            if bag is not None:
                _wait_until_written(bag, [p for p in procs if p.name == "recorder"])
            for p in procs:  # the recorder and the controller must still be there, to be stopped
                if p.name != "sim" and p.popen.poll() is not None:
                    raise RunError(_exited(p, "before it was stopped"))
        finally:
            if bar is not None:
                bar.close()
            try:
                _stop(procs)
            finally:
                monitor.close()
        wall = time.monotonic() - started

    returncodes = {p.name: int(p.popen.returncode) for p in procs}
    for p in procs:
        if returncodes[p.name] != 0:
            raise RunError(_exited(p, "on SIGINT" if p.name != "sim" else "at the end of the run"))
    try:
        stats = json.loads(stats_path.read_text())
    except (OSError, ValueError) as err:
        raise RunError(f"the simulator wrote no stats to {stats_path}: {err}; see {logs / 'sim.log'}") from err
    if bag is not None and not (bag / "metadata.yaml").is_file():
        raise RunError(f"the recorder left no finished bag at {bag} (no metadata.yaml); see {logs / 'recorder.log'}")
    return RunResult(
        out=out,
        bag=bag,
        sim_stats=stats,
        returncodes=returncodes,
        log_dir=logs,
        wall_time_s=wall,
        duration=duration,
        domain_id=domain,
        commands=commands,
        applied=applied,
    )


def _bag_size(bag: Path) -> int:
    try:
        return sum(f.stat().st_size for f in bag.iterdir() if f.is_file())
    except OSError:
        return 0


def _wait_until_written(bag: Path, recorder: Sequence[_Process]) -> None:
    """Wait until the recorder has written what it received: its bag stops growing."""
    size, quiet_since, end = _bag_size(bag), time.monotonic(), time.monotonic() + SETTLE_MAX_S
    while time.monotonic() - quiet_since < QUIET_S and time.monotonic() < end:
        if any(p.popen.poll() is not None for p in recorder):
            return
        time.sleep(0.1)
        now_size = _bag_size(bag)
        if now_size != size:
            size, quiet_since = now_size, time.monotonic()


def _wait_for(monitor: _Monitor, procs: Sequence[_Process], key: NodeKey, deadline: float) -> None:
    """Spin until the set_parameters service of node `key` is found."""
    while not monitor.ready(key):
        monitor.spin()
        for p in procs:
            if p.popen.poll() is not None:
                raise RunError(_exited(p, "at start-up"))
        if time.monotonic() > deadline:
            raise RunError(f"/{_NODES[key]}/set_parameters did not appear within the timeout")


def _exited(p: _Process, when: str) -> str:
    return f"{p.name} exited with code {p.popen.returncode} {when}; {p.log}:\n{p.tail()}"


def _follow(
    monitor: _Monitor,
    procs: Mapping[str, _Process],
    schedule: Sequence[Change],
    applied: list[AppliedChange],
    duration: float,
    deadline: float,
    bar: Any,
) -> None:
    """Spin until the simulator exits, applying `schedule` as sim time passes each change."""
    pending = list(schedule)
    inflight: tuple[Change, Any, float] | None = None  # change, future, wall time sent
    shown = 0.0
    sim = procs["sim"]

    def settle_call() -> None:
        nonlocal inflight
        if inflight is None or not inflight[1].done():
            return
        change, future, _ = inflight
        inflight = None
        results = list(future.result().results)
        refused = {
            name: r.reason or "refused without a reason" for name, r in zip(change.params, results) if not r.successful
        }
        if refused:
            raise ChangeRefusedError(change, refused)
        applied.append(AppliedChange(change, monitor.sim_time if monitor.sim_time is not None else change.t))

    while sim.popen.poll() is None:
        monitor.spin()
        now = monitor.sim_time
        if now is not None and now > 0.0:
            monitor.close_gate()
        if bar is not None and now is not None and now - shown >= 0.01:
            bar.update(min(now, duration) - shown)
            shown = min(now, duration)
        settle_call()
        if inflight is None and pending and now is not None and now >= pending[0].t:
            future = monitor.call(pending[0])
            if future is not None:
                inflight = (pending.pop(0), future, time.monotonic())
        if inflight is not None and time.monotonic() - inflight[2] > CALL_TIMEOUT_S:
            raise RunError(f"/{_NODES[inflight[0].node]} did not answer the change at t = {inflight[0].t:g} s")
        for p in procs.values():
            if p is not sim and p.popen.poll() is not None:
                raise RunError(_exited(p, f"while the run was at t = {now or 0.0:.3f} s"))
        if time.monotonic() > deadline:
            raise RunError(
                f"the run did not end within its timeout (sim time {now or 0.0:.3f} of {duration:g} s); "
                f"logs in {sim.log.parent}"
            )
        time.sleep(POLL_S)

    # A call sent just before the end may still be answered.
    end = time.monotonic() + 1.0
    while inflight is not None and time.monotonic() < end:
        monitor.spin()
        settle_call()
    if sim.popen.returncode != 0:
        raise RunError(_exited(sim, "before the end of the run"))
    if bar is not None:
        bar.update(duration - shown)
    if inflight is not None or pending:
        missed = ", ".join(f"t = {c.t:g} s" for c in ([inflight[0]] if inflight else []) + pending)
        raise RunError(f"the run ended before the change(s) at {missed} could be applied")
