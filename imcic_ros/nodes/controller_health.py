"""The controller node's health: its counters, the throttled warnings about its input (dropped,
unpaired, stale states; a second publisher of them or of the commands; sim time without
/clock), the watchdog on what is commanded, and its /diagnostics status once a second."""

from __future__ import annotations

import time
from typing import Any

from imcic_ros.core.measurements import Pairing, StampKey
from imcic_ros.nodes.diagnostics import DIAGNOSTICS_PERIOD_S, Diagnostics

__all__ = ["COUNTERS", "NO_CLOCK_WARNING_S", "SILENCE_CHECK_S", "ControllerHealth"]

#: Every state and wrench received is counted once: taken (states, wrenches) or dropped.
COUNTERS = (
    "states", "wrenches", "steps", "dropped_states", "dropped_wrenches", "stale", "repeated", "restarts",
    "resyncs", "zero_stops", "refused_targets",
)
#: On sim time, states for this long (wall clock) without a /clock: a warning.
NO_CLOCK_WARNING_S = 1.0
#: How often the node looks whether states still come, s (wall clock).
SILENCE_CHECK_S = 0.01
#: The longest wait for the acknowledgement of the zero command after states are lost, s.
LOST_FLUSH_S = 0.2
#: Below this share of paired states (over one diagnostics period) the status is WARN.
PAIRED_SHARE_OK = 0.99


