"""Whose commands the simulator applies (README, "Security"): the controller's alone, each the
answer to a state the simulator published (interface.command_label names the source and the
answered stamp). ROS-free: the node hands over the labels of each command it receives."""

from __future__ import annotations

from typing import Literal

from imcic_ros.interface import parse_command_label

__all__ = ["CommandGate", "Verdict"]

Verdict = Literal["apply", "foreign", "stale"]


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
