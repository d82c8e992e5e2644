"""The controller node's health: its counters, the throttled warnings about its input (dropped,
unpaired, stale states; a second publisher of them; sim time without /clock), and its
/diagnostics status once a second."""

from __future__ import annotations

import time
from typing import Any

from imcic_ros.nodes.diagnostics import DIAGNOSTICS_PERIOD_S, Diagnostics
from imcic_ros.nodes.measurements import Pairing, StampKey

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

    def drop(self, counter: str, key: str, text: str) -> None:
        """Count a dropped input and say why (throttled per kind)."""
        self.counters[counter] += 1
        self.warn(key, text)

    def unpaired(self, pairing: Pairing) -> None:
        """A state (or wrench) that made no measurement: said once a second when states go unpaired."""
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

    def watch(self) -> None:
        """Every SILENCE_CHECK_S (wall clock): states lost for `state_timeout` → zero torque,
        once; the warnings and the /diagnostics status when due."""
        node = self.node
        node.sim_clock.sync()  # the node's clock follows /clock (within this period)
        self.tick()
        last = node.last_state_wall
        if last is None or node.silent:
            return
        silence = time.monotonic() - last
        timeout = node.core.settings.state_timeout
        if silence <= timeout:
            return
        node.silent = True
        if node.sim_clock.active:
            # On sim time the node's clock stands still with the simulator: a pause of the
            # simulation (a loaded machine, a lockstep run waiting) is no lost arm. Said, not acted on.
            node.log.warning(
                f"no state for {silence:.3f} s of wall clock (state_timeout {timeout:g} s): the simulator ended "
                "its run (holding until a reset), stopped, died or stalls; sim time stands still with it"
            )
            return
        node.log.warning(
            f"no state for {silence:.3f} s (state_timeout {timeout:g} s): the arm's driver stopped, died or "
            "stalls; zero torque until states return"
        )
        node.lost = True
        node.safe_stop("states lost", timeout_s=LOST_FLUSH_S)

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
        """A second publisher of the states or the wrench is a fault."""
        node = self.node
        for sub in (node.state_sub, node.wrench_sub):
            if sub is not None and sub.get_publisher_count() > 1:
                infos = node.get_publishers_info_by_topic(sub.topic_name)
                names = sorted(f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in infos)
                self.warn(
                    f"intruder {sub.topic_name}",
                    f"{len(names)} publishers on {sub.topic_name} ({', '.join(names)}): one driver or simulator "
                    "is expected; the others' messages are taken as the arm's",
                )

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
        if node.silent:
            level, message = "ERROR", "states lost: no state for state_timeout, zero torque commanded"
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
        self.diagnostics.publish(level, message, values)