class ControllerHealth:
    """Counters and warnings of `node` (a ControllerNode); `tick` is called by its watch timer."""

    def __init__(self, node: Any, warn: Any) -> None:
        self.node = node
        self.warn = warn
        self.counters = dict.fromkeys(COUNTERS, 0)
        self.diagnostics = Diagnostics(node, f"{node.get_name()}: control loop")
        self._next_report = time.monotonic() + DIAGNOSTICS_PERIOD_S
        self._window = (0, 0)  # pairing's (paired, unpaired) at the last report
        self._latency_sum = 0.0
        self._latency_max = 0.0
        self._latency_n = 0
        self._clock_ns: int | None = None
        self._clock_seen = time.monotonic()
        self._next_intruder_check = 0.0
        #: Why the newest input made no command (what the watchdog names when commands stop).
        self.cause = "no state has come"
        self._wrench_dropped = ("", -float("inf"))  # the newest dropped wrench's reason and time
        #: The other publishers on the command topic (node names), found once a second.
        self.command_intruders: list[str] = []

    def drop(self, counter: str, key: str, text: str) -> None:
        """Count a dropped input and say why (throttled per kind)."""
        self.counters[counter] += 1
        self.cause = text
        if counter == "dropped_wrenches":
            self._wrench_dropped = (text, time.monotonic())
        self.warn(key, text)

    def unpaired(self, pairing: Pairing) -> None:
        """A state (or wrench) that made no measurement: said once a second when states go unpaired."""
        self.cause = f"states unpaired: {pairing.unpaired_reason()}"
        text, when = self._wrench_dropped
        if time.monotonic() - when < 2.0 * self.node.core.settings.state_timeout:
            self.cause += f" (the wrenches are dropped: {text})"
        if pairing.unpaired and self.warn.due("unpaired"):
            self.warn("unpaired", f"{pairing.unpaired} of {pairing.paired + pairing.unpaired} states unpaired so far: "
                                  f"{pairing.unpaired_reason()}")

    def latency(self, seconds: float) -> None:
        """Time from a state's arrival to its command, s (wall clock)."""
        self._latency_sum += seconds
        self._latency_n += 1
        self._latency_max = max(self._latency_max, seconds)

    def age_s(self, key: StampKey) -> float | None:
        """How old a state of stamp `key` is on the node's clock, s; None on sim time before /clock."""
        node = self.node
        if node.sim_clock.active:
            now_ns = node.sim_clock.now_ns()
            if now_ns != self._clock_ns:
                self._clock_ns, self._clock_seen = now_ns, time.monotonic()
            if now_ns is None:
                return None
        else:
            now_ns = node.get_clock().now().nanoseconds
        return (now_ns - (key[0] * 1_000_000_000 + key[1])) * 1e-9

    def clock_s(self) -> float | None:
        """The node's clock, s: sim time on sim time (None before /clock), else the steady clock."""
        node = self.node
        if node.sim_clock.active:
            now_ns = node.sim_clock.now_ns()
            return None if now_ns is None else now_ns * 1e-9
        return time.monotonic()

    def watch(self) -> None:
        """Every SILENCE_CHECK_S (wall clock): the warnings and the /diagnostics status when due,
        the silence of the states said once, and the watchdog (`watch_commands`)."""
        node = self.node
        node.sim_clock.sync()  # the node's clock follows /clock (within this period)
        self.tick()
        self.watch_states()
        self.watch_commands()

    def watch_states(self) -> None:
        """No state for `state_timeout` (wall clock): said once, and the cause the watchdog names."""
        node = self.node
        last = node.last_state_wall
        if last is None or node.silent:
            return
        silence = time.monotonic() - last
        timeout = node.core.settings.state_timeout
        if silence <= timeout:
            return
        node.silent = True
        self.cause = f"no state for {silence:.3f} s"
        if node.sim_clock.active:
            # On sim time the node's clock stands still with the simulator: a pause of the
            # simulation (a loaded machine, a lockstep run waiting) is no lost arm. Said, not acted on.
            node.log.warning(
                f"no state for {silence:.3f} s of wall clock (state_timeout {timeout:g} s): the simulator ended "
                "its run (holding until a reset), stopped, died or stalls; sim time stands still with it"
            )
            return
        node.log.warning(
            f"no state for {silence:.3f} s (state_timeout {timeout:g} s): the arm's driver stopped, died or stalls"
        )

    def watch_commands(self) -> None:
        """While active: no command for `state_timeout` on the node's clock, whatever the cause,
        is zero torque (once, acknowledged) and an ERROR naming the cause; the node's `_control`
        starts the law again from zero torque with the next paired measurement."""
        node = self.node
        if not node.active or node.lost or node.command_clock is None:
            return
        now = self.clock_s()
        timeout = node.core.settings.state_timeout
        if now is None or now - node.command_clock <= timeout:
            return
        node.lost, node.lost_cause = True, self.cause
        node.log.error(
            f"no command for {now - node.command_clock:.3f} s (state_timeout {timeout:g} s): {self.cause}; "
            "zero torque until paired inputs return"
        )
        node.safe_stop("no command", timeout_s=LOST_FLUSH_S)

    def tick(self) -> None:
        now = time.monotonic()
        node = self.node
        if node.sim_clock.active and node.last_state_wall is not None and now - node.last_state_wall < 0.5:
            if now - self._clock_seen > NO_CLOCK_WARNING_S:
                self.warn(
                    "clock",
                    f"use_sim_time is true but no /clock for {now - self._clock_seen:.1f} s while states come: "
                    "no command is checked for staleness; beside a real arm set use_sim_time:=false",
                )
        if now >= self._next_intruder_check:
            self._next_intruder_check = now + DIAGNOSTICS_PERIOD_S
            self._check_for_intruders()
        if now >= self._next_report:
            self._next_report = now + DIAGNOSTICS_PERIOD_S
            self.report()

    def _check_for_intruders(self) -> None:
        """A second publisher of the states or the wrench is a fault; another node publishing
        on the command topic is an ERROR (two controllers drive one arm)."""
        node = self.node
        if node.count_publishers(node.cmd_pub.topic_name) > 1:
            names = self._publishers(node.cmd_pub.topic_name)
            others = [n for n in names if n != node.get_fully_qualified_name()] or names[1:]
            if others != self.command_intruders:
                node.log.error(f"another publisher on {node.cmd_pub.topic_name}: {', '.join(others)}: two "
                               "controllers command one arm; stop the other one")
            self.command_intruders = others
        else:
            self.command_intruders = []
        for sub in (node.state_sub, node.wrench_sub):
            if sub is not None and sub.get_publisher_count() > 1:
                names = self._publishers(sub.topic_name)
                self.warn(
                    f"intruder {sub.topic_name}",
                    f"{len(names)} publishers on {sub.topic_name} ({', '.join(names)}): one driver or simulator "
                    "is expected; the others' messages are taken as the arm's",
                )

    def _publishers(self, topic: str) -> list[str]:
        """The full names of the nodes publishing on `topic`, sorted."""
        infos = self.node.get_publishers_info_by_topic(topic)
        return sorted(f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in infos)

    def report(self) -> None:
        """One /diagnostics status: the counters, the paired share and latency of the last period."""
        node = self.node
        p = node.pairing
        paired, unpaired = p.paired - self._window[0], p.unpaired - self._window[1]
        self._window = (p.paired, p.unpaired)
        share = paired / (paired + unpaired) if paired + unpaired else 1.0
        mean_ms = 1e3 * self._latency_sum / self._latency_n if self._latency_n else 0.0
        max_ms = 1e3 * self._latency_max
        self._latency_sum, self._latency_max, self._latency_n = 0.0, 0.0, 0
        c = self.counters
        if self.command_intruders:
            level, message = "ERROR", (f"another publisher on {node.cmd_pub.topic_name}: "
                                       f"{', '.join(self.command_intruders)}")
        elif node.breach is not None and not node.active:
            level, message = "ERROR", f"stopped by {node.breach.limit}: {node.breach.text}; inactive until activated"
        elif node.lost:
            level, message = "ERROR", f"no command for state_timeout, zero torque commanded: {node.lost_cause}"
        elif node.silent and not node.sim_clock.active:
            level, message = "ERROR", "states lost: no state for state_timeout"
        elif not node.active:
            level, message = "OK", "inactive: answering every state with zero torque"
        elif share < PAIRED_SHARE_OK:
            level, message = "WARN", f"{100 * share:.1f} % of the states paired with a wrench: {p.unpaired_reason()}"
        elif c["stale"] or (node.sim_clock.active and time.monotonic() - self._clock_seen > NO_CLOCK_WARNING_S
                            and node.last_state_wall is not None):
            level, message = "WARN", "stale states or no /clock"
        else:
            level, message = "OK", "controlling"
        values = dict(
            c,
            active=node.active,
            law=node.core.settings.law_name,
            reference_source=node.core.values["reference.source"],
            paired_share=share,
            latency_mean_ms=mean_ms,
            latency_max_ms=max_ms,
            saturated_steps=node.core.saturated_steps,
            faults=node.core.faults,
        )
        if node.breach is not None:
            values.update(breach_limit=node.breach.limit, breach_value=node.breach.value,
                          breach_threshold=node.breach.threshold, breach_t=node.breach.t)
        self.diagnostics.publish(level, message, values)
