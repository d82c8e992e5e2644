"""The compiled runner (sim_node/compiled.py: core's own law, arm and reference kernels compiled
with numba) gives the single-run runner's runs to the last bit: every recorded sample and every
counter, on a spread of configurations (every law and estimator, delays, quantised encoders,
velocity estimates, noise, a tool-frame F/T sensor with a bias, payloads, model error, friction
models, saturation): numba's float64 arithmetic is CPython's on the same code; a run it cannot
carry (a law fault, a controller with an F/T chain or a reference the loop does not carry) is
handed back to the single-run runner; a sweep row is the same through either; a law added to
the registry alone, which the compiled loop does not call, runs uncompiled in `imcic sweep` and
`imcic paper --offline`, which say so once."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from task_spring import in_fresh_interpreter

from imcic_ros.core.laws.tde_estimators import G_GM
from imcic_ros.core.profiles import PAPER_CONTROLLER, profile
from imcic_ros.paper import Experiment, run_in_process
from imcic_ros.sim.simulation import Run, simulate
from imcic_ros.sweep import Configuration, run_batch, run_configuration
from sim_node import compiled
from sim_node.compiled import simulate_compiled

REAL = profile("realistic")
OBSERVER = dict(REAL.variants["imc_tde_observer"])
#: 30 % model error, and the TDE gain for it (examples/sweep_robustness.yaml).
MODEL_ERROR = {"model.link_masses": [7.819, 4.774], "tde.mbar": [1.932, 1.932]}
#: Sensors with everything: noise on every signal, quantised angles and forces, delay.
NOISY = {
    "sensors.encoder_resolution": 131072,
    "noise.position": 2e-6,
    "noise.velocity": 1e-3,
    "noise.force": 0.2,
    "sensors.force_resolution": 0.125,
    "sensors.delay_steps": 1,
    "noise.seed": 7,
}

#: The loop carries one torque limit, neither a rate limit nor the guard (compiled._carried): every
#: case runs under the paper's controller settings (the `realistic` profile's include them).
CASES: dict[str, tuple[dict[str, Any], dict[str, Any]]] = {
    "db_ic_paper": ({**PAPER_CONTROLLER, "law": "db_ic"}, {}),
    "pb_ic_payload_6": ({**PAPER_CONTROLLER, "law": "pb_ic"}, {"payload_mass": 6.0}),
    "im_ic_model_error": ({**PAPER_CONTROLLER, "law": "im_ic", **MODEL_ERROR}, {"payload_mass": 2.0}),
    "imc_tde_paper": ({**PAPER_CONTROLLER, "law": "imc_tde"}, {"payload_mass": 10.0}),
    "imc_tde_realistic_delay_1": ({**REAL.controller, "law": "imc_tde"}, dict(REAL.sim)),
    "imc_tde_observer_realistic": (
        {**REAL.controller, "law": "imc_tde", **OBSERVER},
        {**REAL.sim, "payload_mass": 6.0},
    ),
    "imc_tde_observer_17bit_delay_2": (
        {**REAL.controller, "law": "imc_tde", **OBSERVER, "tde.delay_steps": 2},
        {**REAL.sim, "sensors.encoder_resolution": 131072, "actuator.delay_steps": 2, "noise.seed": 3},
    ),
    "imc_tde_delay_aware_coulomb": (
        {
            **PAPER_CONTROLLER,
            "law": "imc_tde",
            "tde.estimator": "delay_aware",
            "tde.delay_steps": 1,
            "tde.coulomb": [2.0, 3.0],
        },
        {"actuator.delay_steps": 1},
    ),
    "imc_tde_delay_aware_difference": (
        {**PAPER_CONTROLLER, "law": "imc_tde", "tde.estimator": "delay_aware", "tde.velocity_model": "difference"},
        {"sensors.velocity": "difference", "sensors.encoder_resolution": 1048576},
    ),
    "pb_ic_noisy_sensors_delay_2": ({**REAL.controller, "law": "pb_ic"}, {**NOISY, "actuator.delay_steps": 2}),
    "db_ic_filtered_velocity": (
        {**PAPER_CONTROLLER, "law": "db_ic"},
        {"sensors.velocity": "filtered", "noise.force": 0.1},
    ),
    "im_ic_tanh_friction": (
        {**PAPER_CONTROLLER, "law": "im_ic"},
        {"friction.model": "tanh", "friction.smoothing_velocity": 0.05},
    ),
    "imc_tde_gravity": (
        {**PAPER_CONTROLLER, "law": "imc_tde", "model.gravity": 9.81},
        {"gravity": 9.81, "payload_mass": 1.0},
    ),
    "pb_ic_saturated": ({**PAPER_CONTROLLER, "law": "pb_ic", "effort_limit": [15.0, 15.0]}, {"payload_mass": 4.0}),
    "imc_tde_saturated": ({**PAPER_CONTROLLER, "law": "imc_tde", "effort_limit": [15.0, 15.0]}, {"payload_mass": 4.0}),
    # The controller takes the sensor's reading as base_link's: the sensor chain alone is tested.
    "imc_tde_tool_frame_sensor_with_bias": (
        {**PAPER_CONTROLLER, "law": "imc_tde"},
        {
            "sensors.wrench_frame": "tool",
            "sensors.force_bias": [1.5, -2.0],
            "noise.force": 0.1,
            "sensors.effort": "measured",
            "noise.effort": 0.05,
            "noise.seed": 5,
        },
    ),
    "imc_tde_observer_saturated": (
        {**REAL.controller, "law": "imc_tde", **OBSERVER, "effort_limit": [12.0, 12.0], "tde.coulomb": [1.0, 1.0]},
        dict(REAL.sim),
    ),
}

#: Contact starts at ~5 s and the slide ends at 16 s: 17 s cover every phase but the last rest.
DURATION = 17.0


def assert_same_run(a: Run, b: Run) -> None:
    """Every sample and every counter identical, to the bit (NaN where NaN)."""
    for name in ("t", "x", "dx", "f_ext", "xd", "dxd", "ddxd", "tau", "x_true", "dx_true", "f_true"):
        np.testing.assert_array_equal(getattr(a.samples, name), getattr(b.samples, name), err_msg=name, strict=True)
    np.testing.assert_array_equal(a.q, b.q, strict=True)
    np.testing.assert_array_equal(a.dq, b.dq, strict=True)
    for name in ("steps", "saturated_steps", "faults"):
        assert getattr(a.controller, name) == getattr(b.controller, name), name


@pytest.mark.parametrize("name", list(CASES))
def test_a_compiled_run_is_the_single_run_to_the_bit(name: str) -> None:
    ctl, sim = CASES[name]
    single = simulate(ctl, sim, DURATION)
    fast = simulate_compiled(ctl, sim, DURATION)
    assert fast.compiled
    assert_same_run(single, fast)
    if "saturated" in name:
        assert fast.controller.saturated_steps > 0  # the law's `applied` is exercised


def test_the_whole_task_with_its_report_is_the_same() -> None:
    """The 20 s task of the robustness map, through run_in_process: the same report."""
    exp = Experiment("x", "sweep", {"law": "imc_tde", **OBSERVER}, {"payload_mass": 8.0}, profile="realistic")
    single, _ = run_in_process(exp)
    fast, _ = run_in_process(exp, compiled=True)
    assert single.to_json() == fast.to_json()


def test_a_law_fault_hands_the_run_back_to_the_single_run_runner(monkeypatch: pytest.MonkeyPatch) -> None:
    """A non-finite torque in the loop (here: a NaN gain) stops it; the run is then `simulate`'s."""
    arrays = compiled._law_arrays

    def nan_gain(setup: Any) -> tuple[int, np.ndarray, np.ndarray]:
        law, g, s = arrays(setup)
        g[G_GM] = np.nan
        return law, g, s

    monkeypatch.setattr(compiled, "_law_arrays", nan_gain)
    # The paper's settings, which the loop carries: it is the fault that hands the run back.
    ctl, sim = {**PAPER_CONTROLLER, "law": "imc_tde"}, {"payload_mass": 6.0}
    fast = simulate_compiled(ctl, sim, 2.0)
    assert not fast.compiled
    assert_same_run(simulate(ctl, sim, 2.0), fast)


