"""Run an experiment through the real ROS 2 nodes, as a user's script would.

`run_experiment` starts controller_node, recorder_node (optional) and sim_node as separate
processes on a ROS_DOMAIN_ID of their own (localhost discovery only), applies scheduled
parameter changes over the nodes' `set_parameters` services as sim time passes them, waits
for the simulator to end its run, then stops every process it started::

    from pathlib import Path
    from imcic_ros.experiment import Change, run_experiment

    result = run_experiment(
        Path("runs/payload"),
        controller={"law": "imc_tde"},
        sim={"duration": 12.0},
        changes=[Change(2.0, "sim", {"payload_mass": 6.0}), Change(8.0, "controller", {"law": "pb_ic"})],
    )
    print(result.sim_stats["steps"], result.bag)

With `namespace="/arm2"` every node runs under /arm2 (`-r __ns:=/arm2 -r /clock:=/arm2/clock`):
its topics are /arm2/joint_states ..., its clock /arm2/clock, its nodes /arm2/imcic_sim ..., and
the bag holds those names; so several runs can share one ROS domain (pass the same
`domain_id=`) without seeing each other.

The simulator is started with `wait_for_subscribers` counting the runner's own node as well
(2 + recorder): it takes no step before the services that the changes call have been found.
The controller's `wait_for_subscribers` counts the readers of its answers (`controller_readers`):
it subscribes to the states, and so lets the simulator start, once none of them can miss the
first answers (a recorder's bag would lack them otherwise).
A change lands when the node answers the call, a few milliseconds of sim time after its `t`
(the simulator does not wait for it); `RunResult.applied` gives the sim time of each answer.
Start-up values belong in `controller=` / `sim=`, not in a change at t = 0.
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from imcic_ros.core.parameters import CONTROLLER_NODE, RECORDER_NODE, SIM_NODE, defaults, merge
from imcic_ros.core.sim_time import NS_PER_S
from imcic_ros.errors import ParameterError, RunError
from imcic_ros.experiment.arguments import file_parameters, known_parameters, ros_arguments
from imcic_ros.experiment.changes import AppliedChange, Change, ChangeRefusedError, NodeKey, check_changes
from imcic_ros.experiment.domains import reserved_domain
from imcic_ros.experiment.executables import how_started, node_command
from imcic_ros.experiment.monitor import POLL_S, Monitor
from imcic_ros.experiment.processes import Process, sigterm_as_interrupt, start, stop_recorder_last
from imcic_ros.interface import (
    COMMANDS,
    IMPEDANCE_ERROR,
    JOINT_STATES,
    RECORDED_TOPICS,
    REFERENCE,
    namespace_arguments,
    qualified,
    validated_namespace,
)

__all__ = ["RunResult", "run_experiment"]

#: After the simulator's exit the recorder is stopped once its bag has not grown for QUIET_S
#: (it hands its data to the OS every flush_period, 0.5 s by default), or after SETTLE_MAX_S.
QUIET_S = 1.0
SETTLE_MAX_S = 60.0
CALL_TIMEOUT_S = 20.0  # longest wait for a set_parameters answer, wall clock
ANSWER_TIMEOUT_S = 10.0  # longest wait for the controller's answer to the last state, wall clock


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
    namespace: str = ""  #: the namespace the nodes ran under ("" for the root)

    @property
    def ok(self) -> bool:
        """True if every process exited with code 0."""
        return all(rc == 0 for rc in self.returncodes.values())

    def log(self, name: str) -> str:
        """The log of process `name` ("controller", "recorder" or "sim")."""
        return (self.log_dir / f"{name}.log").read_text(errors="replace")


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
    namespace: str = "",
) -> RunResult:
    """Run one experiment through controller_node, recorder_node (if `record`) and sim_node.

    `controller` and `sim` are start-up parameter overrides (after `params_file`, which both
    nodes load, in the form of config/scenario.yaml); `changes` are applied over the nodes'
    set_parameters services as sim time passes each `t`. Writes out/bag (the rosbag2 bag),
    out/logs/NAME.log and out/sim_stats.json. Uses `domain_id`, or a free ROS_DOMAIN_ID locked
    machine-wide, with localhost discovery only. Ends when the simulator exits after its
    `duration` (sim time; must be > 0); `timeout` (wall clock, default 120 s + 10 × duration)
    bounds the whole run. `namespace` ("" the root, or e.g. "/arm2") moves every node, its topics
    and its clock under that namespace, so that runs in different namespaces can share a domain.
    Every process started is stopped before this returns or raises.

    Raises ParameterError for a bad argument (before anything starts), ChangeRefusedError for a
    change a node refuses (with its reason), RunError for a node that fails or a run that does
    not end in time, ExecutableNotFoundError if a node is not installed.
    """
    out = Path(out).absolute()
    ns = validated_namespace(namespace)
    if params_file is not None:
        params_file = Path(params_file).absolute()
        if not params_file.is_file():
            raise ParameterError(f"parameter file {params_file} does not exist")
    file_sim = file_parameters(params_file, SIM_NODE) if params_file else {}
    file_controller = file_parameters(params_file, CONTROLLER_NODE) if params_file else {}

    duration_value = sim.get("duration", file_sim.get("duration", defaults(SIM_NODE)["duration"]))
    if isinstance(duration_value, (int, float)) and not isinstance(duration_value, bool) and duration_value <= 0:
        raise ParameterError(
            f"duration = {duration_value!r} s: run_experiment needs a duration > 0 (0 runs until stopped)"
        )
    sim_values = merge(SIM_NODE, {}, sim)
    merge(SIM_NODE, merge(SIM_NODE, defaults(SIM_NODE), known_parameters(SIM_NODE, file_sim)), sim_values)
    duration = float(duration_value)
    controller_values = merge(CONTROLLER_NODE, {}, controller)
    merge(
        CONTROLLER_NODE,
        merge(CONTROLLER_NODE, defaults(CONTROLLER_NODE), known_parameters(CONTROLLER_NODE, file_controller)),
        controller_values,
    )
    for reserved in ("stats_file", "wait_for_subscribers"):
        if reserved in sim_values:
            raise ParameterError(f"sim parameter {reserved} is set by run_experiment itself")
    if "wait_for_subscribers" in controller_values:
        raise ParameterError("controller parameter wait_for_subscribers is set by run_experiment itself")
    schedule = check_changes(changes, duration)
    if timeout is None:
        timeout = 120.0 + 10.0 * duration
    if not timeout > 0:
        raise ParameterError(f"timeout must be > 0 s, got {timeout!r}")

    bag = out / "bag" if record else None
    if bag is not None and bag.exists():
        raise ParameterError(f"{bag} exists already: give each run a new out folder")
    # The controller waits for the readers of its answers, the simulator for its subscribers
    # (the controller among them): the run starts when no node can miss its first messages.
    readers = controller_readers(recorder_topics(params_file) if record else None, follow_clock=True)
    controller_args = dict(controller_values, wait_for_subscribers=readers)
    commands = {
        "controller": node_command("controller_node") + ros_arguments(controller_args, params_file),
    }
    if bag is not None:
        commands["recorder"] = node_command("recorder_node") + ros_arguments({"output": str(bag)}, params_file)
    stats_path = out / "sim_stats.json"
    # The simulator waits for the sensor topics' subscribers: controller, recorder, the runner's gate.
    sim_args = dict(sim_values, stats_file=str(stats_path), wait_for_subscribers=(2 if record else 1) + 1)
    commands["sim"] = node_command("sim_node") + ros_arguments(sim_args, params_file)
    for cmd in commands.values():
        cmd += namespace_arguments(ns)  # inside --ros-args: -r __ns:=NS -r /clock:=NS/clock

    logs = out / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    stats_path.unlink(missing_ok=True)

    procs: list[Process] = []
    applied: list[AppliedChange] = []
    with reserved_domain(domain_id) as domain, sigterm_as_interrupt():
        env = node_environment(domain, logs)
        monitor = Monitor(domain, logs, ns)
        bar = None
        started = time.monotonic()
        try:
            deadline = started + timeout
            for name, cmd in commands.items():
                procs.append(start(name, cmd, env, logs, how_started(cmd)))
            # Under the lockstep loop's load, discovery can lag by seconds: the services that
            # the changes call are found first, then the gate lets the simulator take its first step.
            for key in dict.fromkeys(c.node for c in schedule):
                _wait_for(monitor, procs, key, deadline)
            monitor.open_gate()  # the simulator's last awaited subscriber: it starts now
            by_name = {p.name: p for p in procs}
            bar = _progress_bar(duration, progress)
            _follow(monitor, by_name, schedule, applied, duration, deadline, bar)
            if bag is not None:
                _wait_for_last_answer(monitor, by_name["controller"], duration)
                _wait_until_written(bag, [p for p in procs if p.name == "recorder"])
            for p in procs:  # the recorder and the controller must still be there, to be stopped
                if p.name != "sim" and p.popen.poll() is not None:
                    raise RunError(_exited(p, "before it was stopped"))
        finally:
            if bar is not None:
                bar.close()
            try:
                stop_recorder_last(procs)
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
    if bag is not None:
        check_bag(bag, stats, ns, logs / "recorder.log")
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
        namespace=ns,
    )


def node_environment(domain: int, logs: Path) -> dict[str, str]:
    """The environment of a run's node processes: this one's, on ROS_DOMAIN_ID `domain` with
    localhost discovery, ROS's own logs under `logs`/ros, unbuffered output."""
    env = dict(os.environ)
    env.pop("ROS_LOCALHOST_ONLY", None)  # deprecated in Jazzy, conflicts with the range
    env.setdefault("AMENT_PREFIX_PATH", sys.prefix)
    env.update(
        ROS_DOMAIN_ID=str(domain),
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
        ROS_LOG_DIR=str(logs / "ros"),
        PYTHONUNBUFFERED="1",
    )
    return env


