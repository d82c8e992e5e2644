"""`thread_priority` (imcic_ros.nodes.scheduling): every thread of a node's process under
SCHED_FIFO, or a clear warning and the normal scheduler where the OS does not allow it.

The scheduling is changed in child processes only, never in the test process."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from ros_probe import exe

#: Reports the policy of every thread of a process that starts two threads, sets
#: thread_priority argv[1], starts a third, then goes back to 0.
_CHILD = """
import json, os, sys, threading
from imcic_ros.nodes.scheduling import set_thread_priority
def policies():
    return sorted({(os.sched_getscheduler(int(t)), os.sched_getparam(int(t)).sched_priority)
                   for t in os.listdir("/proc/self/task")})
stop = threading.Event()
early = [threading.Thread(target=stop.wait) for _ in range(2)]
for t in early: t.start()
why = set_thread_priority(int(sys.argv[1]))
late = threading.Thread(target=stop.wait); late.start()
during = policies()
back = set_thread_priority(0)
after = policies()
stop.set()
print(json.dumps({"why": why, "during": during, "back": back, "after": after}))
"""

FIFO, OTHER = os.SCHED_FIFO, os.SCHED_OTHER
NO_SYS_NICE = ["setpriv", "--bounding-set", "-sys_nice", "--inh-caps", "-sys_nice"]


def _child(priority: int, prefix: list[str] | None = None) -> dict[str, Any]:
    out = subprocess.run(
        [*(prefix or []), sys.executable, "-c", _CHILD, str(priority)],
        capture_output=True,
        text=True,
        timeout=30,
        check=True,
    )
    return dict(json.loads(out.stdout))


def _fifo_allowed() -> bool:
    probe = "import os; os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))"
    return subprocess.run([sys.executable, "-c", probe], capture_output=True).returncode == 0


needs_fifo = pytest.mark.skipif(
    not _fifo_allowed(), reason="this user may not use SCHED_FIFO (needs root, CAP_SYS_NICE or ulimit -r)"
)
needs_setpriv = pytest.mark.skipif(
    shutil.which("setpriv") is None or os.geteuid() != 0, reason="needs root and setpriv to drop CAP_SYS_NICE"
)


@needs_fifo
def test_thread_priority_moves_every_thread_and_those_started_later_then_back() -> None:
    r = _child(20)
    assert r["why"] is None and r["back"] is None
    assert r["during"] == [[FIFO, 20]], "every thread, the one started afterwards too"
    assert r["after"] == [[OTHER, 0]]


@needs_setpriv
def test_without_the_right_the_priority_is_refused_with_its_reason_and_nothing_changes() -> None:
    r = _child(20, NO_SYS_NICE)
    assert "needs root, CAP_SYS_NICE or an rtprio limit" in r["why"]
    assert r["during"] == [[OTHER, 0]], "no thread left half-moved"


def test_a_priority_outside_0_to_99_is_refused() -> None:
    r = _child(100)
    assert "0 (the normal scheduler) or a SCHED_FIFO priority 1..99" in r["why"]
    assert r["during"] == [[OTHER, 0]]


def _policies(pid: int) -> set[tuple[int, int]]:
    return {
        (os.sched_getscheduler(int(t)), os.sched_getparam(int(t)).sched_priority)
        for t in os.listdir(f"/proc/{pid}/task")
    }


def _policies_by_name(pid: int) -> dict[str, tuple[int, int]]:
    """Thread name → (policy, priority); names shared by several threads must agree."""
    out: dict[str, set[tuple[int, int]]] = {}
    for t in os.listdir(f"/proc/{pid}/task"):
        name = Path(f"/proc/{pid}/task/{t}/comm").read_text().strip()
        out.setdefault(name, set()).add((os.sched_getscheduler(int(t)), os.sched_getparam(int(t)).sched_priority))
    assert all(len(v) == 1 for v in out.values()), out
    return {n: next(iter(v)) for n, v in out.items()}


def _wait_for(cond: Any, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.05)
    return False


@pytest.mark.ros
@needs_fifo
def test_nodes_run_at_their_thread_priority_in_realtime_and_the_simulator_not_in_lockstep(
    ros_env: dict[str, str], start_process: Any, tmp_path: Path
) -> None:
    prio = ["-p", "thread_priority:=20"]
    ctl = start_process([*exe("controller_node"), "--ros-args", *prio], env=ros_env, name="controller")
    assert _wait_for(lambda: "under SCHED_FIFO 20" in start_process.log(ctl), 30.0), start_process.log(ctl)
    threads = _policies_by_name(ctl.pid)
    receive = {n for n in threads if n.startswith(("dds.shm.", "dds.udp.")) and n != "dds.shm.wdog"}
    assert receive, f"Fast DDS's receive threads by name: {sorted(threads)}"
    assert {threads[n] for n in receive} == {(FIFO, 21)}, "the middleware's receive threads one above"
    assert {p for n, p in threads.items() if n not in receive} == {(FIFO, 20)}
    runs = {}
    for mode in ("realtime", "lockstep"):
        stats = tmp_path / f"{mode}.json"
        sim_args = ["-p", f"mode:={mode}", "-p", "duration:=0.5", "-p", f"stats_file:={stats}", *prio]
        sim = start_process([*exe("sim_node"), "--ros-args", *sim_args], env=ros_env, name=f"sim-{mode}")
        assert sim.wait(timeout=60) == 0, start_process.log(sim)
        runs[mode] = (json.loads(stats.read_text()), start_process.log(sim))
    assert runs["realtime"][0]["scheduling"] == "SCHED_FIFO 20"
    assert runs["lockstep"][0]["scheduling"] == "SCHED_OTHER"
    assert "thread_priority 20 is for realtime mode" in runs["lockstep"][1]
    assert runs["lockstep"][0]["steps"] == 500, "the lockstep run itself goes on as usual"


@pytest.mark.ros
@needs_setpriv
def test_a_node_without_the_right_warns_and_runs_under_the_normal_scheduler(
    ros_env: dict[str, str], start_process: Any
) -> None:
    ctl = start_process(
        [*NO_SYS_NICE, *exe("controller_node"), "--ros-args", "-p", "thread_priority:=20"],
        env=ros_env,
        name="controller",
    )
    assert _wait_for(lambda: "needs root, CAP_SYS_NICE" in start_process.log(ctl), 30.0), start_process.log(ctl)
    assert ctl.poll() is None, "it runs on"
    assert _policies(ctl.pid) == {(OTHER, 0)}
