"""A test's own ROS 2 node: records topics, publishes inputs, calls the parameter services.

Used with the `ros_node` fixture (an rclpy node in its own context on the test's domain).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import SetParametersResult
from rcl_interfaces.srv import GetParameters, SetParameters, SetParametersAtomically
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from imcic_ros.nodes.dds import DDS_PROFILE
from imcic_ros.nodes.qos import QOS

#: The probe records with a deep history: it is slower than the nodes and must lose nothing.
RECORD_QOS = QoSProfile(depth=100_000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)

BIN = Path(sys.prefix) / "bin"


def stamp_ns(msg: Any) -> int:
    """The header stamp of `msg`, ns."""
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def without_probe_profile(env: dict[str, str]) -> dict[str, str]:
    """`env` less the DDS profile variable that conftest sets for the probe, so that a child
    process (a node, the CLI, a user's shell) chooses its profile itself, as it would outside
    the tests. A profile the user set is kept."""
    if env.get("FASTRTPS_DEFAULT_PROFILES_FILE") == str(DDS_PROFILE):
        del env["FASTRTPS_DEFAULT_PROFILES_FILE"]
    return env


def exe(name: str) -> list[str]:
    """The installed console script `name` (what `ros2 run imcic_ros name` runs)."""
    return [str(BIN / name)]


class Probe:
    """Subscriptions that store every message, and helpers that spin until something holds."""

    def __init__(self, node: Node) -> None:
        self.node = node
        self.executor = SingleThreadedExecutor(context=node.context)
        self.executor.add_node(node)
        self.messages: dict[str, list[Any]] = {}
        self.subscriptions: dict[str, Any] = {}

    def record(self, msg_type: type, topic: str) -> list[Any]:
        store: list[Any] = self.messages.setdefault(topic, [])
        self.subscriptions[topic] = self.node.create_subscription(msg_type, topic, store.append, RECORD_QOS)
        return store

    def wait_for_publishers(self, topics: Any, timeout: float = 60.0) -> None:
        """Until each recorded topic of `topics` has a publisher matched on the probe's side: a
        reader drops what a writer sends before the reader knows it (discovery matches each
        side on its own), so a run that starts earlier loses its first messages to the probe."""
        for topic in topics:
            sub = self.subscriptions[topic]
            assert self.spin_until(lambda s=sub: s.get_publisher_count() >= 1, timeout), f"no publisher of {topic}"

    def publisher(self, msg_type: type, topic: str) -> Any:
        return self.node.create_publisher(msg_type, topic, QOS)

    def spin_until(self, predicate: Callable[[], bool], timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.02)
        return predicate()

    def spin_for(self, seconds: float) -> None:
        self.spin_until(lambda: False, seconds)

    def wait_for_subscribers(self, publisher: Any, count: int = 1, timeout: float = 20.0) -> None:
        assert self.spin_until(lambda: publisher.get_subscription_count() >= count, timeout), "no subscriber"

    def call(self, srv_type: type, name: str, request: Any, timeout: float = 20.0) -> Any:
        client = self.node.create_client(srv_type, name)
        try:
            assert self.spin_until(client.service_is_ready, timeout), f"service {name} did not appear"
            future = client.call_async(request)
            assert self.spin_until(future.done, timeout), f"service {name} did not answer"
            return future.result()
        finally:
            self.node.destroy_client(client)

    def set_parameters(self, node_name: str, values: dict[str, Any], atomic: bool = False) -> list[SetParametersResult]:
        """What `ros2 param set` does: the node's set_parameters(_atomically) service."""
        params: Sequence[ParameterMsg] = [Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
        if atomic:
            req = SetParametersAtomically.Request(parameters=list(params))
            return [self.call(SetParametersAtomically, f"/{node_name}/set_parameters_atomically", req).result]
        req = SetParameters.Request(parameters=list(params))
        return list(self.call(SetParameters, f"/{node_name}/set_parameters", req).results)

    def get_parameters(self, node_name: str, names: list[str]) -> list[Any]:
        res = self.call(GetParameters, f"/{node_name}/get_parameters", GetParameters.Request(names=names))
        return [Parameter.from_parameter_msg(ParameterMsg(name=n, value=v)).value for n, v in zip(names, res.values)]

    def close(self) -> None:
        self.executor.remove_node(self.node)
