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

A node's `cpu_dma_latency` (hold_cpu_latency) is the other half of a realtime set-up: a PM QoS
request on /dev/cpu_dma_latency, as cyclictest makes by default, that keeps idle CPUs out of
states slower to wake than the given number of µs. A step wakes four threads in turn (the
controller's middleware receive thread, its executor, then the simulator's two), and on this
project's VMs an idle virtual CPU halts (cpuidle haltpoll with no halt polling) and takes a trip
through the hypervisor to wake: 0 keeps it polling instead (each idle core then reads 100 % busy
to the host). Measured with both nodes at SCHED_FIFO 50, 8 interleaved pairs of 20 s runs on one
noisy machine (bench/bench_ros.py, the request held by a process beside them): late steps
0.13 / 0.45 / 22.80 % (min / median / max) without, 0.11 / 0.18 / 1.02 % with it held at 0;
state-to-command p50 210-445 µs without, 241-365 µs with.
"""

from __future__ import annotations

import os
import struct
from pathlib import Path
from typing import Any

__all__ = [
    "CPU_DMA_LATENCY",
    "MAX_CPU_LATENCY_US",
    "MAX_PRIORITY",
    "RECEIVE_THREADS",
    "cpu_latency_in_force",
    "describe",
    "has_realtime_kernel",
    "hold_cpu_latency",
    "release_cpu_latency",
    "schedule_node",
    "set_thread_priority",
]

#: The highest SCHED_FIFO priority on Linux.
MAX_PRIORITY = 99
#: What `thread_priority` -1 asks for on a real-time kernel: the controller_manager's default.
AUTO_PRIORITY = 50

#: Fast DDS's threads that take messages in from the transports (named so by Fast DDS 2.14:
#: `dds.shm.PORT`, `dds.udp.PORT`; not `dds.shm.wdog`, its watchdog). They run one priority
#: above the node's own threads: among SCHED_FIFO threads of one priority none preempts
#: another, and a message arriving while a callback ran (the joint state after the wrench)
#: would wait for that callback to end before it even reached the executor's queue. Measured
#: with both nodes at 50, 2 × 10 s each: 22 and 22 late steps with these threads at 50, 4 and 8
#: at 51, state-to-command p50 ~530 → ~480 µs.
RECEIVE_THREADS = ("dds.shm.", "dds.udp.")

#: The kernel's PM QoS device for the CPUs' wake-up latency (Documentation/power/pm_qos_interface.rst):
#: a request holds while its file is open and goes with it, at close or at the process's end,
#: SIGKILL included.
CPU_DMA_LATENCY = Path("/dev/cpu_dma_latency")

#: The largest `cpu_dma_latency` a node takes, µs (10 ms: ten periods of the 1 kHz loop).
MAX_CPU_LATENCY_US = 10_000

#: This process's request: (fd, µs), held to the process's end (one per process: the nodes
#: composed in one process share it, at the lowest latency any of them asked for).
_held: tuple[int, int] | None = None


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


def hold_cpu_latency(us: int, device: Path = CPU_DMA_LATENCY) -> str | None:
    """Hold a PM QoS request for a CPU wake-up latency of at most `us` µs (0..MAX_CPU_LATENCY_US)
    until this process ends: None when held; otherwise the reason it could not be, and nothing
    is held that was not before. A process holds one request: a second call lowers it, never
    raises it (the nodes composed in one process each ask)."""
    global _held
    if not 0 <= us <= MAX_CPU_LATENCY_US:
        return f"cpu_dma_latency must be -1 (leave it) or 0..{MAX_CPU_LATENCY_US} µs"
    if _held is not None and _held[1] <= us:
        return None
    value = struct.pack("=i", us)  # the device takes a native s32 (or a hex string)
    try:
        if _held is not None:
            os.write(_held[0], value)
            _held = (_held[0], us)
            return None
        fd = os.open(device, os.O_WRONLY | os.O_CLOEXEC)
        try:
            os.write(fd, value)
        except OSError:
            os.close(fd)
            raise
    except OSError as e:
        return (
            f"a CPU wake-up latency of {us} µs needs write access to {device} (root, or a udev rule "
            f"giving it to the user): {e.strerror or e}; the machine's power management is as it was"
        )
    _held = (fd, us)
    return None


def release_cpu_latency() -> None:
    """Drop this process's request (hold_cpu_latency), if it holds one: for a benchmark or a
    test that holds one for a while; a node keeps its request to the end of its process."""
    global _held
    if _held is not None:
        fd, _held = _held[0], None
        os.close(fd)


def cpu_latency_in_force(device: Path = CPU_DMA_LATENCY) -> int | None:
    """The CPU wake-up latency the kernel holds the machine to now (µs; the lowest request of
    every process, 2,000,000,000 for none), or None where the device cannot be read."""
    try:
        with open(device, "rb") as f:
            data = f.read(4)
    except OSError:
        return None
    return struct.unpack("=i", data)[0] if len(data) == 4 else None


def describe() -> str:
    """The scheduling of this thread, e.g. 'SCHED_FIFO 50' or 'SCHED_OTHER'."""
    policy = os.sched_getscheduler(0)
    if policy == os.SCHED_FIFO:
        return f"SCHED_FIFO {os.sched_getparam(0).sched_priority}"
    return {os.SCHED_OTHER: "SCHED_OTHER", os.SCHED_RR: "SCHED_RR", os.SCHED_BATCH: "SCHED_BATCH"}.get(
        policy, f"policy {policy}"
    )


def has_realtime_kernel(flag: Path = Path("/sys/kernel/realtime")) -> bool:
    """True on a PREEMPT_RT kernel (its /sys/kernel/realtime reads 1), as ros2_control's
    realtime_tools decides."""
    try:
        return flag.read_text().strip() == "1"
    except OSError:
        return False


def schedule_node(logger: Any, priority: int, cpu_latency_us: int = -1) -> str:
    """A node's `thread_priority` and `cpu_dma_latency` at start-up: applied
    (`set_thread_priority`, `hold_cpu_latency`), said in the node's log (info when done, a
    warning with the reason when not); returns the scheduling in force (`describe`).
    `thread_priority` -1 is the controller_manager's rule: SCHED_FIFO AUTO_PRIORITY on a
    real-time kernel, else the normal scheduler and a warning that says so; 0 and
    `cpu_dma_latency` -1 change nothing and say nothing."""
    if priority < 0:
        if has_realtime_kernel():
            priority = AUTO_PRIORITY
        else:
            priority = 0
            logger.warning(
                "no real-time kernel on this machine (/sys/kernel/realtime): the normal scheduler, as the "
                f"controller_manager does; thread_priority 1-{MAX_PRIORITY} asks for SCHED_FIFO all the same"
            )
    if cpu_latency_us >= 0:
        why_not = hold_cpu_latency(cpu_latency_us)
        if why_not is None:
            logger.info(
                f"cpu_dma_latency {cpu_latency_us}: idle CPUs held to a wake-up latency of at most "
                f"{cpu_latency_us} µs while this process runs"
            )
        else:
            logger.warning(f"cpu_dma_latency {cpu_latency_us}: {why_not}")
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
