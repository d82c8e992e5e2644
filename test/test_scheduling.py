"""`thread_priority` (imcic_ros.nodes.scheduling): every thread of a node's process under
SCHED_FIFO, or a clear warning and the normal scheduler where the OS does not allow it; and
`cpu_dma_latency`: a PM QoS request held as long as the process lives, or a clear warning.

The scheduling is changed in child processes only, never in the test process."""

from __future__ import annotations

import json
import os
import shutil
import signal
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

#: These run nodes under SCHED_FIFO in the realtime loop: alone, not beside other tests.
pytestmark = pytest.mark.serial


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


# A string condition is evaluated when a test that needs it is set up, not at collection: a run
# that deselects these tests (make check) starts no probe process.
needs_fifo = pytest.mark.skipif(
    "not _fifo_allowed()", reason="this user may not use SCHED_FIFO (needs root, CAP_SYS_NICE or ulimit -r)"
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


#: Holds cpu_dma_latency argv[1] through argv[2] (a device path), prints what it returned and
#: what the kernel holds the machine to, then sleeps until killed.
_LATENCY_CHILD = """
import json, sys, time
from pathlib import Path
from imcic_ros.nodes.scheduling import cpu_latency_in_force, hold_cpu_latency
why = hold_cpu_latency(int(sys.argv[1]), Path(sys.argv[2]))
print(json.dumps({"why": why, "in_force": cpu_latency_in_force()}), flush=True)
time.sleep(60)
"""

_DEVICE = Path("/dev/cpu_dma_latency")
needs_pm_qos = pytest.mark.skipif(
    not os.access(_DEVICE, os.W_OK), reason=f"needs write access to {_DEVICE} (root) to hold a PM QoS request"
)


def _latency_child(us: int, device: Path = _DEVICE) -> tuple[subprocess.Popen[str], dict[str, Any]]:
    child = subprocess.Popen(
        [sys.executable, "-c", _LATENCY_CHILD, str(us), str(device)], stdout=subprocess.PIPE, text=True
    )
    line = child.stdout.readline() if child.stdout else ""
    if not line:
        child.kill()
        child.wait(timeout=10)
        raise AssertionError("the child said nothing")
    return child, dict(json.loads(line))


def _in_force() -> int:
    from imcic_ros.nodes.scheduling import cpu_latency_in_force

    value = cpu_latency_in_force()
    assert value is not None
    return value


@needs_pm_qos
def test_cpu_dma_latency_holds_while_the_process_lives_and_goes_with_it_even_killed() -> None:
    before = _in_force()
    assert before > 0, f"another process holds the machine at {before} µs: nothing to see"
    child, said = _latency_child(0)
    try:
        assert said == {"why": None, "in_force": 0}
        assert _in_force() == 0, "machine-wide: another process reads it too"
    finally:
        child.kill()  # SIGKILL: no handler runs; the kernel drops the request with the file
        child.wait(timeout=10)
    assert _in_force() == before


@needs_pm_qos
def test_a_process_lowers_its_cpu_latency_request_never_raises_it_and_releases_it() -> None:
    from imcic_ros.nodes.scheduling import hold_cpu_latency, release_cpu_latency

    before = _in_force()
    try:
        assert hold_cpu_latency(500) is None and _in_force() == min(before, 500)
        assert hold_cpu_latency(20) is None and _in_force() == min(before, 20)
        assert hold_cpu_latency(900) is None and _in_force() == min(before, 20), "never raised"
    finally:
        release_cpu_latency()
    assert _in_force() == before


def test_a_cpu_latency_that_cannot_be_held_says_why_and_changes_nothing(tmp_path: Path) -> None:
    missing = tmp_path / "no-such-device"
    child, said = _latency_child(0, missing)
    child.kill()
    child.wait(timeout=10)
    assert f"needs write access to {missing}" in said["why"] and "as it was" in said["why"]
    assert not missing.exists()
    out_of_range = subprocess.run(
        [sys.executable, "-c", "from imcic_ros.nodes.scheduling import hold_cpu_latency as h; print(h(-2), h(10001))"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert out_of_range.count("must be -1 (leave it) or 0..10000") == 2


@pytest.mark.ros
@needs_pm_qos
def test_nodes_hold_their_cpu_dma_latency_while_they_run_and_say_so(
    ros_env: dict[str, str], start_process: Any, tmp_path: Path
) -> None:
    before = _in_force()
    stats = tmp_path / "stats.json"
    args = ["-p", "mode:=realtime", "-p", "duration:=0.3", "-p", f"stats_file:={stats}", "-p", "cpu_dma_latency:=0"]
    ctl_args = ["--ros-args", "-p", "cpu_dma_latency:=7"]
    ctl = start_process([*exe("controller_node"), *ctl_args], env=ros_env, name="controller")
    said = "cpu_dma_latency 7: idle CPUs held"
    assert _wait_for(lambda: said in start_process.log(ctl), 30.0), start_process.log(ctl)
    assert _in_force() == min(before, 7)
    sim = start_process([*exe("sim_node"), "--ros-args", *args], env=ros_env, name="sim")
    assert sim.wait(timeout=60) == 0, start_process.log(sim)
    assert "cpu_dma_latency 0: idle CPUs held" in start_process.log(sim)
    assert json.loads(stats.read_text())["cpu_dma_latency_us"] == 0, "the stats say what the run had"
    assert _in_force() == min(before, 7), "the simulator's request went with its process"
    os.killpg(ctl.pid, signal.SIGKILL)  # its own session: the group is the node alone
    ctl.wait(timeout=10)
    assert _in_force() == before


@pytest.mark.parametrize("text, expected", [("1\n", True), ("0\n", False), (None, False)])
def test_a_real_time_kernel_is_told_by_sys_kernel_realtime(text: str | None, expected: bool, tmp_path: Path) -> None:
    from imcic_ros.nodes.scheduling import has_realtime_kernel

    flag = tmp_path / "realtime"
    if text is not None:
        flag.write_text(text)
    assert has_realtime_kernel(flag) is expected


@pytest.mark.ros
def test_by_default_a_node_asks_for_sched_fifo_only_on_a_real_time_kernel(
    ros_env: dict[str, str], start_process: Any
) -> None:
    """thread_priority -1, as the controller_manager: SCHED_FIFO 50 on a PREEMPT_RT kernel, the
    normal scheduler and a warning elsewhere."""
    from imcic_ros.nodes.scheduling import has_realtime_kernel

    ctl = start_process(exe("controller_node"), env=ros_env, name="controller")
    if has_realtime_kernel():
        assert _wait_for(lambda: "under SCHED_FIFO 50" in start_process.log(ctl), 30.0), start_process.log(ctl)
        assert (FIFO, 50) in _policies(ctl.pid)
    else:
        assert _wait_for(lambda: "no real-time kernel" in start_process.log(ctl), 30.0), start_process.log(ctl)
        assert _policies(ctl.pid) == {(OTHER, 0)}
