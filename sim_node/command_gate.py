"""Whose commands the simulator applies (README, "Security"): two finite torques within the
controller's limit, from the controller alone, each the answer to a state the simulator
published (interface.command_label names the source and the answered stamp); and, for the
warnings about the others, who publishes on the command topic. ROS-free: the node hands over
the labels and values of each command it receives, and the graph's publishers."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Literal

from imcic_ros.core.parameters import CONTROLLER_NODE, specs
from imcic_ros.interface import parse_command_label

__all__ = ["MAX_COMMAND", "UNKNOWN_NODE_NAME", "CommandGate", "Verdict", "describe_publishers", "valid_torques"]

Verdict = Literal["apply", "foreign", "stale"]

#: N·m: the largest torque a controller can command (the top of its `effort_limit` range); a
#: command beyond it is no torque but a fault, and applied it would make the world NaN for good.
MAX_COMMAND = float(specs(CONTROLLER_NODE)["effort_limit"].maximum or 0.0)
#: the node name rmw_dds_common gives an endpoint whose participant's graph message (its
#: nodes' names) has not arrived yet: it can come after the endpoint's first messages
UNKNOWN_NODE_NAME = "_NODE_NAME_UNKNOWN_"


def valid_torques(data: Sequence[float], joints: int = 2) -> bool:
    """A command's values are torques: one per joint (the planar arm's two), finite, within
    ±MAX_COMMAND."""
    return len(data) == joints and all(math.isfinite(v) and abs(v) <= MAX_COMMAND for v in data)


class CommandGate:
    """`source`: the full name of the node whose commands are applied ("" : every publisher's)."""

    def __init__(self, source: str) -> None:
        self.source = source
        self.reset()

    def reset(self) -> None:
        """No command in force (after a reset of the world)."""
        self.applied_ns = -1  # the stamp that the command in force answered, ns

    def verdict(self, labels: tuple[str, ...], lockstep: bool, published_ns: int) -> Verdict:
        """`apply`, or why not: `foreign` (not the source's) or `stale` (the answer to an earlier
        state: in lockstep anything but the state just published, `published_ns`; in realtime a
        state older than the one whose command is in force)."""
        if not self.source:
            return "apply"
        parsed = parse_command_label(labels[0]) if labels else None
        if parsed is None or parsed[0] != self.source:
            return "foreign"
        stamp = parsed[1]
        if (lockstep and stamp != published_ns) or (not lockstep and stamp < self.applied_ns):
            return "stale"
        self.applied_ns = stamp
        return "apply"


def describe_publishers(topic: str, infos: Sequence[Any]) -> str:
    """Who publishes on `topic`, by node, for the warnings about foreign commands. A
    publisher's node is known only once its participant's graph message has arrived, which
    can be after its first messages: such a one is said to be not discovered yet."""
    names = sorted(
        "a node not discovered yet" if i.node_name == UNKNOWN_NODE_NAME
        else f"{i.node_namespace.rstrip('/')}/{i.node_name}"
        for i in infos
    )
    return f"publishers on {topic}: {', '.join(names) or 'none left'}"