@pytest.mark.parametrize(
    "ctl, sim",
    [
        (
            {"wrench.frame": "tool", "ft.offset": [1.5, -2.0]},
            {"sensors.wrench_frame": "tool", "sensors.force_bias": [1.5, -2.0]},
        ),
        ({"ft.filter_cutoff": 50.0}, {}),
        ({}, {"initial_position": [0.10, 0.25]}),  # an approach to the first knot
        ({"reference.source": "hold"}, {}),
    ],
)
def test_a_controller_the_loop_does_not_carry_runs_in_the_single_run_runner(
    ctl: dict[str, Any], sim: dict[str, Any]
) -> None:
    """The loop's controller reads the force as measured and follows the task from t = 0 (under
    the paper's settings, which it carries otherwise: each case is handed back for its own reason)."""
    ctl = {**PAPER_CONTROLLER, "law": "imc_tde", **ctl}
    fast = simulate_compiled(ctl, sim, 1.0)
    assert not fast.compiled
    assert_same_run(simulate(ctl, sim, 1.0), fast)


def test_a_refused_configuration_is_a_row_with_its_error() -> None:
    config = Configuration("realistic", {"law": "imc_tde", "tde.mbar": [9.0, 9.0]})
    result = run_configuration(config)
    assert result["report"] is None
    assert result["error"].startswith("UnstableGainError")