def recorder_topics(params_file: Path | None) -> list[str]:
    """The topics the recorder of a run records: its `topics` in `params_file`, else the default."""
    given = file_parameters(params_file, RECORDER_NODE).get("topics") if params_file else None
    return [str(t) for t in given] if isinstance(given, list) else list(RECORDED_TOPICS)


def controller_readers(recorded: Sequence[str] | None, follow_clock: bool) -> int:
    """The controller's `wait_for_subscribers` in a run: the readers of its answers that the
    run starts, in all: the simulator's of the commands, the recorder's of those of the
    commands, the reference and σ among its topics `recorded` (None: no recorder), the
    runner's of the reference (`follow_clock`, Monitor). A topic named in another form than
    the recorder's own (an absolute name under a namespace) is not counted: too few readers
    only shorten the wait, too many would make it endless."""
    names = {t.lstrip("/") for t in recorded or ()}
    recorder = sum(1 for topic in (COMMANDS, REFERENCE, IMPEDANCE_ERROR) if topic in names)
    return 1 + recorder + (1 if follow_clock else 0)


def check_bag(bag: Path, stats: Mapping[str, Any], namespace: str, log: Path) -> None:
    """RunError unless the closed bag holds every state the simulator published (steps + 1:
    t = 0 too) and, in lockstep, the controller's answer to each: a bag that lost messages
    (a recorder that fell further behind than the publishers' history) would give other
    figures than the run had. `log`: the recorder's log, named in the error."""
    import yaml

    try:
        info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    except (OSError, KeyError, TypeError, yaml.YAMLError) as err:
        raise RunError(f"the recorder left no finished bag at {bag} ({err}); see {log}") from err
    counts = {t["topic_metadata"]["name"]: int(t["message_count"]) for t in info["topics_with_message_count"]}
    wanted = {qualified(namespace, JOINT_STATES): int(stats["steps"]) + 1}
    if stats.get("mode") == "lockstep":
        wanted[qualified(namespace, REFERENCE)] = int(stats["steps"]) + 1
    short = {t: (counts.get(t, 0), n) for t, n in wanted.items() if counts.get(t, 0) < n}
    if short:
        text = ", ".join(f"{t}: {got} of {n}" for t, (got, n) in short.items())
        raise RunError(f"the bag {bag} lost messages of the run ({text}); see {log}")


