"""The runner following a run of a `Session` through the real nodes: it applies the scheduled
changes as sim time passes them, moves the progress bar on and waits for the controller's
answer to the last state.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from imcic_ros.core.sim_time import NS_PER_S
from imcic_ros.errors import RunError
from imcic_ros.experiment.changes import AppliedChange, Change, ChangeRefusedError
from imcic_ros.experiment.monitor import POLL_S, Monitor
from imcic_ros.experiment.processes import Process

__all__ = [
    "ANSWER_TIMEOUT_S",
    "CALL_TIMEOUT_S",
    "follow",
    "progress_bar",
    "wait_for_last_answer",
]

CALL_TIMEOUT_S = 20.0  # longest wait for a set_parameters answer, wall clock
ANSWER_TIMEOUT_S = 10.0  # longest wait for the controller's answer to the last state, wall clock


def progress_bar(duration: float, enabled: bool) -> Any:
    """A tqdm bar of the sim time of a run of `duration` s on stderr (None unless `enabled`),
    which `follow` moves on."""
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(
        total=duration,
        desc="sim time",
        unit="s",
        file=sys.stderr,
        bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.2f}/{total:.2f} s [{elapsed}<{remaining}]",
    )


def wait_for_last_answer(monitor: Monitor, controller: Process, duration: float) -> None:
    """Spin until the controller has answered the simulator's last state (its reference of
    t = duration is out), or up to ANSWER_TIMEOUT_S: on a loaded machine the controller may
    still be working on it when the simulator has gone, and the bag would lose that sample."""
    last_ns = round(duration * NS_PER_S) - NS_PER_S // 20_000  # half a period at 10 kHz: no rounding trap
    end = time.monotonic() + ANSWER_TIMEOUT_S
    while monitor.answered_ns < last_ns and time.monotonic() < end and controller.popen.poll() is None:
        monitor.spin()


def follow(
    monitor: Monitor,
    procs: Mapping[str, Process],
    schedule: Sequence[Change],
    applied: list[AppliedChange],
    duration: float,
    deadline: float,
    bar: Any,
    ended: Callable[[], bool] | None = None,
) -> None:
    """Spin until the run has ended (`ended()`; by default: the simulator has exited),
    applying `schedule` as sim time passes each change."""
    pending = list(schedule)
    inflight: tuple[Change, Any, float] | None = None  # change, future, wall time sent
    shown = 0.0
    sim = procs["sim"]
    sim_may_exit = ended is None
    if ended is None:

        def ended() -> bool:
            return sim.popen.poll() is not None

    def settle_call() -> None:
        nonlocal inflight
        if inflight is None or not inflight[1].done():
            return
        change, future, _ = inflight
        inflight = None
        results = list(future.result().results)
        refused = {
            name: r.reason or "refused without a reason" for name, r in zip(change.params, results) if not r.successful
        }
        if refused:
            raise ChangeRefusedError(change, refused)
        applied.append(AppliedChange(change, monitor.sim_time if monitor.sim_time is not None else change.t))

    while not ended():
        monitor.spin()
        now = monitor.sim_time
        if (now is not None and now > 0.0) or monitor.run_started:
            monitor.close_gate()
        if bar is not None and now is not None and now - shown >= 0.01:
            bar.update(min(now, duration) - shown)
            shown = min(now, duration)
        settle_call()
        if inflight is None and pending and now is not None and now >= pending[0].t:
            future = monitor.call(pending[0])
            if future is not None:
                inflight = (pending.pop(0), future, time.monotonic())
        if inflight is not None and time.monotonic() - inflight[2] > CALL_TIMEOUT_S:
            late = inflight[0]
            raise RunError(f"{monitor.node_name(late.node)} did not answer the change at t = {late.t:g} s")
        for p in procs.values():
            if (p is not sim or not sim_may_exit) and p.popen.poll() is not None:
                raise RunError(p.exit_message(f"while the run was at t = {now or 0.0:.3f} s"))
        if time.monotonic() > deadline:
            raise RunError(
                f"the run did not end within its timeout (sim time {now or 0.0:.3f} of {duration:g} s); "
                f"logs in {sim.log.parent}"
            )
        time.sleep(POLL_S)

    # A call sent just before the end may still be answered.
    end = time.monotonic() + 1.0
    while inflight is not None and time.monotonic() < end:
        monitor.spin()
        settle_call()
    if sim.popen.poll() not in (None, 0):
        raise RunError(sim.exit_message("before the end of the run"))
    if bar is not None:
        bar.update(duration - shown)
    if inflight is not None or pending:
        missed = ", ".join(f"t = {c.t:g} s" for c in ([inflight[0]] if inflight else []) + pending)
        raise RunError(f"the run ended before the change(s) at {missed} could be applied")
