"""`sim_node` (node `imcic_sim`): the plant behind ROS 2 topics.

Publishes, at every step k, /clock, /ft_sensor/wrench (F_e, frame base_link) and
/joint_states (joint1, joint2: position, velocity, the effort applied over the last period),
all stamped with sim time t_k = k·L; applies the torques of /effort_controller/commands.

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
  published until /joint_states has `wait_for_subscribers` subscribers.
At exit the node logs its counters, and writes them as JSON to `stats_file` if one is set:
`fresh_share` is the share of the steps since the first command that had a command answering
the previous state (realtime: the rest were late and held the older command).
"""

from __future__ import annotations

import json
import math
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from imcic_ros.errors import ImcicError
from imcic_ros.parameters import SIM_NODE, SIM_PARAMS, defaults, merge
from imcic_ros.ros_adapter import (
    QOS,
    SPIN_TIMEOUT_S,
    declare,
    finite,
    make_executor,
    run_node,
    stamp_msg,
    to_python,
    usage,
)
from imcic_ros.simulation import RUNTIME_SIM_PARAMS

from .plant import plant_from_parameters

__all__ = ["JOINT_NAMES", "SimNode", "main"]

JOINT_NAMES = ["joint1", "joint2"]
WARN_PERIOD_S = 1.0  # throttle of repeated warnings, wall clock