def test_a_batch_is_its_configurations_one_by_one() -> None:
    configs = [
        Configuration("realistic", {"law": "pb_ic"}, {"payload_mass": 3.0}, 3.0),
        Configuration("realistic", {"law": "imc_tde", "tde.mbar": [9.0, 9.0]}, {}, 3.0),
        Configuration("realistic", {"law": "imc_tde", **OBSERVER}, {}, 3.0),
    ]
    batch = run_batch(configs)
    assert len(batch) == 3
    for config, got in zip(configs, batch):
        alone = run_configuration(config)
        assert got["report"] == alone["report"]
        assert got["error"] == alone["error"]


#: The registry with TaskSpring (test/task_spring.py), then a run of it, `imcic sweep` on an
#: in-process Dask cluster (whose workers share the registry) and `imcic paper --offline`, into
#: the folder argv[1]; prints what the warnings of sim_node.compiled said after each.
NEW_LAW_RUNS = """
import json, logging, sys
from pathlib import Path

import task_spring

task_spring.register()

import numpy as np
from distributed import LocalCluster

from imcic_ros.cli import main
from imcic_ros.sweep import read_table
from sim_node.compiled import simulate_compiled
from imcic_ros.sim.simulation import simulate

said = []


class Said(logging.Handler):
    def emit(self, record):
        said.append(record.getMessage())


logging.getLogger("sim_node.compiled").addHandler(Said())
out = Path(sys.argv[1])
ctl = {"law": "task_spring"}
fast, slow = simulate_compiled(ctl, {}, 0.5), simulate(ctl, {}, 0.5)
same = all(np.array_equal(getattr(fast.samples, k), getattr(slow.samples, k)) for k in ("t", "x", "f_ext", "tau"))
after_run = list(said)
with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
    sweep_rc = main([
        "sweep", "--set", "controller:law=[task_spring, db_ic]", "--set", "sim:payload_mass=[0, 6]",
        "--duration", "5", "--out", str(out / "sweep"), "--scheduler", cluster.scheduler_address,
        "--no-plots", "--quiet",
    ])
after_sweep = list(said)
paper_rc = main([
    "paper", "--offline", "--laws", "task_spring", "--out", str(out / "paper"), "--json", str(out / "paper.json"),
    "--no-plots", "--quiet",
])
table = read_table(out / "sweep" / "runs.parquet").to_pydict()
print(json.dumps({
    "compiled": fast.compiled,
    "same": same,
    "after_run": after_run,
    "sweep_rc": sweep_rc,
    "after_sweep": after_sweep[len(after_run):],
    "paper_rc": paper_rc,
    "after_paper": said[len(after_sweep):],
    "sweep": {k: table[k] for k in ("controller.law", "error", "sigma.free.rms.norm", "sigma.contact.rms.norm")},
    "paper": json.loads((out / "paper.json").read_text())["runs"],
}))
"""


@pytest.mark.process  # a Python child with the registry patched
def test_a_law_the_compiled_loop_does_not_call_runs_uncompiled_in_a_sweep_and_the_offline_paper(tmp_path: Path) -> None:
    out = in_fresh_interpreter(NEW_LAW_RUNS, str(tmp_path))
    assert out["compiled"] is False and out["same"], "simulate_compiled hands the run to simulate"
    assert out["after_run"] == [], "a single run says nothing: Run.compiled says it"
    assert out["sweep_rc"] == 0 and out["paper_rc"] == 0
    for said in (out["after_sweep"], out["after_paper"]):
        assert len(said) == 1, said
        assert said[0].startswith("task_spring: not compiled by sim_node/compiled.py"), said
        assert "db_ic" not in said[0].split(":")[0] and "uncompiled" in said[0]
    sweep = out["sweep"]
    assert sorted(sweep["controller.law"]) == ["db_ic", "db_ic", "task_spring", "task_spring"]
    assert not any(sweep["error"])
    assert all(math.isfinite(v) for v in sweep["sigma.free.rms.norm"]), sweep
    spring = [i for i, law in enumerate(sweep["controller.law"]) if law == "task_spring"]
    assert all(math.isfinite(sweep["sigma.contact.rms.norm"][i]) for i in spring), sweep
    runs = out["paper"]
    assert [r["law"] for r in runs] == ["task_spring", "task_spring"]
    for r in runs:
        for phase in ("free", "impact", "contact"):
            assert all(math.isfinite(v) for v in r["sigma"][phase]["rms"]), (r["name"], phase, r["sigma"])
