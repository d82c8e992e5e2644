"""`sim_node` (node `imcic_sim`): the plant behind ROS 2 topics.

Publishes, at every step k, /clock, /ft_sensor/wrench (F_e, frame base_link) and
/joint_states (joint1, joint2: position, velocity, the effort applied over the last period),
all stamped with sim time t_k = k·L; applies the torques of /effort_controller/commands.
The names are relative: under `-r __ns:=/arm2` the node publishes /arm2/joint_states, ...,
/arm2/clock and reads /arm2/effort_controller/commands; `-r ft_sensor/wrench:=NAME` moves
the wrench alone.

As a stand-in for an arm's driver (profile config/driver.yaml): `clock: wall` (realtime
only) stamps every message with the system time and publishes no /clock; `joints` names the
joints, `sensors.joint_order: reversed` lists the elbow first; `sensors.effort: measured`
adds `noise.effort` to the effort; `sensors.force_bias`, `sensors.wrench_frame: tool` and
`sensors.wrench_stamp_offset` make the wrench an F/T sensor's at the tip on its own clock.
/diagnostics carries the status "imcic_sim: simulation" once a second of wall time: its
counters, OK, WARN (late or zero-torque steps in the last second) or ERROR (no command for
`command_timeout`).

On a URDF arm (`robot_description` or `robot_description_file`, imcic_ros/sim/urdf/world.py):
/joint_states names the URDF's chain joints, /ft_sensor/wrench is the six-axis F/T sensor's
force and torque in `tool_frame`, a command holds one torque per joint, the wall is the plane
`wall.point`, `wall.normal`, the start `initial_positions`; the markers draw the chain from
its forward kinematics, the wall plane and the force at the tool. A URDF that cannot be
ends the node at start, before any publisher, with the reason (exit code 2).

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
A step whose integration leaves the finite numbers (a torque far beyond what the arm's joints
take) is refused with the state kept: an ERROR naming the torque, the stats written, exit code 2;
no state holding a NaN is ever published.
Realtime also logs each minute's fresh share, late steps, overruns and latency
(`realtime minute N {...}`).
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from typing import Any

import rclpy
from rcl_interfaces.msg import SetParametersResult
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from imcic_ros.core.arm import Pair
from imcic_ros.core.parameters import SIM_NODE, SIM_PARAMS, defaults, merge, runtime_names, specs
from imcic_ros.core.parameters.driver import check_driver_values
from imcic_ros.core.robot.arm_setup import merge_arm, urdf_source
from imcic_ros.core.sim_time import stamp_ns
from imcic_ros.errors import ImcicError, SimulationError
from imcic_ros.interface import COMMANDS, JOINT_NAMES
from imcic_ros.nodes.executor import make_executor
from imcic_ros.nodes.intake import read_message
from imcic_ros.nodes.log import FastLog, ThrottledWarnings
from imcic_ros.nodes.process import run_node, signals_noted, usage
from imcic_ros.nodes.qos import QOS
from imcic_ros.nodes.ros_parameters import declare, to_python
from imcic_ros.nodes.scheduling import cpu_latency_in_force, schedule_node
from imcic_ros.nodes.trace import StepTrace
from imcic_ros.sim.urdf.world import arm_world_from_parameters
from imcic_ros.sim.world import world_from_parameters
from imcic_ros.wire import WireError, read_labelled_float64_array
from sim_node.command_gate import MAX_COMMAND, CommandGate, describe_publishers, valid_torques
from sim_node.health import SimHealth
from sim_node.markers import ArmMarkers, MarkerPublisher, UrdfMarkers
from sim_node.pacing import run_all
from sim_node.publishing import StatePublisher
from sim_node.stats import RunStats

__all__ = ["JOINT_NAMES", "SimNode", "main"]

WARN_PERIOD_S = 1.0  # throttle of repeated warnings, wall clock


class SimNode(Node):
    """The simulated arm and wall at `rate_hz`: the ROS wiring (parameters, topics, ~/reset)
    around the world; the runs and the loops that step it are sim_node.pacing's."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(SIM_NODE, **kwargs)
        self.log = FastLog(self.get_logger())  # rclpy's logger, without its ms-long caller lookup
        self.signals: list[int] = []  # SIGINT/SIGTERM noted while run() runs
        declare(self, SIM_PARAMS)
        given = {s.name: to_python(self.get_parameter(s.name).value) for s in SIM_PARAMS}
        #: A URDF arm (robot_description or robot_description_file) or the paper's planar arm.
        self.urdf = urdf_source(given) is not None
        fold = merge_arm if self.urdf else lambda table, base, changes, _: merge(SIM_NODE, base, changes)
        self.values = fold(specs(SIM_NODE), defaults(SIM_NODE), given, SIM_NODE)
        check_driver_values(self.values)
        arm_world = arm_world_from_parameters(given) if self.urdf else None
        self.world: Any = arm_world if arm_world is not None else world_from_parameters(self.values)
        self.plant: Any = self.world.plant  # sim.plant.Plant, or sim.urdf's UrdfPlant
        self.period = self.world.period
        self.duration = float(self.values["duration"])
        self.command_timeout = float(self.values["command_timeout"])
        self._runtime = runtime_names(SIM_NODE)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        priority = int(self.values["thread_priority"])
        if self.values["mode"] != "realtime":
            if priority > 0:
                self.log.warning(
                    f"thread_priority {priority} is for realtime mode: a lockstep run is paced by its controller, "
                    "and a priority simulator would only take turns from a recorder; running under the normal scheduler"
                )
            priority = 0
        self.scheduling = schedule_node(self.log, priority, int(self.values["cpu_dma_latency"]))

        self.trace = StepTrace(self.get_fully_qualified_name())  # bench_ros --budget
        self.out = StatePublisher(self, self.values, self.trace, arm_world)
        # Raw: read by imcic_ros.wire, not built into an rclpy message (17 µs of the loop).
        self.command_sub = self.create_subscription(Float64MultiArray, COMMANDS, self._on_command, QOS, raw=True)
        # ~/reset: back to the initial state at t = 0 (the controller sees time go back and
        # starts its law again), done between two steps by the loop that steps (sim_node.reset).
        self.reset_pending = False
        self.create_service(Trigger, "~/reset", self._on_reset)
        # The arm for Foxglove/RViz, every MARKER_PERIOD_S of sim time.
        drawn = (UrdfMarkers(arm_world.plant.arm, arm_world.plant.wall) if arm_world is not None
                 else ArmMarkers(tuple(self.values["arm.link_lengths"]), float(self.values["wall.y"])))
        self.markers = MarkerPublisher(self, drawn, self.period)

        self.command: Pair | None = None  # latest valid command, N·m
        source = str(self.values["command_source"])
        # The commands applied are the controller's alone (interface.command_label): its full name.
        namespace = self.get_namespace().rstrip("/")
        self.gate = CommandGate(source if not source or source.startswith("/") else f"{namespace}/{source}")
        self._published_ns = -1  # stamp of the state last published, ns
        self.command_count = 0
        self.command_wall_time = 0.0
        self.run_index = 1  # the run under way: 1 at start-up, + 1 at each reset after a hold
        self.stats = RunStats(self.run_head())
        self.holding = False  # between two runs (hold_at_end): no command is due
        self._published_at = 0.0
        self.warn = ThrottledWarnings(self.log, WARN_PERIOD_S)
        self.health = SimHealth(self)

    def run_head(self) -> dict[str, Any]:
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
            if self.urdf:  # a URDF arm's arrays take its number of values (sensors.force_bias: 2, 3, 6)
                new = merge_arm(specs(SIM_NODE), self.values, changes, SIM_NODE)
            else:
                new = merge(SIM_NODE, self.values, changes)
            if changes:
                self.world.set_runtime(new)  # checks all before it changes anything
        except ImcicError as err:
            return SetParametersResult(successful=False, reason=str(err))
        if changes:
            self.out.set_wrench_stamp_offset(new["sensors.wrench_stamp_offset"])
        for name in sorted(changes):
            value = new[name]
            shown = f"{value:g}" if isinstance(value, float) else str(value)
            self.log.info(f"{name} = {shown} {specs(SIM_NODE)[name].unit} from t = {self.plant.t:.3f} s")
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
            self.stats.counts["rejected_commands"] += 1
            self.warn("malformed command", f"dropped a malformed command: {err}")
            return
        joints = len(self.world.zero) if self.urdf else 2
        if not valid_torques(data, joints):
            self.stats.counts["rejected_commands"] += 1
            self.warn(
                "command",
                f"dropped a command of {len(data)} values {list(data[:4])}: need {joints} finite torques within "
                f"±{MAX_COMMAND:g} N·m",
            )
            return
        if not self._from_controller(labels):
            return
        self.command = tuple(data)
        self.command_count += 1
        self.command_wall_time = time.perf_counter()
        self.stats.command(self.command_wall_time - self._published_at)
        if self.trace.enabled:
            self.trace.mark("command_in", self.gate.applied_ns if self.gate.source else self._published_ns, arrived_ns)

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self.reset_pending = True
        response.success = True
        response.message = (
            f"{self.get_fully_qualified_name()} goes back to its initial state at t = 0 before it publishes "
            "the next state; the controller starts its law again when it sees time go back"
        )
        return response

    def _from_controller(self, labels: tuple[str, ...]) -> bool:
        """Apply this command? (sim_node.command_gate); counts and reports the others."""
        verdict = self.gate.verdict(labels, self.values["mode"] == "lockstep", self._published_ns)
        counts = self.stats.counts
        if verdict == "stale":
            counts["stale_commands"] += 1  # an answer to an earlier state: the step is gone
        elif verdict == "foreign":
            counts["foreign_commands"] += 1
            if self.warn.due("foreign"):
                self.warn(
                    "foreign",
                    f"refused {counts['foreign_commands']} command(s) that are not {self.gate.source}'s "
                    f"(label {labels[0] if labels else 'none'!r}); {self._command_publishers()}",
                )
        return verdict == "apply"

    def _command_publishers(self) -> str:
        topic = self.command_sub.topic_name
        return describe_publishers(topic, self.get_publishers_info_by_topic(topic))

    # ---- what the loops do --------------------------------------------------------------
    def publish_state(self) -> None:
        """The current step's messages (sim_node.publishing), then the markers when due."""
        self._published_at = time.perf_counter()
        m, truth = self.world.observe()
        sec, nanosec = self.out.publish(m, truth)
        self._published_ns = stamp_ns(sec, nanosec)
        if self.markers.due(self.plant.steps):
            self.markers.at_step(self.plant.steps, sec, nanosec, truth.q, truth.f_ext)

    def publish_clock(self) -> None:
        """/clock alone, at the world's time (after a reset: 0); none on the wall clock."""
        self.out.publish_clock(self.plant.t)

    def finished(self, after: int = 0) -> bool:
        """The run has reached its `duration` (never, for 0), or will have `after` steps on."""
        return self.duration > 0.0 and self.plant.t + after * self.period >= self.duration - 0.5 * self.period

    def step(self, tau: Pair | None, fresh: bool) -> None:
        """Integrate one period with `tau` (None: zero torque), a `fresh` command or not. An
        integration that diverges (SimulationError: the state kept, never NaN) ends the node
        with an ERROR."""
        self.stats.step(tau is None, fresh, self.command_count > 0)
        if self.trace.enabled:
            self.trace.mark("step_begin", self._published_ns)
        try:
            self.world.step((self.world.zero if self.urdf else (0.0, 0.0)) if tau is None else tau)
        except SimulationError as err:
            self.log.error(f"{err}; the simulation ends")
            raise
        if self.trace.enabled:
            self.trace.mark("step_end", self._published_ns)

    def ok(self) -> bool:
        """Go on: no SIGINT or SIGTERM has come and the context is up."""
        return not self.signals and rclpy.ok(context=self.context)

    # ---- the run ------------------------------------------------------------------------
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
            with signals_noted() as self.signals:
                run_all(self, executor)
        finally:
            executor.remove_node(self)
            if own:
                executor.shutdown()

    def destroy_node(self) -> None:
        self.health.destroy()
        self.markers.destroy()
        super().destroy_node()

    def close(self) -> None:
        """Log the counters of the run under way (and write them to `stats_file`), unless the
        run's end has already done it."""
        if not self.stats.written:
            self.write_stats()
        self.trace.save()

    def write_stats(self) -> None:
        """Log the counters of the current run and write them to `stats_file`."""
        s = self.stats.summary(self.plant.t, self.plant.q.tolist(), self.plant.dq.tolist())
        if s["foreign_commands"]:  # said again at the end, when the graph knows every node by name
            self.log.warning(
                f"refused {s['foreign_commands']} command(s) in all that are not {self.gate.source}'s; "
                f"{self._command_publishers()}"
            )
        self.log.info("stats " + json.dumps(s))
        self.stats.written = True
        path = str(self.values.get("stats_file", ""))
        if path:
            RunStats.write(path, s)


def main(args: Sequence[str] | None = None) -> int:
    """`ros2 run imcic_ros sim_node [--ros-args ...]`."""
    return run_node(SimNode, args, usage(__doc__ or "", SIM_NODE, SIM_PARAMS), own_signals=True)


if __name__ == "__main__":
    raise SystemExit(main())
