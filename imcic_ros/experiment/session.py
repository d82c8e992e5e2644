"""Many runs through one simulator, one controller and one recorder: one bag per run.

Starting three processes and letting DDS discover them costs seconds per run; a `Session`
starts them once (the simulator with `hold_at_end`, the recorder idle) and then runs one
experiment after another::

    from pathlib import Path
    from imcic_ros.experiment import Session

    with Session(Path("runs"), sim={"command_timeout": 10.0}) as session:
        for law in ("pb_ic", "imc_tde"):
            result = session.run(Path("runs") / law, controller={"law": law}, sim={"payload_mass": 6.0})
            print(result.bag, result.sim_stats["steps"])

Between two runs, in this order: the recorder's `output` is set to '' (it closes the last bag,
summary, footer and metadata.yaml, once the run's last messages are in); every runtime
parameter of the controller is set to the next run's value in one set_parameters_atomically
call (nothing of the previous run carries over), and the simulator's `payload_mass` likewise;
the recorder's `output` is set to the next bag (it snapshots the nodes' parameters into it);
the simulator's `~/reset` puts the world back at t = 0 (sim time restarts at 0, and the
reset's clock is the bag's first message; the controller sees time go back and starts its
law again); then the runner's gate opens and the simulator takes the run's first step. A run
is what a fresh set of processes would do: the report of each bag equals the in-process
runner's (test/test_session.py).

The simulator's read-only parameters (mode, sensors, wall, `duration` ...) belong to the
session: a run that needs others needs another session.

`composed=True` starts the three nodes in one process (`composed_nodes`, imcic_ros/composed.py)
instead of three: the same nodes, names and parameters (each node's values in a parameter file
by node name, out/composed_nodes.yaml), about half the CPU a recorded step, and the same
runs to the bit. `imcic paper` runs two such sessions side by side.
"""

from __future__ import annotations

import contextlib
import json
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

from imcic_ros.core.parameters import CONTROLLER_NODE, RECORDER_NODE, SIM_NODE, runtime_names
from imcic_ros.errors import RunError
from imcic_ros.experiment.arguments import node_parameter_file, ros_arguments
from imcic_ros.experiment.changes import AppliedChange, Change
from imcic_ros.experiment.checks import CheckedRun, checked_run, start_values
from imcic_ros.experiment.domains import reserved_domain
from imcic_ros.experiment.executables import how_started, node_command, node_environment
from imcic_ros.experiment.follow import CALL_TIMEOUT_S, follow, progress_bar, wait_for_last_answer
from imcic_ros.experiment.monitor import Monitor
from imcic_ros.experiment.processes import Process, sigterm_as_interrupt, start, stop_recorder_last
from imcic_ros.experiment.recording import check_bag, controller_readers, recorder_topics
from imcic_ros.experiment.result import RunResult
from imcic_ros.interface import namespace_arguments, qualified, validated_namespace

__all__ = ["Session"]

#: How long the processes may take to come up and be found, wall s.
START_TIMEOUT_S = 120.0


