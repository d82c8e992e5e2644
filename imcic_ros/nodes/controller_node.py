"""`controller_node` (node `imcic_controller`): the controller core behind ROS 2 topics, as a
lifecycle node that can drive the simulator or a ros2_control arm.

read → update → write: a /joint_states message (the two `joints`, matched by name) and a
/ft_sensor/wrench (`wrench.pairing`: the same stamp, or the newest within `wrench.max_age`) make
one measurement; the core (`controller.ImpedanceController`, the very object the in-process
runner uses) turns it into τ, published on /effort_controller/commands (Float64MultiArray
[τ1, τ2], N·m), with the reference in use on /imcic/reference (trajectory_msgs/JointTrajectory,
joints "x" and "y", one point with x_d, ẋ_d, ẍ_d, time_from_start = task time) and the live σ of
eq. (46) on /imcic/impedance_error (Vector3Stamped, N; z = 0), stamped with the state's stamp.

Any serial arm from its URDF (`robot_description` or `robot_description_file`, with
`base_frame`, `tool_frame`, `locked_joints`, `task.space`; core/robot/arm_controller.py): the
states name the URDF's joints (in any order), the wrench is the F/T sensor's in `tool_frame`,
the command holds one torque per joint of the chain, the reference one value per task axis
and σ the translational ones; `task.space` pose reads the wrench's torque too, its reference
holds six axes (x, y, z, rx, ry, rz) and the rotational σ (N·m) goes on
/imcic/impedance_error/rotational (Vector3Stamped, `base_frame`). A URDF that cannot be ends
the node at start, before any publisher (nodes/process.py: the reason, exit code 2); so does a
first state without the chain's joints, before any command (nodes/controller_inputs.py).
Without a URDF: the paper's planar arm, as above.

Lifecycle (`ros2 lifecycle set /imcic_controller ...`): configure subscribes; activate starts the
law bumplessly from the measured state and the reference (`reference.source`) from the measured
tip, task time from there; deactivate commands [0, 0] at once and answers every state with
[0, 0] until activated again. `autostart` (default) configures and activates at start-up.
A safe stop: [0, 0] is published, and waited for until its readers acknowledge it, on
deactivate, shutdown, SIGINT/SIGTERM and a law fault, and, while active, when no command has gone
out for `state_timeout` on the node's clock, whatever the cause (no state, no wrench, a NaN or
stale one, states that do not pair or name other joints): an ERROR that names the cause, then the
law starts again bumplessly from zero torque when a paired measurement returns. A forward command
controller holds the last command it got, so the last command is always [0, 0].

The guard (`safety.*`, core/safety.py), or a pose outside the joint limits or the laws'
stability range, stops the law: [0, 0], inactive, the limit and values on /diagnostics (ERROR).

Time: sim time (/clock) by default; `use_sim_time` from the command line or a parameter file
is honoured (false beside a real arm). A state older than `state_timeout` gets no command.

Bad input never reaches the law: a state with NaN or inf, without the two joints, a wrench with
non-finite values, a target out of reach, is dropped or refused with a throttled warning and
counted. Parameter changes go through the core's atomic check: a rejected set leaves every
parameter as it was, and the reason goes back to the caller (what `ros2 param set` prints).
Sets are answered between steps, their slow part in a worker process (parameter_sets.py).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from typing import Any

import rclpy
from geometry_msgs.msg import PointStamped, Vector3Stamped, WrenchStamped
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.qos_overriding_options import QoSOverridingOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from imcic_ros.core.measurements import JointMap, Measurement, Pairing, StampKey
from imcic_ros.core.parameters import CONTROLLER_NODE, CONTROLLER_PARAMS, specs
from imcic_ros.core.robot.arm_controller import ArmController, controller_for
from imcic_ros.core.safety import Breach
from imcic_ros.interface import (
    BASE_FRAME,
    COMMANDS,
    IMPEDANCE_ERROR,
    IMPEDANCE_ERROR_ROTATIONAL,
    JOINT_STATES,
    REFERENCE,
    WRENCH,
    command_label,
)
from imcic_ros.nodes.controller_health import SILENCE_CHECK_S, ControllerHealth
from imcic_ros.nodes.controller_inputs import on_joint_state, on_wrench
from imcic_ros.nodes.controller_requests import follow_target, set_parameters, tare
from imcic_ros.nodes.dds import unacknowledged
from imcic_ros.nodes.log import FastLog, ThrottledWarnings
from imcic_ros.nodes.parameter_sets import controller_parameter_sets
from imcic_ros.nodes.process import run_node, usage
from imcic_ros.nodes.qos import LATEST_QOS, QOS
from imcic_ros.nodes.ros_parameters import declare, to_python
from imcic_ros.nodes.scheduling import schedule_node
from imcic_ros.nodes.sim_clock import SimClock, default_to_sim_time
from imcic_ros.nodes.trace import StepTrace
from imcic_ros.wire import ReferenceWriter, Vector3StampedWriter, write_labelled_float64_array

__all__ = ["ControllerNode", "main"]

WARN_PERIOD_S = 1.0  # throttle of repeated warnings, wall clock
SUBSCRIBE_CHECK_S = 0.01  # how often a controller waiting for its readers looks again, wall clock
FLUSH_TIMEOUT_S = 2.0  # longest wait for the readers' acknowledgement of a zero command or the last answers
FAULT_FLUSH_S = 0.05  # the same after a law fault, inside the control loop


class ControllerNode(LifecycleNode):
    """The impedance laws at every measurement."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(CONTROLLER_NODE, **{**kwargs, "start_parameter_services": False})  # parameter_sets
        default_to_sim_time(self)
        self.log = FastLog(self.get_logger())  # rclpy's logger, without its ms-long caller lookup
        declare(self, CONTROLLER_PARAMS)
        given = {name: to_python(self.get_parameter(name).value) for name in specs(CONTROLLER_NODE)}
        self.core = controller_for(given)  # a start-up value (or URDF) that cannot be ends the node here
        self.urdf = isinstance(self.core, ArmController)
        self.scheduling = schedule_node(self.log, int(given["thread_priority"]), int(given["cpu_dma_latency"]))
        self.sim_clock = SimClock(self)
        self.add_on_set_parameters_callback(lambda params: set_parameters(self, params))
        self.parameter_sets = controller_parameter_sets(self)  # answered between steps
        # rclpy's standard QoS overrides (qos_overrides./TOPIC.publisher.reliability, ...) for the
        # topics a driver's configuration decides: the commands, the states and the wrench.
        self._overrides = QoSOverridingOptions.with_default_policies()
        self.cmd_pub = self.create_publisher(Float64MultiArray, COMMANDS, QOS, qos_overriding_options=self._overrides)
        self.ref_pub = self.create_publisher(JointTrajectory, REFERENCE, QOS)
        self.sigma_pub = self.create_publisher(Vector3Stamped, IMPEDANCE_ERROR, QOS)
        pose = isinstance(self.core, ArmController) and self.core.settings.space.orientation
        self.sigma_rot_pub = self.create_publisher(Vector3Stamped, IMPEDANCE_ERROR_ROTATIONAL, QOS) if pose else None
        self._steady = RosClock(clock_type=ClockType.STEADY_TIME)
        self.state_sub: Any = None
        self.wrench_sub: Any = None
        self._readers_wanted = int(given["wait_for_subscribers"])
        self._subscribe_timer: Any = None
        self.joints = JointMap(self.core.joint_names if isinstance(self.core, ArmController) else given["joints"])
        self.pairing = Pairing(given["wrench.pairing"], given["wrench.max_age"])
        self.active = False
        self._cmd = b""  # the last command sent
        self._commanded = False  # a command other than zero went out since the last zero
        self._last_key: StampKey | None = None
        self._epoch_s = 0  # whole seconds subtracted from wall-clock stamps (exact float task time)
        self._source = self.get_fully_qualified_name()
        self.last_state_wall: float | None = None
        self.arrived = 0.0  # perf_counter at the newest state's arrival
        self.silent = False  # no state for state_timeout (wall clock)
        self.lost = False  # no command for state_timeout while active: zero torque commanded
        self.lost_cause = ""  # ... and why
        self.command_clock: float | None = None  # the node's clock (s) at the last command while active
        self.breach: Breach | None = None  # why the guard stopped the law (until activated)
        arm = self.core if isinstance(self.core, ArmController) else None
        frame = BASE_FRAME if arm is None else arm.settings.model.base_frame
        self._ref = ReferenceWriter(("x", "y") if arm is None else arm.axis_names, frame)
        self._sigma = Vector3StampedWriter(frame)
        self._warn = ThrottledWarnings(self.log, WARN_PERIOD_S)
        self.health = ControllerHealth(self, self._warn)
        self.counters = self.health.counters
        self.trace = StepTrace(self.get_fully_qualified_name())  # bench_ros --budget
        self.create_timer(SILENCE_CHECK_S, self.health.watch, clock=self._steady)
        self.create_service(Trigger, "~/tare", lambda req, res: tare(self, res))
        self.create_subscription(PointStamped, "~/target", lambda msg: follow_target(self, msg), 10)
        if given["autostart"]:
            self.trigger_configure()
            self.trigger_activate()

    # ---- lifecycle ------------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        if self._readers_notified():
            self._subscribe()
        else:
            self._subscribe_timer = self.create_timer(SUBSCRIBE_CHECK_S, self._subscribe_when_read, clock=self._steady)
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.core.activate()
        self.breach = None
        self.lost = False
        self.command_clock = self.health.clock_s()  # the watchdog counts from activation
        self.active = True
        self.log.info(f"active: {self.core.settings.law_name}, reference {self.core.values['reference.source']}")
        above = self.core.settings.above_urdf if isinstance(self.core, ArmController) else ()
        if above:
            joints = ", ".join(f"{name} {e:g} > {u:g}" for name, e, u in above)
            self.log.warning(f"effort_limit above the URDF's <limit effort> ({joints} N·m): an arm's driver may "
                             "refuse such a torque or stop; left at its default, effort_limit is the URDF's")
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = False
        self.safe_stop("deactivated")
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._unsubscribe()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = False
        self.safe_stop("shut down")
        self._unsubscribe()
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = False
        self.safe_stop("error")
        return TransitionCallbackReturn.SUCCESS

    def _ok(self) -> bool:
        return bool(rclpy.ok(context=self.context))

    def safe_stop(self, why: str, timeout_s: float = FLUSH_TIMEOUT_S) -> None:
        """Command [0, 0] (answering the last state) and wait until its readers have it."""
        if not self._commanded:
            return
        self._publish_command(self._last_key or (0, 0), self.core.zero)
        self._commanded = False
        self.counters["zero_stops"] += 1

        late = unacknowledged([self.cmd_pub], timeout_s, self._ok)
        self.log.info(f"{why}: commanded zero torque" + (" (not acknowledged by every reader)" if late else ""))

    # ---- input ----------------------------------------------------------------------------
    def _readers_notified(self) -> bool:
        """True once the answers' publishers have `wait_for_subscribers` readers matched in all."""
        pubs = (self.cmd_pub, self.ref_pub, self.sigma_pub)
        return sum(p.get_subscription_count() for p in pubs) >= self._readers_wanted

    def _subscribe(self) -> None:
        """Subscribe to the states and wrenches, raw: the bytes are read by the wire readers."""
        o = self._overrides
        self.state_sub = self.create_subscription(
            JointState, JOINT_STATES, self._on_joint_state, LATEST_QOS, raw=True, qos_overriding_options=o
        )
        self.wrench_sub = self.create_subscription(
            WrenchStamped, WRENCH, self._on_wrench, LATEST_QOS, raw=True, qos_overriding_options=o
        )

    def _unsubscribe(self) -> None:
        for sub in (self.state_sub, self.wrench_sub):
            if sub is not None:
                self.destroy_subscription(sub)
        self.state_sub = self.wrench_sub = None
        if self._subscribe_timer is not None:
            self.destroy_timer(self._subscribe_timer)
            self._subscribe_timer = None

    def _subscribe_when_read(self) -> None:
        if self._subscribe_timer is None:
            return  # a tick the executor had queued before the timer went (EventsExecutor)
        if not self._readers_notified():
            self._warn("readers", f"waiting for {self._readers_wanted} reader(s) of the answers in all "
                                  "(wait_for_subscribers) before taking states")
            return
        self.destroy_timer(self._subscribe_timer)
        self._subscribe_timer = None
        self._subscribe()

    def _on_joint_state(self, raw: bytes) -> None:
        on_joint_state(self, raw)

    def _on_wrench(self, raw: bytes) -> None:
        on_wrench(self, raw)

    def take(self, m: Measurement | None) -> None:
        if m is None:
            self.health.unpaired(self.pairing)
            return
        key, last = m.key, self._last_key
        restarted = last is not None and key < last
        if last is not None and key < last:
            # Time went back: the simulator was reset (or restarted). The law and the reference
            # start again from this measurement, as at start-up.
            self.log.info(f"the states' time went back from {last[0]}.{last[1]:09d} to {key[0]}.{key[1]:09d} s "
                          "(reset or restarted): the law starts again")
            self.core.reset()
            self.pairing.clear()
            self._last_key = None
            self.counters["restarts"] += 1
        elif last is not None and key == last:
            self.counters["repeated"] += 1
            self.cmd_pub.publish(self._cmd)
            return
        elif last is not None and self._missed(m):
            assert m.applied is not None
            self.log.info(f"steps without my commands before {key[0]}.{key[1]:09d} s (applied {m.applied} N·m): "
                          "the law starts again, bumplessly, from the applied torque")
            self.core.resync(m.applied)
            self.counters["resyncs"] += 1
        if self._last_key is None and not self.sim_clock.active and key[0] > 0:
            self._epoch_s = key[0]  # a wall clock: task time in exact floats from here
        age = self.health.age_s(key)
        if age is not None and age > self.core.settings.state_timeout and not restarted:
            text = f"no command from a state {age:.3f} s old (state_timeout {self.core.settings.state_timeout:g} s, " \
                   "on the node's clock)"
            return self.health.drop("stale", "stale", text)
        if not self.active:
            self._publish_command(key, self.core.zero)
            self._last_key = key
        else:
            self._control(m)
        self.parameter_sets.after_command(self.arrived, self.core.settings.law_config.period)

    def _missed(self, m: Measurement) -> bool:
        """More than one period since the last state answered, and what was applied over the
        last period is not the last command: the arm was driven by something else meanwhile."""
        assert self._last_key is not None
        gap_ns = (m.key[0] - self._last_key[0]) * 1_000_000_000 + m.key[1] - self._last_key[1]
        period = self.core.settings.law_config.period
        return m.applied is not None and gap_ns * 1e-9 > 1.5 * period and m.applied != self.core.tau_prev

    # ---- update and output --------------------------------------------------------------
    def _publish_command(self, key: StampKey, tau: tuple[float, ...]) -> None:
        self._cmd = write_labelled_float64_array(command_label(self._source, *key), tau)
        self.cmd_pub.publish(self._cmd)

    def _control(self, m: Measurement) -> None:
        core = self.core
        if self.lost:  # zero torque was commanded meanwhile: the law starts again from it
            self.lost = False
            self.log.info("paired inputs again: the law starts again, bumplessly, from zero torque")
            core.resync(core.zero)
        sec, nanosec = m.key
        t = (sec - self._epoch_s) + nanosec * 1e-9
        state = core.measure(t, m.q, m.dq, m.force)
        faults = core.faults
        out = core.step(state)
        if self.trace.enabled:
            self.trace.mark("command_out_begin", sec * 1_000_000_000 + nanosec)
        self._publish_command(m.key, out.tau)
        self._commanded = out.tau != core.zero
        self.command_clock = self.health.clock_s()
        self.health.latency(time.perf_counter() - self.arrived)
        if self.trace.enabled:
            self.trace.mark("command_out", sec * 1_000_000_000 + nanosec)
        self._last_key = m.key
        self.counters["steps"] += 1
        r = out.reference
        task_ns = round(core.task_time(t) * 1e9)
        self.ref_pub.publish(self._ref.write(sec, nanosec, r.x, r.dx, r.ddx, task_ns))
        sigma = core.live_sigma(state, r)
        s3 = (float(sigma[0]), float(sigma[1]), float(sigma[2]) if len(sigma) > 2 else 0.0)
        self.sigma_pub.publish(self._sigma.write(sec, nanosec, s3))
        if self.sigma_rot_pub is not None:
            self.sigma_rot_pub.publish(self._sigma.write(sec, nanosec, tuple(float(v) for v in sigma[3:6])))
        if core.faults != faults:
            self.log.error(f"law fault at {sec}.{nanosec:09d} s (non-finite torque): zero torque, the law restarts")
            self._commanded = True
            self.safe_stop("law fault", timeout_s=FAULT_FLUSH_S)
        if out.breach is not None:
            self._stop_for(out.breach)

    def _stop_for(self, breach: Breach) -> None:
        """The guard stopped the law: zero torque went out with this step; say why, and go
        inactive (the zero again, acknowledged) until someone activates the node again."""
        self.breach = breach
        self.log.error(f"{breach.stop_line()} until `ros2 lifecycle set /imcic_controller activate`")
        self._commanded = True  # the deactivation's safe stop sends the zero again and waits for it
        self.trigger_deactivate()
        self.health.report()  # the reason on /diagnostics now, not at the next second

    def destroy_node(self) -> None:
        self.parameter_sets.close()
        self.sim_clock.destroy()
        super().destroy_node()

    def close(self) -> None:
        """At exit (SIGINT, SIGTERM, the end of a composition): zero torque, then wait
        (FLUSH_TIMEOUT_S at most) until the readers have every answer, then log the counters."""
        self.active = False
        self.safe_stop("stopping")

        answers = [self.cmd_pub, self.ref_pub, self.sigma_pub, *([self.sigma_rot_pub] if self.sigma_rot_pub else [])]
        for pub in unacknowledged(answers, FLUSH_TIMEOUT_S, self._ok):
            self.log.warning(f"{pub.topic_name}: not every reader acknowledged the last answers")
        c = dict(self.counters, saturated_steps=self.core.saturated_steps, faults=self.core.faults)
        self.log.info("stats " + " ".join(f"{k}={v}" for k, v in c.items()))
        self.trace.save()


def main(args: Sequence[str] | None = None) -> int:
    """`ros2 run imcic_ros controller_node [--ros-args ...]`; runs on sim time unless
    `use_sim_time` is given on the command line or in a parameter file."""
    argv = list(sys.argv if args is None else args)
    return run_node(
        ControllerNode,
        argv,
        usage(__doc__ or "", CONTROLLER_NODE, CONTROLLER_PARAMS),
        own_signals=True,  # a quiet Ctrl-C: the spin loop stops, no callback is cut off
    )
