"""`imcic paper` through the nodes (paper.run_ros): composed sessions side by side in worker
processes give the in-process runner's figures; a failing run stops every worker and leaves
no process behind."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from imcic_ros.errors import ImcicError
from imcic_ros.paper import Experiment, run_in_process, run_ros

pytestmark = pytest.mark.ros

DURATION = 1.0

#: Four short runs of the paper profile: two laws, with and without the payload.
EXPERIMENTS = [
    Experiment(f"{law}_payload{payload:g}", "laws", {"law": law}, {"payload_mass": payload, "duration": DURATION})
    for law in ("imc_tde", "pb_ic")
    for payload in (0.0, 6.0)
]

#: Report fields that say where the figures came from (the bag, which holds one more sample:
#: t = DURATION, so the free phase of these short runs, all of the run, ends 1 ms later).
#: saturated_steps is compared (the bag's count from its torques, the runner's the controller's:
#: 0 in both here; test_runner has a run that saturates).
PROVENANCE = {"bag", "segment", "t_start", "t_end", "notes", "samples", "duration_s", "phases"}


def test_two_composed_sessions_side_by_side_give_the_in_process_figures(
    ros_env: dict[str, str], tmp_path: Path
) -> None:
    # Sessions of three processes are run_ros's other way; test_session shows them equal too.
    ticks: list[tuple[int, int]] = []
    results = run_ros(EXPERIMENTS, tmp_path, lambda done, total: ticks.append((done, total)), jobs=2, composed=True)
    assert [r.name for r, _ in results] == [e.name for e in EXPERIMENTS]  # in the experiments' order
    assert ticks == [(1, 4), (2, 4), (3, 4), (4, 4)]
    # Two sessions, each with its two runs, on two domains.
    sessions = sorted(p.name for p in (tmp_path / "bags").glob("session-*"))
    assert sessions == ["session-paper-1", "session-paper-2"]
    logs = {p.stem for s in sessions for p in (tmp_path / "bags" / s / "logs").glob("*.log")}
    assert logs == {"nodes"}
    for report, _ in results:
        offline, _ = run_in_process(next(e for e in EXPERIMENTS if e.name == report.name))
        ros, mine = report.to_json(), offline.to_json()
        assert {k: v for k, v in ros.items() if k not in PROVENANCE} == {
            k: v for k, v in mine.items() if k not in PROVENANCE
        }, report.name
        stats = json.loads((tmp_path / "bags" / str(report.name) / "sim_stats.json").read_text())
        assert stats["steps"] == 1000 and stats["zero_torque_steps"] == 0


def test_a_failing_run_stops_every_session_and_leaves_no_process(ros_env: dict[str, str], tmp_path: Path) -> None:
    # The first session's second run asks for a gain outside its range and fails; the second
    # session (runs of 30 s) is then in the middle of its first run, and is stopped there.
    bad = dataclasses.replace(EXPERIMENTS[2], controller={"law": "pb_ic", "pb_ic.kp": [-1.0, -1.0]})
    slow = {"payload_mass": 0.0, "duration": 30.0}
    exps = [
        EXPERIMENTS[0],
        dataclasses.replace(EXPERIMENTS[1], sim=slow),
        bad,
        dataclasses.replace(EXPERIMENTS[3], sim=slow),
    ]
    with pytest.raises(ImcicError, match=r"pb_ic\.kp"):
        run_ros(exps, tmp_path, jobs=2)
    assert _processes_of(tmp_path) == set(), "a node of a stopped session survived"
    assert (tmp_path / "bags" / exps[0].name / "sim_stats.json").is_file()  # the good run before it
    assert not (tmp_path / "bags" / exps[1].name / "sim_stats.json").exists(), "the second session was not stopped"


def _processes_of(folder: Path) -> set[int]:
    """PIDs of the processes whose command line names `folder` (a session's composed_nodes
    names its parameter file there)."""
    out = set()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes()
        except OSError:
            continue
        if str(folder).encode() in cmdline:
            out.add(int(entry.name))
    return out


INTERRUPTED = """
import sys
from pathlib import Path
from imcic_ros.paper import Experiment, run_ros
slow = {"duration": 60.0, "payload_mass": 0.0}
exps = [Experiment(f"run{i}", "laws", {"law": "imc_tde"}, slow) for i in range(2)]
run_ros(exps, Path(sys.argv[1]), jobs=2)
"""


def test_a_sigterm_to_imcic_paper_stops_both_sessions_and_leaves_no_process(
    ros_env: dict[str, str], tmp_path: Path
) -> None:
    script = subprocess.Popen(
        [sys.executable, "-c", INTERRUPTED, str(tmp_path)],
        env=dict(ros_env, PYTHONPATH=str(Path(__file__).resolve().parents[1])),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    try:
        # Both sessions running: each composed process has logged its simulator's first steps.
        logs = [tmp_path / "bags" / f"session-paper-{k}" / "logs" / "nodes.log" for k in (1, 2)]
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and not all(
            log.is_file() and "imcic_sim" in log.read_text(errors="replace") and _processes_of(tmp_path) for log in logs
        ):
            time.sleep(0.2)
        assert len(_processes_of(tmp_path) - {script.pid}) == 2, "both sessions' nodes did not start"
        time.sleep(2.0)
        script.send_signal(signal.SIGTERM)  # the script alone, as `kill PID`
        out, _ = script.communicate(timeout=60.0)
        assert script.returncode != 0 and b"KeyboardInterrupt" in out, out[-2000:]
        assert _processes_of(tmp_path) == set(), "a node of a stopped session survived"
        for k in (1, 2):
            stats = tmp_path / "bags" / f"run{k - 1}" / "sim_stats.json"
            assert not stats.exists(), "a 60 s run was not stopped"
    finally:
        if script.poll() is None:
            os.killpg(script.pid, signal.SIGKILL)
            script.wait()
        for pid in _processes_of(tmp_path):
            os.kill(pid, signal.SIGKILL)
