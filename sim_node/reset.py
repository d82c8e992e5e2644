"""The simulator's ~/reset and its hold after a run: a reset asked for through the service is
done between two steps by the loop that steps; with `hold_at_end`, a finished run waits,
publishing nothing, until a reset starts the next one."""

from __future__ import annotations

from typing import TYPE_CHECKING

from imcic_ros.nodes.executor import SPIN_TIMEOUT_S
from sim_node.loop_host import LoopHost

if TYPE_CHECKING:
    from rclpy.executors import Executor

__all__ = ["hold", "reset_if_asked"]


def reset_if_asked(sim: LoopHost) -> bool:
    """Do a reset that ~/reset asked for: the world at its initial state, t = 0 (sim time
    restarts with it), sensors and actuators emptied, no command in force."""
    if not sim.reset_pending:
        return False
    sim.reset_pending = False
    sim.log.info(f"reset at t = {sim.plant.t:.3f} s: back to the initial state, t = 0")
    sim.world.reset()
    sim.command = None
    sim.gate.reset()
    sim.stats.counts["resets"] += 1
    return True


def hold(sim: LoopHost, executor: Executor) -> bool:
    """After a run: publish nothing, answer services and parameters, until ~/reset (True:
    the world is back at t = 0 and the next run's counters start) or shutdown (False).

    The clock goes back to 0 at the reset, before the next run waits for its subscribers:
    every node's time (the recorder's log times, the controller's parameter events) is
    then the new run's from its first moment."""
    sim.log.info(f"run {sim.run_index} ended at t = {sim.plant.t:.3f} s: holding until {sim.get_name()}/reset")
    sim.holding = True
    while not sim.reset_pending and sim.ok():
        executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)
    sim.holding = False
    if not reset_if_asked(sim):
        return False
    sim.run_index += 1
    sim.stats.new_run(sim.run_head())
    sim.command_count = 0
    sim.publish_clock()
    return True
