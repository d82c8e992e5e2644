"""Long realtime runs of the nodes with their memory watched: sim_node at 1 kHz with
controller_node for some minutes, the resident set size of each node sampled from /proc, and
the simulator's minute reports (`realtime minute N {json}` in its log: fresh-command share,
late steps, overruns, state-to-command latency of that minute alone) read back.

The realtime set-up of the nodes is the benchmarks' too: PB-IC at the gains tuned for one period
of delay (`REALTIME_LAW`: the proposed law diverges under realtime's delay), both nodes at
`thread_priority` REALTIME_PRIORITY and `cpu_dma_latency` REALTIME_CPU_LATENCY
(imcic_ros.nodes.scheduling). The node executables are the console scripts of this interpreter's
environment, so that each sampled PID is the node's own process.
"""

from __future__ import annotations

import json
import re
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from imcic_ros.experiment.domains import reserved_domain
from imcic_ros.experiment.executables import node_environment
from imcic_ros.experiment.processes import start, stop

__all__ = [
    "MINUTE_PREFIX",
    "REALTIME_CPU_LATENCY",
    "REALTIME_LAW",
    "REALTIME_PRIORITY",
    "realtime_args",
    "rss_mb",
    "soak_realtime",
]

BIN = Path(sys.prefix) / "bin"
REALTIME_LAW = ["-p", "law:=pb_ic", "-p", "pb_ic.kp:=[4900.0, 4900.0]", "-p", "pb_ic.kv:=[98.0, 98.0]"]
#: The nodes' thread_priority in the realtime runs (SCHED_FIFO; imcic_ros.nodes.scheduling).
REALTIME_PRIORITY = 50
#: Their cpu_dma_latency, µs (0: idle CPUs poll rather than halt; imcic_ros.nodes.scheduling).
REALTIME_CPU_LATENCY = 0
#: What the simulator's minute reports start with in its log.
MINUTE_PREFIX = "realtime minute "


def realtime_args(priority: int = REALTIME_PRIORITY, cpu_latency: int = REALTIME_CPU_LATENCY) -> list[str]:
    """The ROS arguments of a node's realtime set-up: its thread_priority and cpu_dma_latency."""
    return ["-p", f"thread_priority:={priority}", "-p", f"cpu_dma_latency:={cpu_latency}"]


def rss_mb(pid: int) -> float | None:
    """Resident set size of process `pid`, MB (None once it is gone)."""
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    m = re.search(r"^VmRSS:\s+(\d+) kB", text, re.MULTILINE)
    return int(m.group(1)) / 1024 if m else None


def soak_realtime(minutes: float, sample_s: float) -> dict[str, Any]:
    """A realtime run of `minutes` on a ROS domain of its own, its processes stopped by PID:
    {"samples": [(t s, sim RSS MB, controller RSS MB) every `sample_s`], "minutes": the
    simulator's minute reports, "stats": its stats at the end}."""
    duration = 60.0 * minutes
    with tempfile.TemporaryDirectory(prefix="soak-rt-") as tmp_, reserved_domain(None) as domain:
        tmp = Path(tmp_)
        env = node_environment(domain, tmp)
        stats = tmp / "stats.json"
        set_up = realtime_args()
        ctl = start("controller", [str(BIN / "controller_node"), "--ros-args", *REALTIME_LAW, *set_up], env, tmp)
        sim = start(
            "sim",
            [
                str(BIN / "sim_node"),
                "--ros-args",
                "-p",
                "mode:=realtime",
                "-p",
                f"duration:={duration}",
                "-p",
                f"stats_file:={stats}",
                *set_up,
            ],
            env,
            tmp,
        )
        samples: list[tuple[float, float | None, float | None]] = []
        try:
            began = time.monotonic()
            while sim.popen.poll() is None and time.monotonic() - began < duration + 120.0:
                samples.append((time.monotonic() - began, rss_mb(sim.popen.pid), rss_mb(ctl.popen.pid)))
                deadline = time.monotonic() + sample_s
                while sim.popen.poll() is None and time.monotonic() < deadline:
                    time.sleep(0.2)
        finally:
            stop([sim, ctl])
        log = sim.log.read_text(errors="replace")
        reports = [
            json.loads(line.split(MINUTE_PREFIX, 1)[1].split(" ", 1)[1])
            for line in log.splitlines()
            if MINUTE_PREFIX in line
        ]
        return {"samples": samples, "minutes": reports, "stats": json.loads(stats.read_text())}
