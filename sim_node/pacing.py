"""How the simulator runs (the node's help says what each mode does): it waits for its
readers, steps until the run's end, lets the readers take the last states, writes the stats and,
with `hold_at_end`, holds until a reset starts the next run. It steps in one of two loops:

- lockstep: state k is published, then step k+1 is integrated once the command answering it
  has arrived; the callbacks run in this loop, between the steps;
- realtime: a wall-clock loop at `rate_hz` with the latest command held; the callbacks run in
  a thread of their own, and this loop only keeps time, steps and publishes. A loop more than a
  period late starts its schedule again from now; on `clock` wall (the states stamped with the
  wall clock, as a driver stamps them) the periods it missed pass first, unpublished, with the
  command held and up to the run's last step, so that the arm's time stays the stamps' time.
"""

from __future__ import annotations

import json
import threading
import time
from typing import TYPE_CHECKING, Any

import rclpy

from imcic_ros.nodes.dds import unacknowledged
from imcic_ros.nodes.executor import SPIN_TIMEOUT_S, spin_for
from sim_node.loop_host import LoopHost
from sim_node.reset import hold, reset_if_asked

if TYPE_CHECKING:
    from rclpy.executors import Executor

__all__ = ["FLUSH_TIMEOUT_S", "REPORT_PERIOD_S", "run_all", "run_lockstep", "run_realtime"]

REPORT_PERIOD_S = 60.0  # realtime: the loop's health is logged this often (wall clock)
FLUSH_TIMEOUT_S = 5.0  # longest wait for the readers' acknowledgements at the end of a run


def run_all(sim: LoopHost, executor: Executor) -> None:
    """Run after run (one without `hold_at_end`) until a stop."""
    while _wait_for_subscribers(sim, executor):
        if sim.values["mode"] == "lockstep":
            run_lockstep(sim, executor)
        else:
            run_realtime(sim, executor)
        if not sim.finished():
            return  # stopped
        _flush(sim)
        sim.write_stats()
        if not sim.values["hold_at_end"] or not hold(sim, executor):
            return


def _wait_for_subscribers(sim: LoopHost, executor: Executor) -> bool:
    """Spin until /joint_states and /ft_sensor/wrench each have `wait_for_subscribers`
    readers matched; False if shut down first. Both topics: discovery matches each endpoint
    on its own, and a controller whose wrench subscription is not matched yet would miss
    the first states."""
    wanted = int(sim.values["wait_for_subscribers"])
    sensors = sim.out.sensor_publishers
    while sim.ok() and min(p.get_subscription_count() for p in sensors) < wanted:
        topics = " and ".join(p.topic_name for p in sensors)
        sim.warn("subscribers", f"waiting for {wanted} subscriber(s) of {topics}")
        executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)
    return sim.ok()


def _flush(sim: LoopHost) -> None:
    """At the end of a run, wait until every reader has the last states, or FLUSH_TIMEOUT_S
    in all (nodes.dds.unacknowledged)."""
    publishers = [*sim.out.publishers, sim.markers.publisher]
    for pub in unacknowledged(publishers, FLUSH_TIMEOUT_S, sim.ok):
        sim.warn(f"flush {pub.topic_name}", f"{pub.topic_name}: not every reader acknowledged the last states")


