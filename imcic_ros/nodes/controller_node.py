"""`controller_node` (node `imcic_controller`): the controller core behind ROS 2 topics.

read → update → write: a /joint_states message and the /ft_sensor/wrench of the same stamp
make one measurement; the core (`controller.ImpedanceController`, the very object the
in-process runner uses) turns it into τ, published on /effort_controller/commands
(Float64MultiArray [τ1, τ2], N·m), with the reference in use on /imcic/reference
(trajectory_msgs/JointTrajectory, joints "x" and "y", one point with x_d, ẋ_d, ẍ_d) and the
live σ of eq. (46) on /imcic/impedance_error (Vector3Stamped, N; z = 0). Everything is
stamped with the measurement's sim time; the node runs on sim time (/clock).
The topic names are relative: under `-r __ns:=/arm2` the node reads /arm2/joint_states and
writes /arm2/effort_controller/commands (with `-r /clock:=/arm2/clock` for its clock).

Bad input never reaches the law: a state with NaN or inf, the wrong number of values or
without joint1 and joint2, a wrench with non-finite values, is dropped with a throttled
warning and counted; a measurement older than `state_timeout` (sim time, against /clock)
gets no command. A repeated state (same stamp, e.g. the simulator re-sending its first
state while it waits for a controller) is answered with the command already computed for it.
With `wait_for_subscribers` N > 0 the node subscribes to the states only once its three
publishers have N readers matched in all, so that a simulator that waits for its own
subscribers starts when no reader of the answers can miss the first ones.
Parameter changes go through the core's atomic check: a rejected set leaves every parameter as
it was and the reason, naming the parameter and its allowed range, goes back to the caller
(what `ros2 param set` prints).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from typing import Any

import rclpy
from geometry_msgs.msg import Vector3Stamped, WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

from imcic_ros.core.arm import Pair
from imcic_ros.core.controller import ImpedanceController
from imcic_ros.core.parameters import CONTROLLER_NODE, CONTROLLER_PARAMS, specs
from imcic_ros.core.sim_time import from_stamp, stamp_ns
from imcic_ros.errors import ImcicError
from imcic_ros.interface import (
    BASE_FRAME,
    COMMANDS,
    IMPEDANCE_ERROR,
    JOINT_NAMES,
    JOINT_STATES,
    REFERENCE,
    WRENCH,
    command_label,
)
from imcic_ros.nodes.dds import unacknowledged
from imcic_ros.nodes.intake import finite, read_message
from imcic_ros.nodes.log import FastLog, ThrottledWarnings
from imcic_ros.nodes.pairing import MeasurementPairing
from imcic_ros.nodes.process import run_node, usage
from imcic_ros.nodes.qos import LATEST_QOS, QOS
from imcic_ros.nodes.ros_parameters import declare, to_python
from imcic_ros.nodes.scheduling import schedule_node
from imcic_ros.nodes.sim_clock import SimClock, sim_time_overrides
from imcic_ros.nodes.trace import StepTrace
from imcic_ros.wire import (
    JointStateSample,
    ReferenceWriter,
    Vector3StampedWriter,
    WireError,
    WrenchSample,
    read_joint_state,
    read_wrench_stamped,
    write_labelled_float64_array,
)

__all__ = ["ControllerNode", "main"]

WARN_PERIOD_S = 1.0  # throttle of repeated warnings, wall clock
SUBSCRIBE_CHECK_S = 0.01  # how often a controller waiting for its readers looks again, wall clock
SILENCE_CHECK_S = 0.02  # how often the controller looks whether states still come, wall clock
FLUSH_TIMEOUT_S = 2.0  # longest wait at exit for the readers' acknowledgements of the last answers


class ControllerNode(Node):
    """The impedance laws at every measurement."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(CONTROLLER_NODE, **kwargs)
        self.log = FastLog(self.get_logger())  # rclpy's logger, without its ms-long caller lookup
        declare(self, CONTROLLER_PARAMS)
        names = specs(CONTROLLER_NODE)
        given = {name: to_python(self.get_parameter(name).value) for name in names}
        self.core = ImpedanceController(given)
        self.scheduling = schedule_node(self.log, int(given["thread_priority"]), int(given["cpu_dma_latency"]))
        self.add_on_set_parameters_callback(self._on_set_parameters)
        qos = QOS
        self.cmd_pub = self.create_publisher(Float64MultiArray, COMMANDS, qos)
        self.ref_pub = self.create_publisher(JointTrajectory, REFERENCE, qos)
        self.sigma_pub = self.create_publisher(Vector3Stamped, IMPEDANCE_ERROR, qos)
        steady = RosClock(clock_type=ClockType.STEADY_TIME)
        # The sensor subscriptions wait for `wait_for_subscribers` readers of the answers: the
        # simulator takes no step before it has matched them, and a reader that this node's
        # writers matched a moment after the first step (DDS matches each writer-reader pair on
        # its own, from each side) would lose the first answers: a recorder's bag would lack them.
        self._state_sub: Any = None
        self._wrench_sub: Any = None
        self._readers_wanted = int(given["wait_for_subscribers"])
        self._subscribe_timer = None
        if self._readers_notified():
            self._subscribe()
        else:
            self._subscribe_timer = self.create_timer(SUBSCRIBE_CHECK_S, self._subscribe_when_read, clock=steady)
        self._pairs = MeasurementPairing()
        self._last_key: tuple[int, int] | None = None
        # The answers are published as CDR bytes (imcic_ros.wire): rclpy's conversion of the
        # message objects costs more than the law. Each command says whose it is and which state
        # it answers (interface.command_label): the simulator applies no other.
        self._cmd = b""  # the last command sent
        self._source = self.get_fully_qualified_name()
        self._next_intruder_check = 0.0
        # A simulator that stops, dies or stalls sends no state and no clock: watched on the
        # wall clock (sim time stands still with it), said once, and once again when states return.
        self._last_state_wall: float | None = None
        self._silent = False
        self.create_timer(SILENCE_CHECK_S, self._watch_states, clock=steady)
        # Sim time for the staleness check, read from /clock when a state comes (not one
        # executor callback per /clock, as rclpy's TimeSource would have it).
        self.sim_clock = SimClock(self)
        self._ref = ReferenceWriter(("x", "y"), BASE_FRAME)
        self._sigma = Vector3StampedWriter(BASE_FRAME)
        # Every state and wrench received is counted once: taken (states, wrenches) or dropped.
        self.counters = {
            "states": 0,
            "wrenches": 0,
            "steps": 0,
            "dropped_states": 0,
            "dropped_wrenches": 0,
            "stale": 0,
            "repeated": 0,
            "restarts": 0,
            "resyncs": 0,
        }
        self._warn = ThrottledWarnings(self.log, WARN_PERIOD_S)
        self.trace = StepTrace(self.get_fully_qualified_name())  # bench_ros --budget

    # ---- parameters -----------------------------------------------------------------------
    def _on_set_parameters(self, params: Sequence[Parameter]) -> SetParametersResult:
        self.sim_clock.sync()  # the node's clock to the newest /clock: it stamps /parameter_events
        names = specs(CONTROLLER_NODE)
        changes = {p.name: to_python(p.value) for p in params if p.name in names}
        if not changes:
            return SetParametersResult(successful=True)
        try:
            settings = self.core.check_parameters(changes)
        except ImcicError as err:
            return SetParametersResult(successful=False, reason=str(err))
        previous = self.core.settings.law_name
        self.core.apply(settings)
        if settings.law_name != previous:
            self.log.info(f"law {previous} -> {settings.law_name} (bumpless, from the next measurement)")
        return SetParametersResult(successful=True)

    # ---- input ----------------------------------------------------------------------------
    def _readers_notified(self) -> bool:
        """True once the answers' publishers have `wait_for_subscribers` readers matched in all."""
        pubs = (self.cmd_pub, self.ref_pub, self.sigma_pub)
        return sum(p.get_subscription_count() for p in pubs) >= self._readers_wanted

    def _subscribe(self) -> None:
        """Subscribe to the states and wrenches. Raw: the bytes are read by
        imcic_ros.wire, not turned into rclpy message objects (which costs more than the
        law, see there)."""
        self._state_sub = self.create_subscription(JointState, JOINT_STATES, self._on_joint_state, LATEST_QOS, raw=True)
        self._wrench_sub = self.create_subscription(WrenchStamped, WRENCH, self._on_wrench, LATEST_QOS, raw=True)

    def _subscribe_when_read(self) -> None:
        if self._subscribe_timer is None:
            return  # a tick the executor had queued before the timer went (EventsExecutor)
        if not self._readers_notified():
            self._warn(
                "readers",
                f"waiting for {self._readers_wanted} reader(s) of {self.cmd_pub.topic_name}, "
                f"{self.ref_pub.topic_name} and {self.sigma_pub.topic_name} in all (wait_for_subscribers) "
                "before taking states",
            )
            return
        self.destroy_timer(self._subscribe_timer)
        self._subscribe_timer = None
        self._subscribe()

    def _drop(self, counter: str, key: str, text: str) -> None:
        """Count a dropped input and say why (throttled per kind)."""
        self.counters[counter] += 1
        self._warn(key, text)

    def _check_for_intruders(self) -> None:
        """Once a second (wall clock): a second publisher of the states or the wrench is a fault."""
        now = time.monotonic()
        if now < self._next_intruder_check:
            return
        self._next_intruder_check = now + WARN_PERIOD_S
        for sub in (self._state_sub, self._wrench_sub):
            if sub.get_publisher_count() > 1:
                infos = self.get_publishers_info_by_topic(sub.topic_name)
                names = sorted(f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in infos)
                self._warn(
                    f"intruder {sub.topic_name}",
                    f"{len(names)} publishers on {sub.topic_name} ({', '.join(names)}): one simulator is expected; "
                    "the others' messages are taken as the arm's",
                )

    def _watch_states(self) -> None:
        self.sim_clock.sync()  # the node's clock follows /clock (within this period)
        last = self._last_state_wall
        if last is None or self._silent:
            return
        silence = time.monotonic() - last
        if silence > max(self.core.settings.state_timeout, SILENCE_CHECK_S):
            self._silent = True
            self.log.warning(
                f"no state from the simulator for {silence:.3f} s (state_timeout "
                f"{self.core.settings.state_timeout:g} s): it ended its run (holding until a reset), "
                "stopped, died or stalls; no command is sent"
            )

    def _on_joint_state(self, raw: bytes) -> None:
        arrived_ns = time.monotonic_ns() if self.trace.enabled else 0
        self._last_state_wall = time.monotonic()
        if self._silent:
            self._silent = False
            self.log.info("states again from the simulator")
        self._check_for_intruders()
        try:
            msg = read_message(raw, read_joint_state, JointState, JointStateSample.of)
        except WireError as err:
            self._drop("dropped_states", "malformed state", f"dropped a malformed joint state: {err}")
            return
        names = msg.name
        try:
            i, j = names.index(JOINT_NAMES[0]), names.index(JOINT_NAMES[1])
            q, dq = (msg.position[i], msg.position[j]), (msg.velocity[i], msg.velocity[j])
        except (ValueError, IndexError):
            self._drop(
                "dropped_states",
                "names",
                f"dropped a joint state with names {list(names[:4])}, {len(msg.position)} positions, "
                f"{len(msg.velocity)} velocities: need position and velocity of {', '.join(JOINT_NAMES)}",
            )
            return
        if not (finite(q) and finite(dq)):
            self._drop("dropped_states", "nan", f"dropped a joint state with non-finite values q={q} dq={dq}")
            return
        self.counters["states"] += 1
        key = (msg.sec, msg.nanosec)
        applied = (msg.effort[i], msg.effort[j]) if len(msg.effort) > max(i, j) else None
        self._pairs.add_joints(key, (q, dq, applied))
        if self.trace.enabled:
            self.trace.mark("state_in", stamp_ns(msg.sec, msg.nanosec), arrived_ns)
        self._match(key)

    def _on_wrench(self, raw: bytes) -> None:
        arrived_ns = time.monotonic_ns() if self.trace.enabled else 0
        try:
            msg = read_message(raw, read_wrench_stamped, WrenchStamped, WrenchSample.of)
        except WireError as err:
            self._drop("dropped_wrenches", "malformed wrench", f"dropped a malformed wrench: {err}")
            return
        fe = msg.force[:2]
        if not finite(fe):
            self._drop("dropped_wrenches", "wrench", f"dropped a wrench with non-finite force {list(msg.force)}")
            return
        self.counters["wrenches"] += 1
        key = (msg.sec, msg.nanosec)
        if self.trace.enabled:
            self.trace.mark("wrench_in", stamp_ns(msg.sec, msg.nanosec), arrived_ns)
        self._pairs.add_wrench(key, (fe[0], fe[1]))
        self._match(key)

    def _match(self, key: tuple[int, int]) -> None:
        measurement = self._pairs.take(key)
        if measurement is None:
            return
        (q, dq, applied), fe = measurement
        restarted = False
        if self._last_key is not None and key < self._last_key:
            restarted = True
            # Time went back: the simulator was reset (or restarted). The law starts again from
            # this measurement, as at start-up; nothing of the old run is carried over.
            self.log.info(
                f"the simulator's time went back from {from_stamp(*self._last_key):.3f} s to "
                f"{from_stamp(*key):.3f} s (reset or restarted): the law starts again"
            )
            self.core.reset()
            self._last_key = None
            self.counters["restarts"] += 1
        if self._last_key is not None and key == self._last_key:
            self.counters["repeated"] += 1
            self.cmd_pub.publish(self._cmd)
            return
        if self._last_key is not None and self._missed(key, applied):
            # Steps went by without this controller's commands (it stalled, and the simulator
            # applied zero torque): start again from the torque really applied.
            assert applied is not None
            self.log.info(
                f"steps without my commands before t = {from_stamp(*key):.3f} s (applied {applied} N·m): "
                "the law starts again, bumplessly, from the applied torque"
            )
            self.core.resync(applied)
            self.counters["resyncs"] += 1
        t = from_stamp(*key)
        now_ns = self.sim_clock.now_ns() if self.sim_clock.active else self.get_clock().now().nanoseconds
        now = 0.0 if now_ns is None else now_ns * 1e-9  # no /clock yet: as rclpy's clock, 0
        # Right after a reset the clock may still show the old time (it comes after the states).
        if now - t > self.core.settings.state_timeout and not restarted:
            self.counters["stale"] += 1
            self._warn(
                "stale",
                f"no command from a state {now - t:.3f} s old (state_timeout {self.core.settings.state_timeout:g} s)",
            )
            return
        self._control(key, t, q, dq, fe)

    def _missed(self, key: tuple[int, int], applied: Pair | None) -> bool:
        """More than one period since the last state answered, and what was applied over the
        last period is not the last command: the arm was driven by something else meanwhile
        (a zero-order hold of the last command, as in realtime, is not a miss)."""
        assert self._last_key is not None
        gap_s = from_stamp(*key) - from_stamp(*self._last_key)
        period = self.core.settings.law_config.period
        return applied is not None and gap_s > 1.5 * period and applied != self.core.tau_prev

    # ---- update and output --------------------------------------------------------------
    def _control(self, key: tuple[int, int], t: float, q: Pair, dq: Pair, fe: Pair) -> None:
        core = self.core
        state = core.measure(t, q, dq, fe)
        out = core.step(state)
        sec, nanosec = key
        self._cmd = write_labelled_float64_array(command_label(self._source, sec, nanosec), out.tau)
        if self.trace.enabled:
            self.trace.mark("command_out_begin", stamp_ns(sec, nanosec))
        self.cmd_pub.publish(self._cmd)
        if self.trace.enabled:
            self.trace.mark("command_out", stamp_ns(sec, nanosec))
        self._last_key = key
        self.counters["steps"] += 1
        r = out.reference
        self.ref_pub.publish(self._ref.write(sec, nanosec, r.x, r.dx, r.ddx))
        sigma = core.live_sigma(state, r)
        self.sigma_pub.publish(self._sigma.write(sec, nanosec, (float(sigma[0]), float(sigma[1]), 0.0)))

    def destroy_node(self) -> None:
        self.sim_clock.destroy()
        super().destroy_node()

    def close(self) -> None:
        """At exit: wait (FLUSH_TIMEOUT_S at most) until the readers have every answer, so
        that a recorder still gets the last commands, references and σ, then log the counters."""
        def ok() -> bool:
            return bool(rclpy.ok(context=self.context))

        for pub in unacknowledged([self.cmd_pub, self.ref_pub, self.sigma_pub], FLUSH_TIMEOUT_S, ok):
            self.log.warning(f"{pub.topic_name}: not every reader acknowledged the last answers")
        c = dict(self.counters, saturated_steps=self.core.saturated_steps, faults=self.core.faults)
        self.log.info("stats " + " ".join(f"{k}={v}" for k, v in c.items()))
        self.trace.save()


def main(args: Sequence[str] | None = None) -> int:
    """`ros2 run imcic_ros controller_node [--ros-args ...]`; runs on sim time unless
    `use_sim_time` is given on the command line."""
    argv = list(sys.argv if args is None else args)
    return run_node(
        lambda: ControllerNode(parameter_overrides=sim_time_overrides(argv)),
        argv,
        usage(__doc__ or "", CONTROLLER_NODE, CONTROLLER_PARAMS),
        own_signals=True,  # a quiet Ctrl-C: the spin loop stops, no callback is cut off
    )


if __name__ == "__main__":
    raise SystemExit(main())
