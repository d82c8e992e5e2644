"""`imcic paper --offline`: the paper's outcome, honestly measured, and the results folder."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from imcic_ros.cli import main


@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    out = tmp_path_factory.mktemp("results")
    assert main(["paper", "--offline", "--out", str(out), "--json", str(out / "extra.json"), "--quiet"]) == 0
    doc = json.loads((out / "paper.json").read_text())
    return out, {r["name"]: r for r in doc["runs"]}


def test_results_folder_holds_json_markdown_and_the_four_figures(results: tuple[Path, dict[str, Any]]) -> None:
    out, runs = results
    assert len(runs) == 14
    assert json.loads((out / "extra.json").read_text())["runs"]
    md = (out / "paper.md").read_text()
    assert "Experiment 1" in md and "Experiment 2" in md and "56.04" in md
    for fig in ("fig7_paths", "fig8_force", "fig9_sigma", "fig10_impedance_sets"):
        assert (out / f"{fig}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_every_run_reports_the_interface_keys(results: tuple[Path, dict[str, Any]]) -> None:
    for r in results[1].values():
        for key in (
            "law",
            "payload_mass",
            "impedance",
            "max_free_deviation_mm",
            "impact_force_n",
            "contact_lost_s",
            "samples",
            "duration_s",
        ):
            assert key in r
        assert set(r["impedance"]) == {"mass", "damping", "stiffness"}
        for phase in ("free", "impact", "contact"):
            assert set(r["sigma"][phase]) == {"rms", "max"}
        assert r["samples"] == 20000 and r["duration_s"] == pytest.approx(20.0)


@pytest.mark.parametrize("payload", [0, 6])
def test_free_space_deviation_orders_the_laws_as_table_1(results: tuple[Path, dict[str, Any]], payload: int) -> None:
    dev = {
        law: results[1][f"{law}_payload{payload}"]["max_free_deviation_mm"]
        for law in ("db_ic", "im_ic", "pb_ic", "imc_tde")
    }
    assert dev["db_ic"] > 10.0 and dev["im_ic"] > 10.0  # tens of mm
    assert dev["pb_ic"] < 1.0  # well under 1 mm
    assert dev["imc_tde"] < dev["pb_ic"] / 10.0  # less again


def test_proposed_law_keeps_contact_with_the_payload_and_has_the_smallest_sigma(
    results: tuple[Path, dict[str, Any]],
) -> None:
    runs = results[1]
    tde = runs["imc_tde_payload6"]
    assert tde["contact_lost_s"] == 0.0
    for law in ("db_ic", "im_ic", "pb_ic"):
        other = runs[f"{law}_payload6"]
        for phase in ("free", "contact"):
            if other["sigma"][phase]["rms"] is not None:
                assert max(tde["sigma"][phase]["rms"]) < max(other["sigma"][phase]["rms"])
    # DB-IC and IM-IC cannot do the task: they never or hardly touch the wall from 6 s to 15 s.
    assert runs["db_ic_payload6"]["contact_lost_s"] > 5.0 and runs["im_ic_payload6"]["contact_lost_s"] > 5.0


def test_proposed_law_realises_all_four_impedance_sets(results: tuple[Path, dict[str, Any]]) -> None:
    for key in "abcd":
        r = results[1][f"imc_tde_impedance_{key}"]
        assert r["contact_lost_s"] == 0.0
        assert max(r["sigma"]["free"]["rms"]) < 0.01 and max(r["sigma"]["contact"]["rms"]) < 0.05
