"""`imcic sweep`: grids, the cache, failed runs as rows, LocalCluster = a `dask scheduler` with two
`dask worker`s, a killed sweep that resumes with only the missing runs."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import imcic_ros
from imcic_ros.cli import main
from imcic_ros.core.parameters import CONTROLLER_NODE, SIM_NODE, specs
from imcic_ros.errors import SweepError
from imcic_ros.sweep import (
    Configuration,
    ResultCache,
    axis_from_assignment,
    configurations,
    package_salt,
    read_grid,
    read_table,
    run_configuration,
    sweep,
    swept_names,
)

REPO = Path(imcic_ros.__file__).resolve().parents[1]
GRID = """\
imcic_controller:
  law: [pb_ic, imc_tde]
imcic_sim:
  ros__parameters:
    payload_mass: [0.0, 6.0]
together:
  - imcic_sim:
      sensors.encoder_resolution: [0, 131072]
      sensors.velocity: [ideal, difference]
"""


def _grid(tmp_path: Path, text: str = GRID) -> Path:
    path = tmp_path / "grid.yaml"
    path.write_text(text)
    return path


def test_a_grid_is_the_cross_product_of_its_axes_first_axis_slowest(tmp_path: Path) -> None:
    axes, runs = read_grid(_grid(tmp_path))
    configs = configurations(axes, runs, "realistic", 2.0)
    assert len(configs) == 2 * 2 * 2
    assert [c.controller["law"] for c in configs[:4]] == ["pb_ic"] * 4
    assert [(c.sim["payload_mass"], c.sim["sensors.encoder_resolution"]) for c in configs[:4]] == [
        (0.0, 0),
        (0.0, 131072),
        (6.0, 0),
        (6.0, 131072),
    ]
    # A `together` axis moves its parameters in step; the profile is the base of every run.
    assert {(c.sim["sensors.encoder_resolution"], c.sim["sensors.velocity"]) for c in configs} == {
        (0, "ideal"),
        (131072, "difference"),
    }
    ctl, sim = configs[0].values()
    assert sim["actuator.delay_steps"] == 1 and sim["duration"] == 2.0 and ctl["pb_ic.kp"] == [4900.0, 4900.0]
    names = swept_names(axes, runs)
    assert names[:2] == [("controller", "law"), ("sim", "payload_mass")] and len(names) == 4


def test_set_axes_and_list_designs(tmp_path: Path) -> None:
    assert axis_from_assignment("sim:payload_mass=[0, 3, 6]").values == ((0,), (3,), (6,))
    # One value of an array parameter is one value; a list of lists is an axis of them.
    assert axis_from_assignment("controller:tde.mbar=[2.0, 2.0]").values == (([2.0, 2.0],),)
    assert len(axis_from_assignment("imcic_controller:tde.mbar=[[1.5, 1.5], [2.0, 2.0]]").values) == 2
    design = _grid(tmp_path, "- {imcic_controller: {law: pb_ic}}\n- {sim: {payload_mass: 6.0}}\n")
    _, runs = read_grid(design)
    configs = configurations([axis_from_assignment("sim:wall.stiffness=[1e4, 1e5]")], runs)
    assert len(configs) == 4 and configs[0].controller == {"law": "pb_ic"} and configs[3].sim["payload_mass"] == 6.0


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("imcic_sim: {payload_mas: [1.0]}\n", "imcic_sim has no parameter 'payload_mas'"),
        ("robot: {law: [pb_ic]}\n", "unknown node 'robot'"),
        ("imcic_sim: {payload_mass: 6.0}\n", "expected a non-empty list"),
        ("together: [{sim: {payload_mass: [0, 1], noise.seed: [1]}}]\n", "needs lists of one length"),
    ],
)
def test_a_grid_that_is_no_sweep_is_refused_before_anything_runs(tmp_path: Path, text: str, message: str) -> None:
    with pytest.raises(SweepError, match=message):
        read_grid(_grid(tmp_path, text))


def test_the_cache_key_is_the_full_configuration() -> None:
    salt = package_salt()
    plain = Configuration("paper", {"law": "pb_ic"}, {})
    assert plain.key(salt) == Configuration("paper", {"law": "pb_ic"}, {"payload_mass": 0.0}).key(salt)
    assert plain.key(salt) != Configuration("paper", {"law": "pb_ic"}, {"payload_mass": 1.0}).key(salt)
    assert plain.key(salt) != Configuration("realistic", {"law": "pb_ic"}, {}).key(salt)
    assert plain.key(salt) != plain.key(salt + " other version")


def test_the_cache_salt_covers_the_paper_experiments_and_refuses_a_missing_source(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from imcic_ros.sweep import cache

    assert "paper" in cache._SOURCES  # sweep/run.py runs imcic_ros.paper's experiments
    monkeypatch.setattr(cache, "_SOURCES", (*cache._SOURCES, "paper.py"))
    with pytest.raises(RuntimeError, match=r"paper\.py"):
        package_salt()


def test_a_refused_or_failed_configuration_is_a_result_with_its_error() -> None:
    unstable = run_configuration(Configuration("paper", {"law": "imc_tde", "tde.mbar": [5.0, 5.0]}, {}, 0.1))
    assert unstable["report"] is None and unstable["error"].startswith("UnstableGainError: tde.mbar = [5.0, 5.0] kg")
    out_of_range = run_configuration(Configuration("paper", {}, {"payload_mass": -1.0}, 0.1))
    assert out_of_range["report"] is None and "payload_mass" in out_of_range["error"]
    ok = run_configuration(Configuration("paper", {"law": "pb_ic"}, {}, 0.2))
    assert ok["error"] is None and ok["report"]["samples"] == 200


def _columns_expected() -> int:
    n = 0
    for node in (CONTROLLER_NODE, SIM_NODE):
        for spec in specs(node).values():
            n += spec.length if spec.kind.endswith("_array") and spec.length else 1
    return n


@pytest.mark.process  # a dask scheduler, its workers and a LocalCluster's
def test_a_local_cluster_and_a_dask_scheduler_with_two_workers_give_the_same_table(
    tmp_path: Path, start_process: object
) -> None:
    from distributed import Client

    axes, runs = read_grid(
        _grid(tmp_path, "imcic_controller: {law: [pb_ic, imc_tde]}\nsim: {payload_mass: [0.0, 6.0]}\n")
    )
    axes.append(axis_from_assignment("controller:tde.mbar=[[2.485, 2.485], [5.0, 5.0]]"))  # 5.0: refused
    configs = configurations(axes, runs, "paper", 5.0)  # contact from 4.4 s
    local = sweep(configs, tmp_path / "local", swept=swept_names(axes, runs), workers=2)

    dask = Path(sys.executable).parent / "dask"
    env = {**os.environ, "PYTHONPATH": str(REPO)}  # the workers import the sources this test imports
    scheduler_file = tmp_path / "scheduler.json"
    start_process(
        [
            str(dask),
            "scheduler",
            "--host",
            "127.0.0.1",
            "--port",
            "0",
            "--no-dashboard",
            "--scheduler-file",
            str(scheduler_file),
        ],
        env=env,
        name="dask-scheduler",
    )
    deadline = time.monotonic() + 60.0
    while not scheduler_file.exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    address = json.loads(scheduler_file.read_text())["address"]
    assert address.startswith("tcp://127.0.0.1:")
    for i in range(2):
        worker = [str(dask), "worker", "--scheduler-file", str(scheduler_file), "--host", "127.0.0.1"]
        start_process([*worker, "--nthreads", "1", "--no-dashboard"], env=env, name=f"dask-worker-{i}")
    with Client(address, timeout="30s") as client:
        client.wait_for_workers(2, timeout=60)
    remote = sweep(configs, tmp_path / "remote", swept=swept_names(axes, runs), scheduler=address)

    assert (local.ran, remote.ran, local.failed) == (8, 8, 4)
    a, b = (r.table.drop_columns(["run_s", "cpu_s"]) for r in (local, remote))
    assert a.equals(b), [c for c in a.column_names if not a.column(c).equals(b.column(c))]
    table = read_table(tmp_path / "remote" / "runs.parquet").drop_columns(["run_s", "cpu_s"])
    assert table.equals(b) and table.num_rows == 8
    d = table.to_pydict()
    assert len([c for c in d if c.startswith(("controller.", "sim."))]) == _columns_expected()
    assert d["error"][1].startswith("UnstableGainError") and d["sigma_true.contact.rms.norm"][0] > 0.0
    out = tmp_path / "remote"
    assert (out / "runs.csv").read_text().count("\n") == 9
    assert "| pb_ic | 4 | 2 |" in (out / "summary.md").read_text()
    assert (out / "heatmap_sigma_true_contact_rms.png").stat().st_size > 10_000
    assert (out / "curves_contact_lost.png").stat().st_size > 10_000


@pytest.mark.process  # `imcic sweep` as a child, killed
def test_a_killed_sweep_runs_only_the_missing_configurations(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # 36 runs of ~0.1 s: the kill after the third result must land before the last one, also
    # when the test process is one of two busy ones on two CPUs and looks again only late.
    n = 36
    out = tmp_path / "sweep"
    args = [
        "sweep",
        "--set",
        f"sim:payload_mass={list(range(n))}",
        "--set",
        "controller:law=pb_ic",
    ]
    args += ["--duration", "3", "--workers", "1", "--out", str(out), "--no-plots", "--quiet"]
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen(
        [sys.executable, "-m", "imcic_ros.cli", *args],
        env=env,
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    cache = ResultCache(out / "cache")
    try:
        deadline = time.monotonic() + 120.0
        while len(list(cache.keys())) < 3 and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the sweep and its LocalCluster's processes
        proc.wait(timeout=10)
    done = {k: (out / "cache" / k[:2] / f"{k}.json").stat().st_mtime_ns for k in cache.keys()}
    assert 3 <= len(done) < n, f"the sweep was not killed midway: {len(done)} results"

    assert main(args) == 0
    assert f"{n} runs ({n - len(done)} run now, {len(done)} from the cache, 0 failed" in capsys.readouterr().out
    assert {k: (out / "cache" / k[:2] / f"{k}.json").stat().st_mtime_ns for k in done} == done  # not run again
    table = read_table(out / "runs.parquet").to_pydict()
    assert table["sim.payload_mass"] == [float(m) for m in range(n)] and all(e is None for e in table["error"])


def test_sweep_help_documents_the_grid_and_the_outputs(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["sweep", "--help"])
    out = capsys.readouterr().out
    assert exc.value.code == 0
    for words in ("--grid FILE", "--scheduler ADDRESS", "together:", "runs.parquet", "cache/", "--profile"):
        assert words in out
