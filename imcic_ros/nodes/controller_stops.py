"""The controller's zero-torque stops: the safe stop (zero, acknowledged by its readers), the
guard's stop (zero, inactive until activated, the reason said), and the stop at exit."""

from __future__ import annotations

from typing import Any

import rclpy

from imcic_ros.core.safety import Breach
from imcic_ros.nodes.dds import unacknowledged

__all__ = ["FLUSH_TIMEOUT_S", "close", "safe_stop", "stop_for"]

#: Longest wait for the readers' acknowledgement of a zero command or of the last answers, s.
FLUSH_TIMEOUT_S = 2.0
ZERO = (0.0, 0.0)


def _ok(node: Any) -> Any:
    return lambda: bool(rclpy.ok(context=node.context))


def safe_stop(node: Any, why: str, timeout_s: float = FLUSH_TIMEOUT_S) -> None:
    """Command [0, 0] (answering the last state) and wait until its readers have it, unless the
    last command was already zero."""
    if not node._commanded:
        return
    node._publish_command(node._last_key or (0, 0), ZERO)
    node._commanded = False
    node.counters["zero_stops"] += 1
    late = unacknowledged([node.cmd_pub], timeout_s, _ok(node))
    node.log.info(f"{why}: commanded zero torque" + (" (not acknowledged by every reader)" if late else ""))


def stop_for(node: Any, breach: Breach) -> None:
    """The guard stopped the law: zero torque went out with this step; say why, and go inactive
    (the zero again, acknowledged) until someone activates the node again."""
    node.breach = breach
    node.log.error(f"stopped by {breach.limit} at {breach.t:.3f} s: {breach.text}; zero torque, inactive "
                   "until `ros2 lifecycle set /imcic_controller activate`")
    node._commanded = True  # the deactivation's safe stop sends the zero again and waits for it
    node.trigger_deactivate()
    node.health.report()  # the reason on /diagnostics now, not at the next second


def close(node: Any) -> None:
    """At exit (SIGINT, SIGTERM, the end of a composition): zero torque, then wait
    (FLUSH_TIMEOUT_S at most) until the readers have every answer, then log the counters."""
    node.active = False
    node.safe_stop("stopping")
    for pub in unacknowledged([node.cmd_pub, node.ref_pub, node.sigma_pub], FLUSH_TIMEOUT_S, _ok(node)):
        node.log.warning(f"{pub.topic_name}: not every reader acknowledged the last answers")
    c = dict(node.counters, saturated_steps=node.core.saturated_steps, faults=node.core.faults)
    node.log.info("stats " + " ".join(f"{k}={v}" for k, v in c.items()))
    node.trace.save()
