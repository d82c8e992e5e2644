"""`sim_node` (node `imcic_sim`): the plant behind ROS 2 topics.

Publishes, at every step k, /clock, /ft_sensor/wrench (F_e, frame base_link) and
/joint_states (joint1, joint2: position, velocity, the effort applied over the last period),
all stamped with sim time t_k = k·L; applies the torques of /effort_controller/commands.
The names are relative: under `-r __ns:=/arm2` the node publishes /arm2/joint_states, ...,
/arm2/clock and reads /arm2/effort_controller/commands.

- `mode: lockstep` (default): state k is published, then step k+1 is integrated only once a
  command has arrived after it (the one answering state k), so a run is deterministic and as
  fast as the loop allows. Until the first command ever arrives, the initial state is
  re-published every `command_timeout` (waiting for a controller, sim time does not move).
  After that, a command missing for `command_timeout` (wall clock) makes the sim step with
  zero torque and warn: the arm is never driven by a stale torque.
- `mode: realtime`: a wall-clock loop at `rate_hz` that holds the latest command (zero-order
  hold), counts the steps without a fresh command, and applies zero torque (and warns) once
  the latest command is older than `command_timeout`.
- `payload_mass` may change while running (the paper's "unknown payload"); the other
  parameters are read-only. `duration` > 0 ends the run at that sim time. Nothing is
  published until /joint_states and /ft_sensor/wrench have `wait_for_subscribers` subscribers.
At exit the node logs its counters (and, if it refused commands that were not its controller's,
who publishes on the command topic), and writes them as JSON to `stats_file` if one is set:
`fresh_share` is the share of the steps since the first command that had a command answering
the previous state (realtime: the rest were late and held the older command);
`command_latency_p50_us`/`_p99_us` the wall time from publishing a state to the next command
(the round trip through the controller); realtime also `period_p50_us`/`_p99_us`, and
`overruns`, the times the loop fell more than a period behind and restarted its schedule
(it does not publish a burst of states to catch up); both modes `command_losses`, the times
the commands stopped (a controller killed or stalled) and zero torque took over, and
`zero_torque_after_s`, the longest wall time from the last command to that zero-torque step.
Realtime also logs each minute's fresh share, late steps, overruns and latency
(`realtime minute N {...}`).
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import rclpy
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from imcic_ros.core.arm import Pair
from imcic_ros.core.parameters import CONTROLLER_NODE, SIM_NODE, SIM_PARAMS, defaults, merge, runtime_names, specs
from imcic_ros.core.sim_time import stamp_ns, to_stamp
from imcic_ros.errors import ImcicError
from imcic_ros.interface import (
    BASE_FRAME,
    CLOCK,
    COMMANDS,
    GROUND_TRUTH,
    JOINT_NAMES,
    JOINT_STATES,
    WRENCH,
)
from imcic_ros.nodes.dds import unacknowledged
from imcic_ros.nodes.executor import SPIN_TIMEOUT_S, make_executor, spin_for
from imcic_ros.nodes.intake import finite, read_message
from imcic_ros.nodes.log import FastLog, ThrottledWarnings
from imcic_ros.nodes.process import run_node, signals_noted, usage
from imcic_ros.nodes.qos import QOS
from imcic_ros.nodes.ros_parameters import declare, to_python
from imcic_ros.nodes.scheduling import cpu_latency_in_force, schedule_node
from imcic_ros.nodes.trace import StepTrace
from imcic_ros.wire import (
    ClockWriter,
    JointStateWriter,
    WireError,
    WrenchStampedWriter,
    read_labelled_float64_array,
)
from sim_node.commands import CommandGate
from sim_node.markers import MarkerPublisher
from sim_node.stats import DurationHistogram
from sim_node.world import world_from_parameters

__all__ = ["JOINT_NAMES", "SimNode", "main"]

WARN_PERIOD_S = 1.0  # throttle of repeated warnings, wall clock
#: N·m: the largest torque a controller can command (the top of its `effort_limit` range); a
#: command beyond it is no torque but a fault, and applied it made the world NaN for good (a
#: mutated command of -4e69 N·m with a valid label, found by test/faults/test_fuzz_processes.py).
MAX_COMMAND = float(specs(CONTROLLER_NODE)["effort_limit"].maximum or 0.0)
#: the node name rmw_dds_common gives an endpoint whose participant's graph message (its
#: nodes' names) has not arrived yet: it can come after the endpoint's first messages
UNKNOWN_NODE_NAME = "_NODE_NAME_UNKNOWN_"
REPORT_PERIOD_S = 60.0  # realtime: the loop's health is logged this often (wall clock)
FLUSH_TIMEOUT_S = 5.0  # longest wait for the readers' acknowledgements at the end of a run


class SimNode(Node):
    """The simulated arm and wall at `rate_hz`."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(SIM_NODE, **kwargs)
        self.log = FastLog(self.get_logger())  # rclpy's logger, without its ms-long caller lookup
        self._signals: list[int] = []  # SIGINT/SIGTERM noted while run() runs
        declare(self, SIM_PARAMS)
        given = {s.name: to_python(self.get_parameter(s.name).value) for s in SIM_PARAMS}
        self.values = merge(SIM_NODE, defaults(SIM_NODE), given)
        self.world = world_from_parameters(self.values)
        self.plant = self.world.plant
        self.period = self.world.period
        self.duration = float(self.values["duration"])
        self.command_timeout = float(self.values["command_timeout"])
        self._runtime = runtime_names(SIM_NODE)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        priority = int(self.values["thread_priority"])
        if priority and self.values["mode"] != "realtime":
            self.log.warning(
                f"thread_priority {priority} is for realtime mode: a lockstep run is paced by its controller, "
                "and a priority simulator would only take turns from a recorder; running under the normal scheduler"
            )
            priority = 0
        self.scheduling = schedule_node(self.log, priority, int(self.values["cpu_dma_latency"]))

        # Relative, the clock too: in a namespace the run's clock is NS/clock, and every node of
        # the run follows it with `-r /clock:=NS/clock` (interface.clock_remap).
        self.clock_pub = self.create_publisher(Clock, CLOCK, QOS)
        self.joint_pub = self.create_publisher(JointState, JOINT_STATES, QOS)
        self.wrench_pub = self.create_publisher(WrenchStamped, WRENCH, QOS)
        self.truth_pub = self.create_publisher(JointState, GROUND_TRUTH, QOS)
        # Raw: read by imcic_ros.nodes.wire, not built into an rclpy message (17 µs of the loop).
        self.command_sub = self.create_subscription(Float64MultiArray, COMMANDS, self._on_command, QOS, raw=True)
        # ~/reset: back to the initial state at t = 0 (the controller sees time go back and
        # starts its law again), done between two steps by the loop that steps.
        self._reset_pending = False
        self.create_service(Trigger, "~/reset", self._on_reset)
        # The arm for Foxglove/RViz, every MARKER_PERIOD_S of sim time.
        self.markers = MarkerPublisher(
            self, tuple(self.values["arm.link_lengths"]), float(self.values["wall.y"]), self.period
        )

        self.command: Pair | None = None  # latest valid command, N·m
        source = str(self.values["command_source"])
        # The commands applied are the controller's alone (interface.command_label): its full name.
        namespace = self.get_namespace().rstrip("/")
        self.gate = CommandGate(source if not source or source.startswith("/") else f"{namespace}/{source}")
        self._published_ns = -1  # stamp of the state last published, ns
        self.command_count = 0
        self.command_wall_time = 0.0
        self.run_index = 1  # the run under way: 1 at start-up, + 1 at each reset after a hold
        self.stats: dict[str, Any] = {
            **self._run_head(),
            "steps": 0,
            "fresh_steps": 0,
            "controlled_steps": 0,
            "late_steps": 0,
            "zero_torque_steps": 0,
            "rejected_commands": 0,
            "foreign_commands": 0,
            "stale_commands": 0,
            "commands": 0,
            "overruns": 0,
            "resets": 0,
            "command_losses": 0,
        }
        self._counters = {k: v for k, v in self.stats.items() if isinstance(v, int) and k != "run"}
        self._periods = DurationHistogram()
        self._latency = DurationHistogram()
        self._report_latency = DurationHistogram()  # realtime: since the last minute's report
        self._published_at = 0.0
        self._first_step_wall: float | None = None
        self._stats_written = False
        self._lost_command_wall = 0.0  # command_wall_time of the last command that was timed out
        self._warn = ThrottledWarnings(self.log, WARN_PERIOD_S)
        # /joint_states and /imcic/ground_truth (effort: the true F_e [x, y], N; INTERFACE.md).
        self._joint = JointStateWriter(JOINT_NAMES)
        self._wrench = WrenchStampedWriter(BASE_FRAME)
        self._clock_cdr = ClockWriter()
        self.trace = StepTrace(self.get_fully_qualified_name())  # bench_ros --budget

    def _run_head(self) -> dict[str, Any]:
        """What the stats of a run start with: the mode, the scheduling, the CPU wake-up latency
        the machine is held to (µs, 2,000,000,000: none; None: unreadable), the run's number."""
        return {
            "mode": self.values["mode"],
            "scheduling": self.scheduling,
            "cpu_dma_latency_us": cpu_latency_in_force(),
            "run": self.run_index,
        }

    # ---- ROS callbacks ------------------------------------------------------------------
    def _on_set_parameters(self, params: Sequence[Parameter]) -> SetParametersResult:
        changes = {p.name: to_python(p.value) for p in params if p.name in self._runtime}
        try:
            new = merge(SIM_NODE, self.values, changes)
        except ImcicError as err:
            return SetParametersResult(successful=False, reason=str(err))
        if "payload_mass" in changes:
            self.world.set_payload(new["payload_mass"])
            self.log.info(f"payload_mass = {new['payload_mass']:g} kg from t = {self.plant.t:.3f} s")
        self.values = new
        return SetParametersResult(successful=True)

    def _on_command(self, raw: bytes) -> None:
        arrived_ns = time.monotonic_ns() if self.trace.enabled else 0
        try:
            labels, data = read_message(
                raw,
                read_labelled_float64_array,
                Float64MultiArray,
                lambda m: (tuple(d.label for d in m.layout.dim), tuple(m.data)),
            )
        except WireError as err:
            self.stats["rejected_commands"] += 1
            self._warn("malformed command", f"dropped a malformed command: {err}")
            return
        if len(data) != 2 or not finite(data) or max(abs(data[0]), abs(data[1])) > MAX_COMMAND:
            self.stats["rejected_commands"] += 1
            self._warn(
                "command",
                f"dropped a command of {len(data)} values {list(data[:4])}: need 2 finite torques within "
                f"±{MAX_COMMAND:g} N·m",
            )
            return
        if not self._from_controller(labels):
            return
        self.command = (data[0], data[1])
        self.command_count += 1
        self.stats["commands"] += 1
        self.command_wall_time = time.perf_counter()
        latency = self.command_wall_time - self._published_at
        self._latency.add(latency)
        self._report_latency.add(latency)
        if self.trace.enabled:
            self.trace.mark("command_in", self.gate.applied_ns if self.gate.source else self._published_ns, arrived_ns)

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self._reset_pending = True
        response.success = True
        response.message = (
            f"{self.get_fully_qualified_name()} goes back to its initial state at t = 0 before it publishes "
            "the next state; the controller starts its law again when it sees time go back"
        )
        return response

    def _reset_if_asked(self) -> bool:
        """Do a reset that ~/reset asked for: the world at its initial state, t = 0 (sim time
        restarts with it), sensors and actuators emptied, no command in force."""
        if not self._reset_pending:
            return False
        self._reset_pending = False
        self.log.info(f"reset at t = {self.plant.t:.3f} s: back to the initial state, t = 0")
        self.world.reset()
        self.command = None
        self.gate.reset()
        self.stats["resets"] += 1
        return True

    def _from_controller(self, labels: tuple[str, ...]) -> bool:
        """Apply this command? (sim_node.commands); counts and reports the others."""
        verdict = self.gate.verdict(labels, self.values["mode"] == "lockstep", self._published_ns)
        if verdict == "stale":
            self.stats["stale_commands"] += 1  # an answer to an earlier state: the step is gone
        elif verdict == "foreign":
            self.stats["foreign_commands"] += 1
            if self._warn.due("foreign"):
                self._warn(
                    "foreign",
                    f"refused {self.stats['foreign_commands']} command(s) that are not {self.gate.source}'s "
                    f"(label {labels[0] if labels else 'none'!r}); {self._command_publishers()}",
                )
        return verdict == "apply"

    def _command_publishers(self) -> str:
        topic = self.command_sub.topic_name
        return describe_publishers(topic, self.get_publishers_info_by_topic(topic))

    # ---- the loop -----------------------------------------------------------------------
    def publish_state(self) -> None:
        """/ft_sensor/wrench, /joint_states, then /clock of the current step: the controller
        needs the first two to answer, so they go first (the clock only dates them); then
        /imcic/ground_truth, which only the recorder reads. Each is published as its CDR bytes
        (imcic_ros.nodes.wire): rclpy's conversion of a message object would cost more than
        the step itself."""
        self._published_at = time.perf_counter()
        m = self.world.measurement()
        sec, nanosec = to_stamp(m.t)
        self._published_ns = stamp_ns(sec, nanosec)
        if self.trace.enabled:
            self.trace.mark("state_out_begin", self._published_ns)
        self.wrench_pub.publish(self._wrench.write(sec, nanosec, (m.f_ext[0], m.f_ext[1], 0.0)))
        self.joint_pub.publish(self._joint.write(sec, nanosec, m.q, m.dq, m.tau))
        if self.trace.enabled:
            self.trace.mark("state_out", self._published_ns)
        self.clock_pub.publish(self._clock_cdr.write(sec, nanosec))
        truth = self.world.truth()
        self.truth_pub.publish(self._joint.write(sec, nanosec, truth.q, truth.dq, truth.f_ext))
        if self.markers.due(self.plant.steps):
            self.markers.at_step(self.plant.steps, sec, nanosec, truth.q, truth.f_ext)

    def _note_command_loss(self, now: float) -> None:
        """The first zero-torque step after the commands stopped (a controller killed, stalled,
        or late): `command_losses` counts them, `zero_torque_after_s` is the longest wall time
        from the last command to that step (bound: command_timeout + one period, README's
        reliability table)."""
        if self.command_wall_time <= self._lost_command_wall:
            return  # the same loss, a later step of it
        self._lost_command_wall = self.command_wall_time
        self.stats["command_losses"] += 1
        gap = now - self.command_wall_time
        self.stats["zero_torque_after_s"] = max(gap, self.stats.get("zero_torque_after_s", 0.0))

    def _finished(self) -> bool:
        return self.duration > 0.0 and self.plant.t >= self.duration - 0.5 * self.period

    def _step(self, tau: Pair | None, fresh: bool) -> None:
        if self._first_step_wall is None:
            self._first_step_wall = time.perf_counter()
        if tau is None:
            self.stats["zero_torque_steps"] += 1
            tau = (0.0, 0.0)
        self.stats["fresh_steps"] += int(fresh)
        self.stats["steps"] += 1
        if self.command_count > 0:
            # From the first command on: a step without a fresh one is a late command.
            self.stats["controlled_steps"] += 1
            self.stats["late_steps"] += int(not fresh)
        self.world.step(tau)

    def _ok(self) -> bool:
        """Go on: no SIGINT or SIGTERM has come and the context is up."""
        return not self._signals and rclpy.ok(context=self.context)

    def run(self, executor: Executor | None = None) -> None:
        """Run until `duration`, SIGINT/SIGTERM or shutdown; with `hold_at_end`, hold after
        each run until ~/reset starts the next one. The signals are only noted (run_node's
        own_signals): every loop here stops at its next check, with the context still up, so
        that the stats are logged and written and no publish meets a shut-down context.

        `executor`: one that already holds other nodes of this process (a composition, e.g.
        bench/bench_composed.py), which this loop then spins too; it is left running. Without
        one the simulator makes its own and shuts it down at the end."""
        own = executor is None
        if executor is None:
            executor = make_executor(self.context)
        executor.add_node(self)
        try:
            with signals_noted() as self._signals:
                self._run_all(executor)
        finally:
            executor.remove_node(self)
            if own:
                executor.shutdown()

    def _run_all(self, executor: Executor) -> None:
        while self._wait_for_subscribers(executor):
            if self.values["mode"] == "lockstep":
                self._run_lockstep(executor)
            else:
                self._run_realtime(executor)
            if not self._finished():
                return  # stopped
            self._flush()
            self.write_stats()
            if not self.values["hold_at_end"] or not self._hold(executor):
                return

    def _wait_for_subscribers(self, executor: Executor) -> bool:
        """Spin until /joint_states and /ft_sensor/wrench each have `wait_for_subscribers`
        readers matched; False if shut down first. Both topics: discovery matches each endpoint
        on its own, and a controller whose wrench subscription is not matched yet would miss
        the first states."""
        wanted = int(self.values["wait_for_subscribers"])
        sensors = (self.joint_pub, self.wrench_pub)
        while self._ok() and min(p.get_subscription_count() for p in sensors) < wanted:
            topics = " and ".join(p.topic_name for p in sensors)
            self._warn("subscribers", f"waiting for {wanted} subscriber(s) of {topics}")
            executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)
        return self._ok()

    def _hold(self, executor: Executor) -> bool:
        """After a run: publish nothing, answer services and parameters, until ~/reset (True:
        the world is back at t = 0 and the next run's counters start) or shutdown (False).

        The clock goes back to 0 at the reset, before the next run waits for its subscribers:
        every node's time (the recorder's log times, the controller's parameter events) is
        then the new run's from its first moment."""
        self.log.info(
            f"run {self.run_index} ended at t = {self.plant.t:.3f} s: holding until {self.get_name()}/reset"
        )
        while not self._reset_pending and self._ok():
            executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)
        if not self._reset_if_asked():
            return False
        self.run_index += 1
        self.stats = {**self._run_head(), **dict.fromkeys(self._counters, 0)}
        self._periods, self._latency = DurationHistogram(), DurationHistogram()
        self._first_step_wall = None
        self._stats_written = False
        self.command_count = 0
        self.clock_pub.publish(self._clock_cdr.write(*to_stamp(self.plant.t)))
        return True

    def _flush(self) -> None:
        """At the end of a run, wait until every reader has the last states, or FLUSH_TIMEOUT_S
        in all (ros_adapter.unacknowledged)."""
        publishers = [self.wrench_pub, self.joint_pub, self.clock_pub, self.truth_pub, self.markers.publisher]
        for pub in unacknowledged(publishers, FLUSH_TIMEOUT_S, self._ok):
            self._warn(f"flush {pub.topic_name}", f"{pub.topic_name}: not every reader acknowledged the last states")

    def _run_lockstep(self, executor: Executor) -> None:
        waiting_for_controller = True
        while self._ok():
            self.publish_state()
            if self._finished():
                return
            seen = self.command_count
            deadline = time.perf_counter() + self.command_timeout
            # A constant timeout keeps rclpy's executor working through every ready entity
            # (a new timeout each call restarts it at the first one, and the parameter
            # services would starve behind the command subscription). The context is asked
            # at every 8th turn only (~5 µs a call, several turns a step); a signal at each.
            turns = 0
            while (
                self.command_count == seen
                and not self._reset_pending
                and not self._signals
                and (turns % 8 or rclpy.ok(context=self.context))
                and time.perf_counter() < deadline
            ):
                executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)
                turns += 1
            if self.command_count == seen and not self._ok():
                # Stopped while waiting: no step without the command. (Composed, one signal
                # stops the controller as well, and its answer will not come: a zero-torque
                # step here would put a last state that no law made into the bag.)
                return
            if self._reset_if_asked():
                waiting_for_controller = True  # state 0 again, and again until answered
                continue
            if self.command_count != seen:
                waiting_for_controller = False
                self._step(self.command, True)
            elif waiting_for_controller:
                self._warn("waiting", f"lockstep: waiting for a controller on {self.command_sub.topic_name}")
            else:
                # Zero torque first, then say so: no log call, however quick (FastLog: rclpy's
                # own logger took 0.1-0.2 s for a first call here), comes before the safe torque.
                self._note_command_loss(time.perf_counter())
                self._step(None, False)
                self._warn("timeout", f"lockstep: no command for {self.command_timeout:g} s: stepping with zero torque")

    def _run_realtime(self, executor: Executor) -> None:
        # Callbacks in a thread of their own; this loop only keeps time, steps and publishes.
        stop = threading.Event()
        spinner = threading.Thread(target=self._spin, args=(executor, stop), daemon=True)
        spinner.start()
        try:
            self._realtime_loop()
        finally:
            stop.set()  # the node is destroyed after this: the spinner must be gone first
            spinner.join(timeout=2.0)

    def _report(self, index: int, since: dict[str, int]) -> None:
        """Realtime: one log line a minute, `realtime minute N {json}`, with the fresh-command
        share, the late and zero-torque steps, the overruns and the state-to-command latency
        (p50/p99, µs) of that minute alone, so that a long run shows drift (bench/bench_soak.py)."""
        s, hist = self.stats, self._report_latency
        self._report_latency = DurationHistogram()
        d = {k: s[k] - since.get(k, 0) for k in ("controlled_steps", "late_steps", "overruns", "zero_torque_steps")}
        since.update({k: s[k] for k in d})
        n = d["controlled_steps"]
        d["fresh_share"] = (n - d["late_steps"]) / n if n else None
        if hist.count:
            d["latency_p50_us"], d["latency_p99_us"] = hist.percentile(50), hist.percentile(99)
        self.log.info(f"realtime minute {index} " + json.dumps(d))

    def _realtime_loop(self) -> None:
        seen = self.command_count
        next_tick = time.perf_counter()
        last_tick = None
        report_at, minute = next_tick + REPORT_PERIOD_S, 0
        since: dict[str, int] = {}
        while self._ok():
            if next_tick >= report_at:
                minute += 1
                self._report(minute, since)
                report_at += REPORT_PERIOD_S
            self._reset_if_asked()
            self.publish_state()
            if self._finished():
                return
            next_tick += self.period
            remaining = next_tick - time.perf_counter()
            if remaining > 0.0:
                time.sleep(remaining)
            elif remaining < -self.period:
                # More than a period behind: start the schedule again from now rather than
                # publish a burst of states faster than rate_hz, which no controller can follow.
                self.stats["overruns"] += 1
                next_tick = time.perf_counter()
            now = time.perf_counter()
            if last_tick is not None:
                self._periods.add(now - last_tick)
            last_tick = now
            count = self.command_count
            fresh, seen = count != seen, count
            command = self.command
            stale = command is None or now - self.command_wall_time > self.command_timeout
            lost = stale and command is not None
            if lost:
                self._note_command_loss(now)
            self._step(None if stale else command, fresh)
            if lost:  # after the step, as in lockstep
                self._warn("timeout", f"realtime: no command for {self.command_timeout:g} s: applying zero torque")

    def _spin(self, executor: Executor, stop: threading.Event) -> None:
        try:
            while not stop.is_set() and self._ok():
                spin_for(executor)
        except Exception:
            return

    def destroy_node(self) -> None:
        self.markers.destroy()
        super().destroy_node()

    def close(self) -> None:
        """Log the counters of the run under way (and write them to `stats_file`), unless the
        run's end has already done it."""
        if not self._stats_written:
            self.write_stats()
        self.trace.save()

    def write_stats(self) -> None:
        """Log the counters of the current run and write them to `stats_file` (atomically: a
        reader sees the previous run's file or this one, never half of one)."""
        s = self.stats
        n = s["controlled_steps"]
        s["fresh_share"] = (n - s["late_steps"]) / n if n else None
        s["sim_time_s"] = self.plant.t
        for name, hist in (("command_latency", self._latency), ("period", self._periods)):
            if hist.count:
                s[f"{name}_p50_us"], s[f"{name}_p99_us"] = hist.percentile(50), hist.percentile(99)
        s["final_q"], s["final_dq"] = self.plant.q.tolist(), self.plant.dq.tolist()
        if self._first_step_wall is not None and s["steps"]:
            s["wall_s"] = time.perf_counter() - self._first_step_wall
            s["steps_per_s"] = s["steps"] / s["wall_s"]
        if s["foreign_commands"]:  # said again at the end, when the graph knows every node by name
            self.log.warning(
                f"refused {s['foreign_commands']} command(s) in all that are not {self.gate.source}'s; "
                f"{self._command_publishers()}"
            )
        self.log.info("stats " + json.dumps(s))
        self._stats_written = True
        path = str(self.values.get("stats_file", ""))
        if path:
            tmp = Path(f"{path}.tmp")
            tmp.write_text(json.dumps(s, indent=2) + "\n")
            tmp.replace(path)


def describe_publishers(topic: str, infos: Sequence[Any]) -> str:
    """Who publishes on `topic`, by node, for the warnings about foreign commands. A
    publisher's node is known only once its participant's graph message has arrived, which
    can be after its first messages: such a one is said to be not discovered yet."""
    names = sorted(
        "a node not discovered yet" if i.node_name == UNKNOWN_NODE_NAME
        else f"{i.node_namespace.rstrip('/')}/{i.node_name}"
        for i in infos
    )
    return f"publishers on {topic}: {', '.join(names) or 'none left'}"


def main(args: Sequence[str] | None = None) -> int:
    """`ros2 run imcic_ros sim_node [--ros-args ...]`."""
    return run_node(SimNode, args, usage(__doc__ or "", SIM_NODE, SIM_PARAMS), own_signals=True)


if __name__ == "__main__":
    raise SystemExit(main())