def _bag_size(bag: Path) -> int:
    try:
        return sum(f.stat().st_size for f in bag.iterdir() if f.is_file())
    except OSError:
        return 0


def _wait_for_last_answer(monitor: Monitor, controller: Process, duration: float) -> None:
    """Spin until the controller has answered the simulator's last state (its reference of
    t = duration is out), or up to ANSWER_TIMEOUT_S: on a loaded machine the controller may
    still be working on it when the simulator has gone, and the bag would lose that sample."""
    last_ns = round(duration * NS_PER_S) - NS_PER_S // 20_000  # half a period at 10 kHz: no rounding trap
    end = time.monotonic() + ANSWER_TIMEOUT_S
    while monitor.answered_ns < last_ns and time.monotonic() < end and controller.popen.poll() is None:
        monitor.spin()


def _wait_until_written(bag: Path, recorder: Sequence[Process]) -> None:
    """Wait until the recorder has written what it received: its bag stops growing."""
    size, quiet_since, end = _bag_size(bag), time.monotonic(), time.monotonic() + SETTLE_MAX_S
    while time.monotonic() - quiet_since < QUIET_S and time.monotonic() < end:
        if any(p.popen.poll() is not None for p in recorder):
            return
        time.sleep(0.1)
        now_size = _bag_size(bag)
        if now_size != size:
            size, quiet_since = now_size, time.monotonic()


