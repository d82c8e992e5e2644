"""The simulator's /diagnostics: one status, "imcic_sim: simulation", once a second of wall
time in either mode, from its run's counters (sim_node.stats.RunStats.health says what each
level means). The timer runs wherever the simulator's callbacks run: between the lockstep
steps, or in the realtime loop's callback thread."""

from __future__ import annotations

import time

from rclpy.clock import Clock, ClockType

from imcic_ros.nodes.diagnostics import DIAGNOSTICS_PERIOD_S, Diagnostics
from sim_node.loop_host import LoopHost

__all__ = ["SimHealth"]


class SimHealth:
    """Publishes the health of `sim` every DIAGNOSTICS_PERIOD_S (steady clock)."""

    def __init__(self, sim: LoopHost) -> None:
        self.sim = sim
        self.diagnostics = Diagnostics(sim, f"{sim.get_name()}: simulation")
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.timer = sim.create_timer(DIAGNOSTICS_PERIOD_S, self.report, clock=self._steady)

    def report(self) -> None:
        sim = self.sim
        health = sim.stats.health(
            commanded=sim.command_count > 0,
            command_age=time.perf_counter() - sim.command_wall_time,
            timeout=sim.command_timeout,
            running=not sim.holding,
        )
        values = {
            "mode": sim.values["mode"],
            "clock": sim.values["clock"],
            "sim_time_s": sim.plant.t,
            **health.values,
        }
        self.diagnostics.publish(health.level, health.message, values)

    def destroy(self) -> None:
        self.sim.destroy_timer(self.timer)
        self.diagnostics.destroy()
