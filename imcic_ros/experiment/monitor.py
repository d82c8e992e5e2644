"""The runner's own node `imcic_run`: sim time from the run's clock, the gate the simulator
waits for, and the clients of the nodes' parameter services, all in the run's namespace."""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from imcic_ros.core.sim_time import NS_PER_S, from_stamp
from imcic_ros.experiment.changes import NODES, Change, NodeKey
from imcic_ros.experiment.domains import environ
from imcic_ros.interface import CLOCK, JOINT_STATES, REFERENCE, WRENCH, qualified, validated_namespace
from imcic_ros.nodes.intake import RawIntake
from imcic_ros.wire import WireError, read_stamp_ns

__all__ = ["POLL_S", "RUN_NODE", "Monitor"]

RUN_NODE = "imcic_run"
POLL_S = 0.01  # wall-clock period of the runner's loop


class Monitor:
    """The runner's own node `imcic_run`: sim time from the clock, and the parameter clients,
    of the run in `namespace` ("" for the root: /clock, /imcic_controller/set_parameters ...;
    "/arm2": /arm2/clock, /arm2/imcic_controller/set_parameters ...).

    `follow_clock` False: no reader of the clock and of the controller's answers (two 1 kHz
    streams less, in a process of its own: ~8 % of the recorded steps a second of two sessions
    on two cores); `sim_time` then stays None and `answered_ns` -1, and `run_started` says when
    the gate saw the run's first state."""

    def __init__(self, domain: int, log_dir: Path, namespace: str = "", follow_clock: bool = True) -> None:
        import rclpy
        from rcl_interfaces.srv import SetParameters
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from rclpy.signals import SignalHandlerOptions
        from rosgraph_msgs.msg import Clock
        from trajectory_msgs.msg import JointTrajectory

        self.namespace = validated_namespace(namespace)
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
                    namespace=self.namespace or None,  # one imcic_run per namespace: no name clash
                    context=self.context,
                    use_global_arguments=False,
                    enable_rosout=False,
                    start_parameter_services=False,
                )
            except BaseException:
                rclpy.try_shutdown(context=self.context)
                raise
        # Only the newest time matters: best effort, depth 1 (compatible with the reliable /clock).
        # The controller's answers, by the stamp of the state they answer (the reference carries
        # it): after the simulator's last state, the run is complete once its answer is out.
        # Both are read raw, newest first, at each `spin` (RawIntake), not one executor
        # callback per message at 1 kHz.
        qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST)
        self._clock_topic = qualified(self.namespace, CLOCK)
        followed = [(self._clock_topic, Clock), (qualified(self.namespace, REFERENCE), JointTrajectory)]
        self._intake = RawIntake(self.node, followed if follow_clock else [], qos)
        self.run_started = False  # the gate has seen a state of the run
        self.answered_ns = -1
        self.clients = {
            key: self.node.create_client(SetParameters, f"{self.node_name(key)}/set_parameters") for key in NODES
        }
        self._clients: dict[str, Any] = {}
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def node_name(self, key: NodeKey | str) -> str:
        """The full name of node `key` ("controller" or "sim") of this run: /arm2/imcic_sim."""
        return qualified(self.namespace, NODES[key])

    def ready(self, key: NodeKey) -> bool:
        """True once the set_parameters service of node `key` is found."""
        return bool(self.clients[key].service_is_ready())

    def open_gate(self) -> None:
        """Subscribe to both sensor topics: the simulator waits for these subscribers too."""
        from geometry_msgs.msg import WrenchStamped
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState

        qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST)
        self.run_started = False

        def seen(_msg: Any) -> None:
            self.run_started = True

        self.gates = [
            self.node.create_subscription(JointState, qualified(self.namespace, JOINT_STATES), seen, qos, raw=True),
            self.node.create_subscription(WrenchStamped, qualified(self.namespace, WRENCH), seen, qos, raw=True),
        ]

    def close_gate(self) -> None:
        """Drop the gate subscriptions once the simulator runs (it checks only at start)."""
        for gate in self.gates:
            self.node.destroy_subscription(gate)
        self.gates = []

    def spin(self) -> None:
        """Serve the parameter and reset calls for up to POLL_S, then take the newest clock and
        answer."""
        self.executor.spin_once(timeout_sec=POLL_S)
        for _received, topic, raw in self._intake.take_all():
            try:
                ns = read_stamp_ns(raw)  # a Clock's time, or the reference's header.stamp
            except WireError:
                continue
            if topic == self._clock_topic:
                self.sim_time = from_stamp(*divmod(ns, NS_PER_S))
            else:
                self.answered_ns = max(self.answered_ns, ns)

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

    def set_atomically(self, node: str, params: Mapping[str, Any]) -> Any | None:
        """Send `params` to node `node` (its name relative to the run's namespace) in one
        set_parameters_atomically call: all or none applied. The future, or None if the node's
        service is not up yet."""
        from rcl_interfaces.srv import SetParametersAtomically
        from rclpy.parameter import Parameter

        client = self._client(SetParametersAtomically, f"{qualified(self.namespace, node)}/set_parameters_atomically")
        if not client.service_is_ready():
            return None
        msgs = [Parameter(k, value=v).to_parameter_msg() for k, v in params.items()]
        return client.call_async(SetParametersAtomically.Request(parameters=msgs))

    def trigger(self, service: str) -> Any | None:
        """Call the std_srvs/Trigger service `service` (relative to the run's namespace, e.g.
        "imcic_sim/reset"); the future, or None if it is not up yet."""
        from std_srvs.srv import Trigger

        client = self._client(Trigger, qualified(self.namespace, service))
        if not client.service_is_ready():
            return None
        return client.call_async(Trigger.Request())

    def _client(self, srv_type: Any, name: str) -> Any:
        if name not in self._clients:
            self._clients[name] = self.node.create_client(srv_type, name)
        return self._clients[name]

    def close(self) -> None:
        import rclpy

        self._intake.destroy()
        self.executor.remove_node(self.node)
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