class SimNode(Node):
    """The simulated arm and wall at `rate_hz`."""

    def __init__(self) -> None:
        super().__init__("imcic_sim")
        declare(self, SIM_PARAMS, read_only=lambda s: s.read_only or s.name not in RUNTIME_SIM_PARAMS)
        given = {s.name: to_python(self.get_parameter(s.name).value) for s in SIM_PARAMS}
        self.values = merge(SIM_NODE, defaults(SIM_NODE), given)
        self.plant = plant_from_parameters(self.values)
        self.period = self.plant.params.period
        self.duration = float(self.values["duration"])
        self.command_timeout = float(self.values["command_timeout"])
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self.clock_pub = self.create_publisher(Clock, "/clock", QOS)
        self.joint_pub = self.create_publisher(JointState, "/joint_states", QOS)
        self.wrench_pub = self.create_publisher(WrenchStamped, "/ft_sensor/wrench", QOS)
        self.create_subscription(Float64MultiArray, "/effort_controller/commands", self._on_command, QOS)

        self.command: np.ndarray | None = None  # latest valid command, N·m
        self.command_count = 0
        self.command_wall_time = 0.0
        self.stats: dict[str, Any] = {
            "mode": self.values["mode"],
            "steps": 0,
            "fresh_steps": 0,
            "controlled_steps": 0,
            "late_steps": 0,
            "zero_torque_steps": 0,
            "rejected_commands": 0,
            "commands": 0,
        }
        self._period_samples: list[float] = []
        self._first_step_wall: float | None = None
        self._last_warn: dict[str, float] = {}
        self._joint = JointState()
        self._joint.name = list(JOINT_NAMES)
        self._wrench = WrenchStamped()
        self._wrench.header.frame_id = "base_link"
        self._clock_msg = Clock()

    # ---- ROS callbacks ------------------------------------------------------------------
    def _on_set_parameters(self, params: Sequence[Parameter]) -> SetParametersResult:
        changes = {p.name: to_python(p.value) for p in params if p.name in RUNTIME_SIM_PARAMS}
        try:
            new = merge(SIM_NODE, self.values, changes)
        except ImcicError as err:
            return SetParametersResult(successful=False, reason=str(err))
        if "payload_mass" in changes:
            self.plant.set_payload(new["payload_mass"])
            self.get_logger().info(f"payload_mass = {new['payload_mass']:g} kg from t = {self.plant.t:.3f} s")
        self.values = new
        return SetParametersResult(successful=True)

    def _on_command(self, msg: Float64MultiArray) -> None:
        data = list(msg.data)
        if len(data) != 2 or not finite(data):
            self.stats["rejected_commands"] += 1
            self._warn("command", f"dropped a command of {len(data)} values {data[:4]}: need 2 finite torques, N·m")
            return
        self.command = np.array(data)
        self.command_count += 1
        self.stats["commands"] += 1
        self.command_wall_time = time.perf_counter()

    def _warn(self, key: str, text: str) -> None:
        now = time.monotonic()
        if now - self._last_warn.get(key, -math.inf) >= WARN_PERIOD_S:
            self._last_warn[key] = now
            self.get_logger().warning(text)

    # ---- the loop -----------------------------------------------------------------------
    def publish_state(self) -> None:
        """/ft_sensor/wrench, /joint_states, then /clock of the current step: the controller
        needs the first two to answer, so they go first (the clock only dates them)."""
        m = self.plant.measure()
        w = self._wrench
        stamp_msg(w.header.stamp, m.t)
        w.wrench.force.x, w.wrench.force.y = float(m.f_ext[0]), float(m.f_ext[1])
        self.wrench_pub.publish(w)
        j = self._joint
        stamp_msg(j.header.stamp, m.t)
        j.position = [float(m.q[0]), float(m.q[1])]
        j.velocity = [float(m.dq[0]), float(m.dq[1])]
        j.effort = [float(m.tau[0]), float(m.tau[1])]
        self.joint_pub.publish(j)
        stamp_msg(self._clock_msg.clock, m.t)
        self.clock_pub.publish(self._clock_msg)

    def _finished(self) -> bool:
        return self.duration > 0.0 and self.plant.t >= self.duration - 0.5 * self.period

    def _step(self, tau: np.ndarray | None, fresh: bool) -> None:
        if self._first_step_wall is None:
            self._first_step_wall = time.perf_counter()
        if tau is None:
            self.stats["zero_torque_steps"] += 1
            tau = np.zeros(2)
        self.stats["fresh_steps"] += int(fresh)
        self.stats["steps"] += 1
        if self.command_count > 0:
            # From the first command on: a step without a fresh one is a late command.
            self.stats["controlled_steps"] += 1
            self.stats["late_steps"] += int(not fresh)
        self.plant.step(tau)

    def run(self) -> None:
        """Run until `duration` or shutdown."""
        executor = make_executor(self.context)
        executor.add_node(self)
        try:
            wanted = int(self.values["wait_for_subscribers"])
            while rclpy.ok(context=self.context) and self.joint_pub.get_subscription_count() < wanted:
                self._warn("subscribers", f"waiting for {wanted} subscriber(s) of /joint_states")
                executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)
            if self.values["mode"] == "lockstep":
                self._run_lockstep(executor)
            else:
                self._run_realtime(executor)
        finally:
            executor.remove_node(self)
            executor.shutdown()

    def _run_lockstep(self, executor: Executor) -> None:
        waiting_for_controller = True
        while rclpy.ok(context=self.context):
            self.publish_state()
            if self._finished():
                return
            seen = self.command_count
            deadline = time.perf_counter() + self.command_timeout
            # A constant timeout keeps rclpy's executor working through every ready entity
            # (a new timeout each call restarts it at the first one, and the parameter
            # services would starve behind the command subscription).
            while self.command_count == seen and rclpy.ok(context=self.context) and time.perf_counter() < deadline:
                executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)
            if self.command_count != seen:
                waiting_for_controller = False
                self._step(self.command, True)
            elif waiting_for_controller:
                self._warn("waiting", "lockstep: waiting for a controller on /effort_controller/commands")
            else:
                self._warn("timeout", f"lockstep: no command for {self.command_timeout:g} s: stepping with zero torque")
                self._step(None, False)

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

    def _realtime_loop(self) -> None:
        seen = self.command_count
        next_tick = time.perf_counter()
        last_tick = None
        while rclpy.ok(context=self.context):
            self.publish_state()
            if self._finished():
                return
            next_tick += self.period
            remaining = next_tick - time.perf_counter()
            if remaining > 0.0:
                time.sleep(remaining)
            now = time.perf_counter()
            if last_tick is not None:
                self._period_samples.append(now - last_tick)
            last_tick = now
            count = self.command_count
            fresh, seen = count != seen, count
            command = self.command
            stale = command is None or now - self.command_wall_time > self.command_timeout
            if stale and command is not None:
                self._warn("timeout", f"realtime: no command for {self.command_timeout:g} s: applying zero torque")
            self._step(None if stale else command, fresh)

    def _spin(self, executor: Executor, stop: threading.Event) -> None:
        try:
            while not stop.is_set() and rclpy.ok(context=self.context):
                executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)
        except Exception:
            return

    def close(self) -> None:
        """Log the counters (and write them to `stats_file`)."""
        s = self.stats
        if self._period_samples:
            p = np.asarray(self._period_samples)
            s["period_p50_us"] = float(np.percentile(p, 50) * 1e6)
            s["period_p99_us"] = float(np.percentile(p, 99) * 1e6)
        n = s["controlled_steps"]
        s["fresh_share"] = (n - s["late_steps"]) / n if n else None
        s["sim_time_s"] = self.plant.t
        s["final_q"], s["final_dq"] = self.plant.q.tolist(), self.plant.dq.tolist()
        if self._first_step_wall is not None and s["steps"]:
            s["wall_s"] = time.perf_counter() - self._first_step_wall
            s["steps_per_s"] = s["steps"] / s["wall_s"]
        self.get_logger().info("stats " + json.dumps(s))
        path = str(self.values.get("stats_file", ""))
        if path:
            Path(path).write_text(json.dumps(s, indent=2) + "\n")


def main(args: Sequence[str] | None = None) -> int:
    """`ros2 run imcic_ros sim_node [--ros-args ...]`."""
    return run_node(SimNode, args, usage(__doc__ or "", SIM_NODE, SIM_PARAMS))


if __name__ == "__main__":
    raise SystemExit(main())