def run_lockstep(sim: LoopHost, executor: Executor) -> None:
    """Publish a state, wait for the command answering it, step; until the run's end, a stop
    or a reset (which starts it again at state 0)."""
    waiting_for_controller = True
    while sim.ok():
        sim.publish_state()
        if sim.finished():
            return
        seen = sim.command_count
        deadline = time.perf_counter() + sim.command_timeout
        # A constant timeout keeps rclpy's executor working through every ready entity
        # (a new timeout each call restarts it at the first one, and the parameter
        # services would starve behind the command subscription). The context is asked
        # at every 8th turn only (~5 µs a call, several turns a step); a signal at each.
        turns = 0
        while (
            sim.command_count == seen
            and not sim.reset_pending
            and not sim.signals
            and (turns % 8 or rclpy.ok(context=sim.context))
            and time.perf_counter() < deadline
        ):
            executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)
            turns += 1
        if sim.command_count == seen and not sim.ok():
            # Stopped while waiting: no step without the command. (Composed, one signal
            # stops the controller as well, and its answer will not come: a zero-torque
            # step here would put a last state that no law made into the bag.)
            return
        if reset_if_asked(sim):
            waiting_for_controller = True  # state 0 again, and again until answered
            continue
        if sim.command_count != seen:
            waiting_for_controller = False
            sim.step(sim.command, True)
        elif waiting_for_controller:
            sim.warn("waiting", f"lockstep: waiting for a controller on {sim.command_sub.topic_name}")
        else:
            # Zero torque first, then say so: no log call, however quick (FastLog; rclpy's own
            # logger can take a tenth of a second for a first call), comes before the safe torque.
            sim.stats.command_loss(time.perf_counter(), sim.command_wall_time)
            sim.step(None, False)
            sim.warn("timeout", f"lockstep: no command for {sim.command_timeout:g} s: stepping with zero torque")


def run_realtime(sim: LoopHost, executor: Executor) -> None:
    """The realtime loop until the run's end or a stop, the callbacks in a thread of their own."""
    stop = threading.Event()
    spinner = threading.Thread(target=_spin, args=(sim, executor, stop), daemon=True)
    spinner.start()
    try:
        _realtime_loop(sim)
    finally:
        stop.set()  # the node is destroyed after this: the spinner must be gone first
        spinner.join(timeout=2.0)


def _realtime_loop(sim: LoopHost) -> None:
    seen = sim.command_count
    next_tick = time.perf_counter()
    last_tick = None
    report_at, minute = next_tick + REPORT_PERIOD_S, 0
    since: dict[str, int] = {}
    while sim.ok():
        if next_tick >= report_at:
            minute += 1
            sim.log.info(f"realtime minute {minute} " + json.dumps(sim.stats.minute(since)))
            report_at += REPORT_PERIOD_S
        reset_if_asked(sim)
        sim.publish_state()
        if sim.finished():
            return
        next_tick += sim.period
        remaining = next_tick - time.perf_counter()
        if remaining > 0.0:
            time.sleep(remaining)
        elif remaining < -sim.period:
            # More than a period behind: start the schedule again from now rather than
            # publish a burst of states faster than rate_hz, which no controller can follow.
            sim.stats.counts["overruns"] += 1
            if sim.out.wall:
                # On the wall clock the arm does not wait for its driver: the periods missed
                # pass with the command held (zero once stale), unpublished, so that the states'
                # wall-clock stamps stay the arm's own time.
                missed = int(-remaining / sim.period)
                _pass_unpublished(sim, missed)
                next_tick += missed * sim.period
            else:
                next_tick = time.perf_counter()
        now = time.perf_counter()
        if last_tick is not None:
            sim.stats.periods.add(now - last_tick)
        last_tick = now
        count = sim.command_count
        fresh, seen = count != seen, count
        command, stale = _held_command(sim, now)
        lost = stale and command is not None
        if lost:
            sim.stats.command_loss(now, sim.command_wall_time)
        sim.step(None if stale else command, fresh)
        if lost:  # after the step, as in lockstep
            sim.warn("timeout", f"realtime: no command for {sim.command_timeout:g} s: applying zero torque")


def _held_command(sim: LoopHost, now: float) -> tuple[Any, bool]:
    """The latest command, and whether it is stale at `now` (none yet, or older than
    `command_timeout`): a stale one is not applied, zero torque is."""
    command = sim.command
    return command, command is None or now - sim.command_wall_time > sim.command_timeout


def _pass_unpublished(sim: LoopHost, periods: int) -> None:
    """`periods` steps with the latest command as it stands (no fresh one), zero torque once it
    is stale, and no state published; never the run's last step, whose state is published."""
    for _ in range(periods):
        if sim.finished(after=1):
            return
        command, stale = _held_command(sim, time.perf_counter())
        sim.step(None if stale else command, False)


def _spin(sim: LoopHost, executor: Executor, stop: threading.Event) -> None:
    try:
        while not stop.is_set() and sim.ok():
            spin_for(executor)
    except Exception:
        return
