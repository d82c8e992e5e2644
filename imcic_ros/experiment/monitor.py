"""The runner's own node `imcic_run`: sim time from /clock, the gate the simulator waits for,
and the clients of the nodes' parameter services."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from imcic_ros.experiment.changes import NODES, Change, NodeKey
from imcic_ros.experiment.domains import environ

__all__ = ["POLL_S", "RUN_NODE", "Monitor"]

RUN_NODE = "imcic_run"
POLL_S = 0.01  # wall-clock period of the runner's loop


class Monitor:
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
        with environ(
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
            key: self.node.create_client(SetParameters, f"/{name}/set_parameters") for key, name in NODES.items()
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
