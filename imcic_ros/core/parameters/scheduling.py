"""The process-scheduling parameters of a node: `thread_priority` and `cpu_dma_latency`.

They are settings of the operating-system process a node runs in, not of the control or the
simulation: `imcic_ros.nodes.scheduling` applies them at start-up, and nothing in-process reads
them. They are declared here, beside the node tables that list them, because those tables are
read below the nodes' layer too (`imcic_ros.core.profiles` writes every parameter of a node into
config/, `merge` checks a parameter file that sets them); this module only declares them and
calls nothing of the operating system.
"""

from __future__ import annotations

from imcic_ros.core.paramspec import ParamSpec

__all__ = ["cpu_dma_latency", "thread_priority"]


def thread_priority(what: str) -> ParamSpec:
    """A node's `thread_priority`: -1 (the default) SCHED_FIFO 50 on a real-time kernel and the
    normal scheduler elsewhere, as ros2_control's controller_manager does; `what` says what it
    means for that node."""
    return ParamSpec(
        name="thread_priority",
        kind="integer",
        default=-1,
        unit="-",
        minimum=-1,
        maximum=99,
        read_only=True,
        description=(
            "-1: SCHED_FIFO 50 on a real-time (PREEMPT_RT) kernel, else the normal scheduler and a warning, "
            "as the controller_manager; 0: the normal scheduler; 1-99: every thread of the process under "
            f"SCHED_FIFO at this priority, set at start-up ({what}); needs root, CAP_SYS_NICE or an rtprio "
            "limit, else a warning and the normal scheduler"
        ),
    )


def cpu_dma_latency(what: str) -> ParamSpec:
    """A node's `cpu_dma_latency`, -1 = leave the machine's power management alone; `what` says
    what it means for that node."""
    return ParamSpec(
        name="cpu_dma_latency",
        kind="integer",
        default=-1,
        unit="us",
        minimum=-1,
        maximum=10000,
        read_only=True,
        description=(
            "-1: the machine's CPU power management as it is; 0-10000: while the process runs, a PM QoS "
            "request on /dev/cpu_dma_latency keeps idle CPUs out of states slower to wake than this "
            f"(0: idle CPUs poll instead of halting, as cyclictest does; {what}); set at start-up; needs "
            "write access to the device (root), else a warning and nothing changed"
        ),
    )
