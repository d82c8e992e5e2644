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
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from imcic_ros.core.parameters import CONTROLLER_NODE, SIM_NODE, defaults, merge
from imcic_ros.errors import ParameterError, RunError
from imcic_ros.experiment.arguments import file_parameters, known_parameters, ros_arguments
from imcic_ros.experiment.changes import AppliedChange, Change, check_changes
from imcic_ros.experiment.domains import reserved_domain
from imcic_ros.experiment.executables import how_started, node_command, node_environment
from imcic_ros.experiment.follow import follow, progress_bar, wait_for_last_answer, wait_for_service
from imcic_ros.experiment.monitor import Monitor
from imcic_ros.experiment.processes import Process, sigterm_as_interrupt, start, stop_recorder_last
from imcic_ros.experiment.recording import check_bag, controller_readers, recorder_topics, wait_until_written
from imcic_ros.interface import namespace_arguments, validated_namespace

__all__ = ["RunResult", "run_experiment"]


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
                wait_for_service(monitor, procs, key, deadline)
            monitor.open_gate()  # the simulator's last awaited subscriber: it starts now
            by_name = {p.name: p for p in procs}
            bar = progress_bar(duration, progress)
            follow(monitor, by_name, schedule, applied, duration, deadline, bar)
            if bag is not None:
                wait_for_last_answer(monitor, by_name["controller"], duration)
                wait_until_written(bag, [p for p in procs if p.name == "recorder"])
            for p in procs:  # the recorder and the controller must still be there, to be stopped
                if p.name != "sim" and p.popen.poll() is not None:
                    raise RunError(p.exit_message("before it was stopped"))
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
            raise RunError(p.exit_message("on SIGINT" if p.name != "sim" else "at the end of the run"))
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
