"""The recorder's snapshot of the parameters of a run's nodes, written into the bag as each
node's ParameterEvent.

A node announces its parameters on /parameter_events once, when it declares them, usually
before any recorder is matched; so the recorder asks each node of the run (in its own
namespace) for them (what `ros2 param dump` does) and writes the answer as that node's
ParameterEvent with `new_parameters`, as the node itself would have. Later changes arrive as
usual.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
from rcl_interfaces.srv import GetParameters, ListParameters
from rclpy.node import Node

from imcic_ros.interface import CONTROLLER_NODE, SIM_NODE

__all__ = ["SNAPSHOT_NODES", "ParameterSnapshot", "parameter_event"]

#: The nodes whose parameters a run's analysis needs (law, impedance, kinematics, payload),
#: relative: the recorder looks for them in its own namespace.
SNAPSHOT_NODES = (CONTROLLER_NODE, SIM_NODE)


def parameter_event(types: Any, node: str, values: dict[str, Any], stamp_ns: int) -> bytes:
    """`values` (name → rcl_interfaces ParameterValue) as `node`'s ParameterEvent stamped
    `stamp_ns`, in CDR bytes: serialised with the rosbags typestore `types` (plain XCDR1, as on
    the wire), which every bag reader decodes."""
    pv = types.types["rcl_interfaces/msg/ParameterValue"]
    params = [
        types.types["rcl_interfaces/msg/Parameter"](
            name=name,
            value=pv(
                type=v.type,
                bool_value=v.bool_value,
                integer_value=v.integer_value,
                double_value=v.double_value,
                string_value=v.string_value,
                byte_array_value=np.frombuffer(b"".join(v.byte_array_value), dtype=np.uint8),
                bool_array_value=np.array(v.bool_array_value, dtype=bool),
                integer_array_value=np.array(v.integer_array_value, dtype=np.int64),
                double_array_value=np.array(v.double_array_value, dtype=np.float64),
                string_array_value=list(v.string_array_value),
            ),
        )
        for name, v in values.items()
    ]
    sec, nanosec = divmod(stamp_ns, 1_000_000_000)
    event = types.types["rcl_interfaces/msg/ParameterEvent"](
        stamp=types.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec),
        node=node,
        new_parameters=params,
        changed_parameters=[],
        deleted_parameters=[],
    )
    return bytes(types.serialize_cdr(event, "rcl_interfaces/msg/ParameterEvent"))


class ParameterSnapshot:
    """list_parameters → get_parameters of one node, then one ParameterEvent into the bag.

    A request sent before the node's parameter services are matched is lost without a word
    (DDS keeps no request for a reader it has not met), and its answer never comes: on a
    loaded machine a node can be in the graph a good while before its services are. So the
    snapshot asks only once both services are ready, from the recorder's timer (`poll`), and
    asks again when no answer has come within ASK_AGAIN_S.

    `recorder` asks (its clients, its logger); `write` takes the answer (the node's name, name →
    rcl_interfaces ParameterValue) and says whether it went into the bag the snapshot was made
    for."""

    ASK_AGAIN_S = 2.0

    def __init__(self, recorder: Node, node: str, write: Callable[[str, dict[str, Any]], bool]) -> None:
        self.recorder, self.node, self.write = recorder, node, write
        self.lister = recorder.create_client(ListParameters, f"{node}/list_parameters")
        self.getter = recorder.create_client(GetParameters, f"{node}/get_parameters")
        self.names: list[str] = []
        self.asked_at: float | None = None
        self.done = False  # the recorder's timer polls it from now on

    def poll(self) -> None:
        """Ask (again) if due: not asked yet, or no answer for ASK_AGAIN_S."""
        if self.done or (self.asked_at is not None and time.monotonic() - self.asked_at < self.ASK_AGAIN_S):
            return
        if self.lister.service_is_ready() and self.getter.service_is_ready():
            self.asked_at = time.monotonic()
            self.lister.call_async(ListParameters.Request()).add_done_callback(self._listed)

    def _listed(self, future: Any) -> None:
        if self.done:
            return
        self.names = list(future.result().result.names)
        self.getter.call_async(GetParameters.Request(names=self.names)).add_done_callback(self._got)

    def _got(self, future: Any) -> None:
        if self.done:
            return  # an answer to a request asked again
        self.done = True
        if self.write(self.node, dict(zip(self.names, future.result().values))):
            self.recorder.get_logger().info(f"recorded the parameters of {self.node}")