class Session:
    """controller_node, recorder_node (if `record`) and sim_node started once, on a
    ROS_DOMAIN_ID of their own, for any number of `run`s; with `composed`, the three nodes in
    one process, composed_nodes (the recorder idle without `record`). `out` holds the
    session's logs (out/logs/NAME.log: sim, controller, recorder, or nodes when composed) and
    the simulator's stats file; `controller`, `sim` and `params_file` are the start-up values,
    as in `run_experiment`. `follow_clock` False: the runner reads neither the clock nor the
    controller's answers (Monitor), and a run ends when the simulator has written its stats;
    its runs then take no timed changes and show no progress bar. Use it as a context manager,
    or call `close()`: every process started is stopped, by its PID, whatever happened.

    The checks of the start-up values are made here, before anything starts (ParameterError);
    with `start` False the processes start at `start()` (`run_experiment`: a one-run session
    whose run is checked too before they start)."""

    def __init__(
        self,
        out: Path,
        controller: Mapping[str, Any] = {},
        sim: Mapping[str, Any] = {},
        params_file: Path | None = None,
        record: bool = True,
        domain_id: int | None = None,
        namespace: str = "",
        composed: bool = False,
        follow_clock: bool = True,
        start: bool = True,
    ) -> None:
        self.out = Path(out).absolute()
        self.composed = composed
        self.follow_clock = follow_clock
        self.namespace = validated_namespace(namespace)
        self.record = record
        values = start_values(controller, sim, params_file)
        params_file, sim, controller = values.params_file, values.sim, values.controller
        self.start_values = values  #: what `checks.checked_run` checks a run against
        #: Every parameter's value at start-up: what each run starts from.
        self.sim_values, self.controller_values = values.sim_values, values.controller_values
        self.duration = values.duration

        self.stats_path = self.out / "sim_stats.json"
        self.log_dir = self.out / "logs"
        sim_args = dict(
            sim,
            stats_file=str(self.stats_path),
            hold_at_end=True,
            # controller, recorder (composed: there, idle, without `record`), the runner's gate
            wait_for_subscribers=(2 if record or composed else 1) + 1,
        )
        # The readers of the controller's answers: the simulator, the recorder, the Monitor.
        recorded = recorder_topics(params_file) if record or composed else None
        controller_args = dict(controller, wait_for_subscribers=controller_readers(recorded, follow_clock))
        recorder_args = {"output": ""}  # idle until the first run names its bag
        self.commands: dict[str, list[str]] = {}
        if composed:
            nodes_file = self.out / "composed_nodes.yaml"
            self.out.mkdir(parents=True, exist_ok=True)
            nodes_file.write_text(
                node_parameter_file(
                    {CONTROLLER_NODE: controller_args, RECORDER_NODE: recorder_args, SIM_NODE: sim_args}
                )
            )
            # The user's file first, then each node's own values: the later file wins.
            args = [*ros_arguments({}, params_file), "--params-file", str(nodes_file)]
            self.commands["nodes"] = node_command("composed_nodes") + args
        else:
            self.commands["controller"] = node_command("controller_node") + ros_arguments(controller_args, params_file)
            if record:
                self.commands["recorder"] = node_command("recorder_node") + ros_arguments(recorder_args, params_file)
            self.commands["sim"] = node_command("sim_node") + ros_arguments(sim_args, params_file)
        for cmd in self.commands.values():
            cmd += namespace_arguments(self.namespace)

        self.runs = 0  #: runs completed
        self._failed: str | None = None
        self._procs: list[Process] = []
        self._stack = contextlib.ExitStack()
        self.domain_id = -1  # until start()
        self._domain_id = domain_id
        if start:
            self.start()

    def start(self) -> None:
        """Start the session's processes, on a ROS_DOMAIN_ID of their own."""
        if self._procs:
            raise RunError("this session has started already")
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.stats_path.unlink(missing_ok=True)
        follow_clock, composed = self.follow_clock, self.composed
        try:
            self.domain_id = self._stack.enter_context(reserved_domain(self._domain_id))
            self._stack.enter_context(sigterm_as_interrupt())
            env = node_environment(self.domain_id, self.log_dir)
            self.monitor = Monitor(self.domain_id, self.log_dir, self.namespace, follow_clock)
            self._stack.callback(self.monitor.close)
            self._stack.callback(lambda: stop_recorder_last(self._procs))
            for name, cmd in self.commands.items():
                self._procs.append(start(name, cmd, env, self.log_dir, how_started(cmd)))
            # Each node's process: the one process of a composed session for all three.
            self._by_name = {p.name: p for p in self._procs}
            if composed:
                self._by_name.update(sim=self._procs[0], controller=self._procs[0], recorder=self._procs[0])
        except BaseException:
            self._stack.close()
            raise

    @property
    def pids(self) -> dict[str, int]:
        """The process id of each of the session's processes ("sim", "controller", "recorder";
        "nodes" when composed)."""
        return {p.name: p.popen.pid for p in self._procs}

    # ---- life -------------------------------------------------------------------------
    def __enter__(self) -> Session:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def close(self, check: bool = False) -> dict[str, int]:
        """Stop every process (SIGINT: the recorder closes an open bag) and free the domain;
        the exit code per process. `check`: RunError for a process that exited with another."""
        self._stack.close()
        for p in self._procs:
            if check and p.popen.returncode != 0:
                raise RunError(p.exit_message("when the runner stopped it"))
        return {p.name: int(p.popen.returncode) for p in self._procs if p.popen.returncode is not None}

    # ---- one run ----------------------------------------------------------------------
    def run(
        self,
        out: Path,
        controller: Mapping[str, Any] = {},
        sim: Mapping[str, Any] = {},
        changes: Sequence[Change] = (),
        progress: bool = False,
        timeout: float | None = None,
    ) -> RunResult:
        """One run of `duration` s of sim time into `out` (out/bag, out/sim_stats.json):
        `controller` and `sim` on top of the session's start-up values, `changes` as in
        `run_experiment`, within `timeout` wall s (60 + 10 × duration). Raises ParameterError
        (nothing started) for what `checks.checked_run` refuses; RunError if a node fails (the session
        is then unusable: close it)."""
        self._usable()
        values, record, follow_clock = self.start_values, self.record, self.follow_clock
        run = checked_run(values, record, follow_clock, out, controller, sim, changes, progress, timeout)
        return self.run_checked(run)

    def run_checked(self, run: CheckedRun) -> RunResult:
        """The run that `checks.checked_run` checked (see `run`)."""
        self._usable()
        out, bag, ctl_values, sim_values, schedule = run.out, run.bag, run.controller, run.sim, run.schedule
        sim_runtime, ctl_runtime = runtime_names(SIM_NODE), runtime_names(CONTROLLER_NODE)
        progress, timeout = run.progress, run.timeout
        started = time.monotonic()
        deadline = started + timeout
        applied: list[AppliedChange] = []
        bar = None
        try:
            monitor = self.monitor
            self._set(CONTROLLER_NODE, {k: ctl_values[k] for k in ctl_runtime}, deadline)
            self._set(SIM_NODE, {k: sim_values[k] for k in sim_runtime}, deadline)
            if bag is not None:
                out.mkdir(parents=True, exist_ok=True)
                self._set(RECORDER_NODE, {"output": str(bag)}, deadline)
            monitor.sim_time, monitor.answered_ns = None, -1  # the last run's: the gate must not close on them
            if self.runs:
                # The reset's clock (t = 0) is the first message of the new bag: every node's
                # time is the new run's before its first state.
                answer = self._call(lambda: monitor.trigger(f"{SIM_NODE}/reset"), "reset the simulator", deadline)
                if not answer.success:
                    raise RunError(f"{qualified(self.namespace, SIM_NODE)}/reset refused: {answer.message}")
                if self.follow_clock:
                    # (Without the clock: the simulator resets as it answers, before it can see the gate.)
                    self._spin_until(lambda: monitor.sim_time is not None, "see the clock go back to 0", deadline)
                monitor.sim_time = None
            out.mkdir(parents=True, exist_ok=True)
            monitor.open_gate()  # the simulator's last awaited subscriber: the run starts now
            bar = progress_bar(self.duration, progress)
            run_index = self.runs + 1
            follow(
                monitor, self._by_name, schedule, applied, self.duration, deadline, bar, lambda: self._ended(run_index)
            )
            stats = self._stats()
            if bag is not None:
                if self.follow_clock:
                    wait_for_last_answer(monitor, self._by_name["controller"], self.duration)
                # (Without the clock, the controller's last answer, a moment after the state, is
                # still in time for the switch, which waits for a pause of the traffic; check_bag
                # refuses a bag that lacks it.)
                self._set(RECORDER_NODE, {"output": ""}, deadline)
                # It closes the bag at the first pause of the traffic: once the run's last
                # messages, still on their way, are in.
                self._spin_until(lambda: (bag / "metadata.yaml").is_file(), "see the bag closed", deadline)
                check_bag(bag, stats, self.namespace, self._by_name["recorder"].log, self._by_name["controller"].log)
        except BaseException as err:
            self._failed = str(err).splitlines()[0] if str(err) else type(err).__name__
            raise
        finally:
            if bar is not None:
                bar.close()
        self.runs += 1
        (out / "sim_stats.json").write_text(json.dumps(stats, indent=2) + "\n")
        return RunResult(
            out=out,
            bag=bag,
            sim_stats=stats,
            returncodes={},
            log_dir=self.log_dir,
            wall_time_s=time.monotonic() - started,
            duration=self.duration,
            domain_id=self.domain_id,
            commands=self.commands,
            applied=applied,
            namespace=self.namespace,
        )

    # ---- helpers ------------------------------------------------------------------------
    def _usable(self) -> None:
        if self._failed:
            raise RunError(f"this session failed ({self._failed}): close it and start another")

    def _alive(self, when: str) -> None:
        for p in self._procs:
            if p.popen.poll() is not None:
                raise RunError(p.exit_message(when))

    def _call(self, send: Any, what: str, deadline: float) -> Any:
        """Send a request once its service is up (`send()` returns its future, or None while
        it is not), spin until it is answered; the answer."""
        end = min(deadline, time.monotonic() + START_TIMEOUT_S)
        future = None
        while future is None:
            future = send()
            if future is None:
                self.monitor.spin()
                self._alive(f"before the runner could {what}")
                if time.monotonic() > end:
                    late = _past(deadline)
                    raise RunError(f"could not {what}: its service did not appear{late}; logs in {self.log_dir}")
        end = min(deadline, time.monotonic() + CALL_TIMEOUT_S)
        while not future.done():
            self.monitor.spin()
            self._alive(f"while the runner waited to {what}")
            if time.monotonic() > end:
                raise RunError(f"no answer when the runner tried to {what}{_past(deadline)}; logs in {self.log_dir}")
        return future.result()

    def _spin_until(self, done: Any, what: str, deadline: float) -> None:
        """Spin until `done()`; RunError after CALL_TIMEOUT_S or at the deadline."""
        end = min(deadline, time.monotonic() + CALL_TIMEOUT_S)
        while not done():
            self.monitor.spin()
            self._alive(f"while the runner waited to {what}")
            if time.monotonic() > end:
                raise RunError(f"the runner did not {what} in time{_past(deadline)}; logs in {self.log_dir}")

    def _set(self, node: str, params: Mapping[str, Any], deadline: float) -> None:
        """Set `params` on `node` all at once; RunError with the node's reason if refused."""
        name = qualified(self.namespace, node)
        answer = self._call(
            lambda: self.monitor.set_atomically(node, params), f"set the parameters of {name}", deadline
        )
        result = answer.result
        if not result.successful:
            raise RunError(f"{name} refused the run's parameters: {result.reason or 'no reason given'}")

    def _ended(self, run_index: int) -> bool:
        """True once the simulator has written the stats of run `run_index` (after its last
        state was acknowledged by every reader). RunError if it exited."""
        sim = self._by_name["sim"]
        if sim.popen.poll() is not None:
            raise RunError(sim.exit_message(f"during run {run_index} of the session"))
        now = self.monitor.sim_time
        if self.follow_clock and (now is None or now < self.duration - 1e-6):
            return False
        with contextlib.suppress(OSError, ValueError):
            return bool(json.loads(self.stats_path.read_text()).get("run") == run_index)
        return False

    def _stats(self) -> dict[str, Any]:
        try:
            return dict(json.loads(self.stats_path.read_text()))
        except (OSError, ValueError) as err:
            raise RunError(f"the simulator wrote no stats to {self.stats_path}: {err}") from err


def _past(deadline: float) -> str:
    """What an error adds when the run's deadline, not a wait's own bound, has passed."""
    return " within the run's timeout" if time.monotonic() > deadline else ""
