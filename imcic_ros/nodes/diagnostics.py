"""Health while a node runs: diagnostic_msgs/msg/DiagnosticArray on /diagnostics at 1 Hz (the
topic that rqt_robot_monitor, the diagnostic_aggregator and Foxglove read), one status per node.

Levels: OK; WARN when states are stale or go unpaired, or sim time has no /clock; ERROR when
states are lost (none for `state_timeout` while the node wants them).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

__all__ = ["DIAGNOSTICS", "DIAGNOSTICS_PERIOD_S", "LEVELS", "Diagnostics"]

#: The standard topic, absolute: one monitor reads every node's.
DIAGNOSTICS = "/diagnostics"
DIAGNOSTICS_PERIOD_S = 1.0
#: Level name → DiagnosticStatus level byte.
LEVELS: dict[str, bytes] = {
    "OK": DiagnosticStatus.OK,
    "WARN": DiagnosticStatus.WARN,
    "ERROR": DiagnosticStatus.ERROR,
    "STALE": DiagnosticStatus.STALE,
}


def _text(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


class Diagnostics:
    """The /diagnostics publisher of one node; `publish` sends one status, stamped on the
    node's clock."""

    def __init__(self, node: Any, name: str) -> None:
        self._node = node
        self.name = name  # e.g. "imcic_controller: control loop"
        self._pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS, 10)

    def publish(self, level: str, message: str, values: Mapping[str, Any]) -> DiagnosticArray:
        status = DiagnosticStatus()
        status.level = LEVELS[level]
        status.name = self.name
        status.message = message
        status.hardware_id = self._node.get_fully_qualified_name()
        status.values = [KeyValue(key=k, value=_text(v)) for k, v in values.items()]
        msg = DiagnosticArray()
        msg.header.stamp = self._node.get_clock().now().to_msg()
        msg.status = [status]
        self._pub.publish(msg)
        return msg

    def destroy(self) -> None:
        self._node.destroy_publisher(self._pub)