def _wait_for(monitor: Monitor, procs: Sequence[Process], key: NodeKey, deadline: float) -> None:
    """Spin until the set_parameters service of node `key` is found."""
    while not monitor.ready(key):
        monitor.spin()
        for p in procs:
            if p.popen.poll() is not None:
                raise RunError(_exited(p, "at start-up"))
        if time.monotonic() > deadline:
            raise RunError(f"{monitor.node_name(key)}/set_parameters did not appear within the timeout")


def _exited(p: Process, when: str) -> str:
    return f"{p.name} exited with code {p.popen.returncode} {when}; {p.log}:\n{p.tail()}"


def _follow(
    monitor: Monitor,
    procs: Mapping[str, Process],
    schedule: Sequence[Change],
    applied: list[AppliedChange],
    duration: float,
    deadline: float,
    bar: Any,
    ended: Callable[[], bool] | None = None,
) -> None:
    """Spin until the run has ended (`ended()`; by default: the simulator has exited),
    applying `schedule` as sim time passes each change."""
    pending = list(schedule)
    inflight: tuple[Change, Any, float] | None = None  # change, future, wall time sent
    shown = 0.0
    sim = procs["sim"]
    sim_may_exit = ended is None
    if ended is None:

        def ended() -> bool:
            return sim.popen.poll() is not None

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

    while not ended():
        monitor.spin()
        now = monitor.sim_time
        if (now is not None and now > 0.0) or monitor.run_started:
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
            late = inflight[0]
            raise RunError(f"{monitor.node_name(late.node)} did not answer the change at t = {late.t:g} s")
        for p in procs.values():
            if (p is not sim or not sim_may_exit) and p.popen.poll() is not None:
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
    if sim.popen.poll() not in (None, 0):
        raise RunError(_exited(sim, "before the end of the run"))
    if bar is not None:
        bar.update(duration - shown)
    if inflight is not None or pending:
        missed = ", ".join(f"t = {c.t:g} s" for c in ([inflight[0]] if inflight else []) + pending)
        raise RunError(f"the run ended before the change(s) at {missed} could be applied")
