"""Realtime scheduling of a node's process: every thread under SCHED_FIFO at the node's
`thread_priority`, as ros2_control's controller_manager does with its own `thread_priority`.

Why: at 1 kHz a state must go out, reach the controller, be answered and come back within one
period. Under the normal scheduler any other process of the machine (a build, a test run, a
sweep) takes turns with the two nodes, and on this kind of 2-core VM 14-20 % of the realtime
steps then came without a fresh command while the machine was busy; with both nodes at
SCHED_FIFO 50 it was 0.1-0.7 % on the same busy machine (bench/bench_ros.py reports it against
a bare loop at the same priority). The threads of the DDS middleware matter as much as the
node's own (they receive the messages), so every thread of the process is moved; threads
started later inherit the policy of the thread that starts them.

Linux only lets root, a process with CAP_SYS_NICE, or a user whose rtprio limit allows it
(`ulimit -r`, /etc/security/limits.conf) raise its priority; elsewhere the node says why and
keeps the normal scheduler. SCHED_FIFO threads run before every normal one: a node that spun
at that priority could take a core away from everything else, which Linux bounds (by default
95 % of each second, /proc/sys/kernel/sched_rt_runtime_us).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

__all__ = ["MAX_PRIORITY", "RECEIVE_THREADS", "describe", "schedule_node", "set_thread_priority"]

#: The highest SCHED_FIFO priority on Linux.
MAX_PRIORITY = 99

#: Fast DDS's threads that take messages in from the transports (named so by Fast DDS 2.14:
#: `dds.shm.PORT`, `dds.udp.PORT`; not `dds.shm.wdog`, its watchdog). They run one priority
#: above the node's own threads: among SCHED_FIFO threads of one priority none preempts
#: another, and a message arriving while a callback ran (the joint state after the wrench)
#: would wait for that callback to end before it even reached the executor's queue. Measured
#: with both nodes at 50, 2 × 10 s each: 22 and 22 late steps with these threads at 50, 4 and 8
#: at 51, state-to-command p50 ~530 → ~480 µs.
RECEIVE_THREADS = ("dds.shm.", "dds.udp.")


def _threads() -> list[int]:
    return sorted(int(t) for t in os.listdir("/proc/self/task"))


def _priority_of(tid: int, priority: int) -> int:
    """`priority`, or one more for a middleware receive thread (RECEIVE_THREADS)."""
    if not priority:
        return 0
    try:
        name = Path(f"/proc/self/task/{tid}/comm").read_text().strip()
    except OSError:
        return priority
    receive = name.startswith(RECEIVE_THREADS) and name != "dds.shm.wdog"
    return min(priority + 1, MAX_PRIORITY) if receive else priority


def set_thread_priority(priority: int) -> str | None:
    """Every thread of this process under SCHED_FIFO at `priority` (1..99; the middleware's
    receive threads one above, RECEIVE_THREADS), or back under the normal scheduler
    (SCHED_OTHER) for 0. None when done; otherwise the reason it could not be, and every
    thread is as it was."""
    if not 0 <= priority <= MAX_PRIORITY:
        return f"thread_priority must be 0 (the normal scheduler) or a SCHED_FIFO priority 1..{MAX_PRIORITY}"
    policy = os.SCHED_FIFO if priority else os.SCHED_OTHER
    before: list[tuple[int, int, int]] = []
    try:
        for tid in _threads():
            try:
                old = (tid, os.sched_getscheduler(tid), os.sched_getparam(tid).sched_priority)
                os.sched_setscheduler(tid, policy, os.sched_param(_priority_of(tid, priority)))
            except ProcessLookupError:  # the thread ended meanwhile
                continue
            before.append(old)
    except PermissionError:
        for tid, old_policy, old_priority in before:
            try:
                os.sched_setscheduler(tid, old_policy, os.sched_param(old_priority))
            except (ProcessLookupError, PermissionError):
                pass
        return (
            f"SCHED_FIFO at priority {priority} needs root, CAP_SYS_NICE or an rtprio limit of at least "
            f"{priority} (ulimit -r; /etc/security/limits.conf): running under the normal scheduler"
        )
    return None


def describe() -> str:
    """The scheduling of this thread, e.g. 'SCHED_FIFO 50' or 'SCHED_OTHER'."""
    policy = os.sched_getscheduler(0)
    if policy == os.SCHED_FIFO:
        return f"SCHED_FIFO {os.sched_getparam(0).sched_priority}"
    return {os.SCHED_OTHER: "SCHED_OTHER", os.SCHED_RR: "SCHED_RR", os.SCHED_BATCH: "SCHED_BATCH"}.get(
        policy, f"policy {policy}"
    )


def schedule_node(logger: Any, priority: int) -> str:
    """A node's `thread_priority` at start-up: applied (`set_thread_priority`), said in the
    node's log (info when done, a warning with the reason when not); returns what is in force
    (`describe`). 0 changes nothing and says nothing."""
    if priority:
        why_not = set_thread_priority(priority)
        if why_not is None:
            logger.info(
                f"thread_priority {priority}: every thread of this process under SCHED_FIFO {priority} "
                f"(the middleware's receive threads {min(priority + 1, MAX_PRIORITY)})"
            )
        else:
            logger.warning(f"thread_priority {priority}: {why_not}")
    return describe()
