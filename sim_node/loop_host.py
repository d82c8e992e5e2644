"""The simulator node as its loops (sim_node.pacing), its reset (sim_node.reset) and its health
report (sim_node.health) see it: what they read, set and call on it. `sim_node.node.SimNode`
is one (mypy checks it where the node hands itself over); the loops import this, not the node,
so that the node can import them."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol

from rclpy.callback_groups import CallbackGroup
from rclpy.clock import Clock
from rclpy.context import Context
from rclpy.subscription import Subscription
from rclpy.timer import Timer

from imcic_ros.core.arm import Pair
from imcic_ros.nodes.log import FastLog, ThrottledWarnings
from imcic_ros.sim.plant import Plant
from imcic_ros.sim.world import World
from sim_node.command_gate import CommandGate
from sim_node.markers import MarkerPublisher
from sim_node.publishing import StatePublisher
from sim_node.stats import RunStats

__all__ = ["LoopHost"]


class LoopHost(Protocol):
    """The run's state and the node's calls that the loops drive."""

    values: dict[str, Any]  # the node's parameters as they stand
    world: World
    plant: Plant
    period: float  # s, one step
    command_timeout: float  # s, wall clock
    out: StatePublisher
    markers: MarkerPublisher
    command_sub: Subscription
    gate: CommandGate
    stats: RunStats
    log: FastLog
    warn: ThrottledWarnings
    signals: list[int]  # SIGINT/SIGTERM noted while the node runs
    command: Pair | None  # latest valid command, N·m
    command_count: int
    command_wall_time: float  # perf_counter of the latest command, s
    reset_pending: bool
    holding: bool
    run_index: int

    @property
    def context(self) -> Context: ...

    def get_name(self) -> str: ...

    def create_timer(
        self,
        timer_period_sec: float,
        callback: Callable[..., Any],
        callback_group: CallbackGroup | None = None,
        clock: Clock | None = None,
        autostart: bool = True,
    ) -> Timer: ...

    def destroy_timer(self, timer: Timer) -> bool: ...

    def ok(self) -> bool: ...

    def finished(self, after: int = 0) -> bool: ...

    def step(self, tau: Pair | None, fresh: bool) -> None: ...

    def publish_state(self) -> None: ...

    def publish_clock(self) -> None: ...

    def write_stats(self) -> None: ...

    def run_head(self) -> dict[str, Any]: ...
