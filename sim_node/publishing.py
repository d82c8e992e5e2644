"""What the simulator publishes at each step, as an arm's driver would: the sensors'
/ft_sensor/wrench and /joint_states, /clock, and /imcic/ground_truth.

- Stamps (`clock`): `sim`, every message of step k stamped t_k = k·L and /clock published;
  `wall`, every message stamped with the system time at publication (as a ros2_control driver
  stamps) and no /clock publisher at all.
- /joint_states names the `joints` (in the model's order, shoulder first), listed elbow first
  with `sensors.joint_order: reversed`; its effort is the sensor chain's (sensors.effort).
- /ft_sensor/wrench: frame base_link, or the tool frame with `sensors.wrench_frame: tool`;
  its stamp is the state's plus `sensors.wrench_stamp_offset` (an F/T driver on its own
  clock; a stamp before 0 is 0), its values those of the step.
- /imcic/ground_truth: the true q, q̇ of the `joints` in the model's order, effort the true
  F_e [x, y] in base_link; stamped as the state.
- A URDF arm: /joint_states names the URDF's joints in chain order, /ft_sensor/wrench is the
  six-axis F/T sensor's force and torque in `tool_frame`, /imcic/ground_truth's effort is the
  true F_e [x, y, z] in the base frame, then zeros (one value per joint).
Every topic name is relative: `--ros-args -r ft_sensor/wrench:=force_torque_sensor_broadcaster/wrench`
moves the wrench where a ros2_control arm publishes it. Each message is written as its CDR
bytes (imcic_ros.wire): rclpy's conversion of a message object would cost more than
the step itself.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any

from geometry_msgs.msg import WrenchStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from imcic_ros.core.sim_time import NS_PER_S, stamp_ns, to_stamp
from imcic_ros.interface import BASE_FRAME, CLOCK, GROUND_TRUTH, JOINT_STATES, TOOL_FRAME, WRENCH
from imcic_ros.nodes.qos import QOS
from imcic_ros.nodes.trace import StepTrace
from imcic_ros.sim.plant import Measurement
from imcic_ros.sim.urdf.world import ArmWorld
from imcic_ros.wire import ClockWriter, JointStateWriter, WrenchStampedWriter

__all__ = ["StatePublisher"]


class StatePublisher:
    """The publishers of `node` and their messages, configured by the simulator's `values`."""

    def __init__(self, node: Any, values: Mapping[str, Any], trace: StepTrace, arm: ArmWorld | None = None) -> None:
        self.trace = trace
        self.wall = values["clock"] == "wall"
        # Relative, the clock too: in a namespace the run's clock is NS/clock, and every node of
        # the run follows it with `-r /clock:=NS/clock` (interface.clock_remap).
        self.clock_pub = None if self.wall else node.create_publisher(Clock, CLOCK, QOS)
        self.joint_pub = node.create_publisher(JointState, JOINT_STATES, QOS)
        self.wrench_pub = node.create_publisher(WrenchStamped, WRENCH, QOS)
        self.truth_pub = node.create_publisher(JointState, GROUND_TRUTH, QOS)
        joints = tuple(values["joints"]) if arm is None else arm.joint_names
        self.reversed = values["sensors.joint_order"] == "reversed"
        self._joint = JointStateWriter(joints[::-1] if self.reversed else joints)
        self._truth = JointStateWriter(joints)
        if arm is not None:
            frame = arm.plant.arm.tool_frame
        else:
            frame = TOOL_FRAME if values["sensors.wrench_frame"] == "tool" else BASE_FRAME
        self._wrench = WrenchStampedWriter(frame)
        #: A URDF arm: the six-axis wrench, and F_e [x, y, z] then zeros in the truth's effort.
        self.arm = arm is not None
        self._truth_pad = (0.0,) * max(0, len(joints) - 3)
        self._clock = ClockWriter()
        self.set_wrench_stamp_offset(float(values["sensors.wrench_stamp_offset"]))

    def set_wrench_stamp_offset(self, seconds: float) -> None:
        self.offset_ns = round(seconds * NS_PER_S)

    @property
    def sensor_publishers(self) -> tuple[Any, Any]:
        """/joint_states and /ft_sensor/wrench: what a controller reads."""
        return (self.joint_pub, self.wrench_pub)

    @property
    def publishers(self) -> list[Any]:
        """Every publisher of the step's messages."""
        clock = [] if self.clock_pub is None else [self.clock_pub]
        return [self.wrench_pub, self.joint_pub, *clock, self.truth_pub]

    def stamp(self, t: float) -> tuple[int, int]:
        """The (sec, nanosec) stamp of the messages of the step at sim time `t`."""
        return divmod(time.time_ns(), NS_PER_S) if self.wall else to_stamp(t)

    def publish(self, m: Measurement, truth: Measurement) -> tuple[int, int]:
        """The step's messages: /ft_sensor/wrench, /joint_states, then /clock (the controller
        needs the first two to answer, so they go first; the clock only dates them), then
        /imcic/ground_truth, which only the recorder reads. Returns the state's stamp."""
        sec, nanosec = self.stamp(m.t)
        ns = stamp_ns(sec, nanosec)
        trace = self.trace
        if trace.enabled:
            trace.mark("state_out_begin", ns)
        f = m.f_ext
        w_sec, w_nanosec = divmod(max(0, ns + self.offset_ns), NS_PER_S) if self.offset_ns else (sec, nanosec)
        if self.arm:
            self.wrench_pub.publish(self._wrench.write(w_sec, w_nanosec, f, m.torque))  # type: ignore[attr-defined]
        else:
            self.wrench_pub.publish(self._wrench.write(w_sec, w_nanosec, (f[0], f[1], 0.0)))
        if self.reversed:
            q, dq, tau = m.q, m.dq, m.tau
            self.joint_pub.publish(self._joint.write(sec, nanosec, q[::-1], dq[::-1], tau[::-1]))
        else:
            self.joint_pub.publish(self._joint.write(sec, nanosec, m.q, m.dq, m.tau))
        if trace.enabled:
            trace.mark("state_out", ns)
        if self.clock_pub is not None:
            self.clock_pub.publish(self._clock.write(sec, nanosec))
        effort = (*truth.f_ext[: len(truth.q)], *self._truth_pad) if self.arm else truth.f_ext
        self.truth_pub.publish(self._truth.write(sec, nanosec, truth.q, truth.dq, effort))
        return sec, nanosec

    def publish_clock(self, t: float) -> None:
        """/clock alone, at sim time `t` (after a reset: 0); nothing on the wall clock."""
        if self.clock_pub is not None:
            self.clock_pub.publish(self._clock.write(*to_stamp(t)))
