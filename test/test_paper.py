"""`imcic paper --offline --profile all`: the paper's claims as outcomes under each profile,
honestly measured, and the results folders."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from imcic_ros.analysis import PHASES, Report
from imcic_ros.cli import main
from imcic_ros.paper import read_json

Runs = dict[str, Report]

# Every test reads the fixture's `imcic paper --offline`, whose runs go to a process pool.
pytestmark = pytest.mark.process


@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Runs]]:
    out = tmp_path_factory.mktemp("results")
    argv = ["paper", "--offline", "--profile", "all", "--out", str(out), "--json", str(out / "all.json"), "--quiet"]
    assert main(argv) == 0
    by_profile: dict[str, Runs] = {}
    for name in ("paper", "realistic"):
        by_profile[name] = {str(r.name): r for r in read_json(out / name / "paper.json")}
    return out, by_profile


def test_each_profile_has_its_folder_with_json_markdown_and_the_four_figures(
    results: tuple[Path, dict[str, Runs]],
) -> None:
    out, runs = results
    every = json.loads((out / "all.json").read_text())["runs"]
    # 14 runs a profile, and the realistic profile's variant of the proposed law twice more.
    assert len(every) == 30 and {r["profile"] for r in every} == {"paper", "realistic"}
    for name, count in (("paper", 14), ("realistic", 16)):
        assert len(runs[name]) == count and {r.profile for r in runs[name].values()} == {name}
        md = (out / name / "paper.md").read_text()
        assert f"profile: {name}" in md and "Experiment 1" in md and "Experiment 2" in md and "56.04" in md
        assert "paper gains" in md
        for fig in ("fig7_paths", "fig8_force", "fig9_sigma", "fig10_impedance_sets"):
            assert (out / name / f"{fig}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "σ_true contact" in (out / "realistic" / "paper.md").read_text()


def test_every_run_reports_the_interface_keys(results: tuple[Path, dict[str, Runs]]) -> None:
    out, typed = results
    for name in ("paper", "realistic"):
        raw = json.loads((out / name / "paper.json").read_text())["runs"]
        # paper.json holds each report's `to_json()`, and reads back to the same reports.
        assert [r.to_json() for r in typed[name].values()] == raw
        for r in raw:
            for key in (
                "law",
                "payload_mass",
                "impedance",
                "max_free_deviation_mm",
                "impact_force_n",
                "contact_lost_s",
            ):
                assert key in r
            assert {"profile", "samples", "duration_s", "contact_threshold_n"} <= set(r)
            assert set(r["impedance"]) == {"mass", "damping", "stiffness"}
            assert tuple(r["sigma"]) == tuple(r["sigma_true"]) == PHASES
            for phase in ("free", "impact", "contact", "rest", "slide"):
                assert set(r["sigma"][phase]) == {"rms", "max"}
                assert set(r["sigma_true"][phase]) == {"rms", "max"}
            assert r["samples"] == 20000 and r["duration_s"] == pytest.approx(20.0)


@pytest.mark.parametrize("payload", [0, 6])
def test_paper_profile_orders_the_laws_as_table_1(results: tuple[Path, dict[str, Runs]], payload: int) -> None:
    runs = results[1]["paper"]
    dev = {law: runs[f"{law}_payload{payload}"].max_free_deviation_mm for law in ("db_ic", "im_ic", "imc_tde")}
    pb_paper = runs[f"pb_ic_wn100_payload{payload}"].max_free_deviation_mm
    assert pb_paper is not None and None not in dev.values()
    assert dev["db_ic"] > 10.0 and dev["im_ic"] > 10.0  # tens of mm
    assert 0.3 < pb_paper < 1.0  # the paper's 0.6 mm, by construction of these gains
    assert dev["imc_tde"] < pb_paper / 10.0  # less again


def test_paper_profile_pb_ic_at_the_paper_gains_loses_contact_with_the_payload_and_the_proposed_law_keeps_it(
    results: tuple[Path, dict[str, Runs]],
) -> None:
    runs = results[1]["paper"]
    pb, tde = runs["pb_ic_wn100_payload6"], runs["imc_tde_payload6"]
    assert pb.contact_lost_s is not None and pb.contact_lost_s > 0.5
    assert tde.contact_lost_s == 0.0
    # The proposed law's impact is the softer one (paper: 60.2 N against 75.6 N).
    assert tde.impact_force_n is not None and pb.impact_force_n is not None
    assert tde.impact_force_n < pb.impact_force_n
    # DB-IC and IM-IC cannot do the task: they lose the wall for seconds of the 9 s slide.
    assert (runs["db_ic_payload6"].contact_lost_s or 0.0) > 5.0 and (runs["im_ic_payload6"].contact_lost_s or 0.0) > 2.0


def test_paper_profile_contact_sigma_is_that_of_stiction_not_of_a_smoothed_damper(
    results: tuple[Path, dict[str, Runs]],
) -> None:
    # Friction smoothed at v_s = 0.01 rad/s gave 0.005 / 0.010 N; converged stiction gives
    # tenths of a newton, with the stick-slip ringing while the arm rests against the wall.
    tde = results[1]["paper"]["imc_tde_payload0"].sigma
    assert tde.contact.rms is not None and tde.rest.rms is not None and tde.slide.rms is not None
    assert 0.1 < min(tde.contact.rms) and max(tde.contact.rms) < 5.0
    assert max(tde.rest.rms) > max(tde.slide.rms)


def test_paper_profile_proposed_law_realises_all_four_impedance_sets(results: tuple[Path, dict[str, Runs]]) -> None:
    for key in "abcd":
        r = results[1]["paper"][f"imc_tde_impedance_{key}"]
        assert r.contact_lost_s == 0.0
        assert r.sigma.free.rms is not None and r.sigma.contact.rms is not None
        assert max(r.sigma.free.rms) < 0.5 and max(r.sigma.contact.rms) < 5.0


def test_realistic_profile_what_holds(results: tuple[Path, dict[str, Runs]]) -> None:
    """Under one period of actuation delay the proposed law as published diverges (it
    saturates the torque at every gain the tuning grid tries); PB-IC, tuned under the same
    profile, stays stable, keeps the wall but for moments without the payload and loses it
    for seconds with it (the paper's robustness claim, reversed for the proposed law)."""
    runs = results[1]["realistic"]
    for payload in (0, 6):
        assert runs[f"pb_ic_payload{payload}"].saturated_steps == 0
        assert (runs[f"imc_tde_payload{payload}"].saturated_steps or 0) > 1000
    pb0, pb6 = runs["pb_ic_payload0"], runs["pb_ic_payload6"]
    assert pb0.contact_lost_s is not None and pb0.contact_lost_s < 0.5
    assert pb6.contact_lost_s is not None and pb6.contact_lost_s > 0.5
    # Contact is found where it happens despite the force noise (not at t = 0).
    assert pb0.first_contact_s is not None and 3.5 < pb0.first_contact_s < 4.5
    assert pb0.contact_threshold_n == pytest.approx(5 * 0.1 + 0.125)


def test_realistic_profile_observer_variant_beats_tuned_pb_ic_with_the_payload(
    results: tuple[Path, dict[str, Runs]],
) -> None:
    """The proposed law with the observer estimate (core/laws/tde_estimators.py, tuned under
    the profile) where the published one diverges: stable, true contact σ below tuned PB-IC's
    on both axes, no ringing at rest, and (nearly) no contact lost with the 6 kg payload."""
    runs = results[1]["realistic"]
    obs, pb = runs["imc_tde_observer_payload6"], runs["pb_ic_payload6"]
    assert obs.saturated_steps == 0 and obs.sigma_true is not None and pb.sigma_true is not None
    for axis in (0, 1):
        assert obs.sigma_true["contact"].rms[axis] < pb.sigma_true["contact"].rms[axis]
        assert obs.sigma_true["rest"].rms[axis] < 1.0
    assert obs.contact_lost_s is not None and obs.contact_lost_s < 0.05 < pb.contact_lost_s
