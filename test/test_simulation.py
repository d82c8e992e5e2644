"""The in-process runner's results are those of the physics, not of the integrator's step."""

from __future__ import annotations

from typing import Any

import pytest

from imcic_ros.analysis import analyze
from imcic_ros.sim.simulation import simulate
from imcic_ros.sim.world import world_from_parameters

PB_IC_PAPER_GAINS = {"law": "pb_ic", "pb_ic.kp": [1e4, 1e4], "pb_ic.kv": [200.0, 200.0]}


def _figures(controller: dict[str, Any], sim: dict[str, Any]) -> dict[str, float]:
    run = simulate(controller, sim)
    r = analyze(run.samples, run.controller.settings.law_config.impedance)
    out = {"deviation": r["max_free_deviation_mm"], "impact": r["impact_force_n"], "lost": r["contact_lost_s"]}
    for phase in ("free", "impact", "contact", "rest", "slide"):
        for axis, v in zip("xy", r["sigma"][phase]["rms"]):
            out[f"{phase}.{axis}"] = v
    return out


@pytest.mark.parametrize(
    ("controller", "sim"),
    [({"law": "imc_tde"}, {}), (PB_IC_PAPER_GAINS, {"payload_mass": 6.0})],
    ids=["proposed", "pb_ic_paper_gains_payload"],
)
def test_default_results_are_converged_in_the_integrator_step(controller: dict[str, Any], sim: dict[str, Any]) -> None:
    n = world_from_parameters(sim).plant.substeps  # integrator.substeps = 0: chosen from the parameters
    coarse = _figures(controller, {**sim, "integrator.substeps": n})
    fine = _figures(controller, {**sim, "integrator.substeps": 2 * n})
    for key, value in coarse.items():
        assert value == pytest.approx(fine[key], rel=0.05, abs=1e-3), key  # halving the step: < 5 %
    assert coarse == _figures(controller, sim)  # integrator.substeps = 0 is that automatic choice
