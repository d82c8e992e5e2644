"""The Markdown tables of the reports (imcic_ros/analysis/tables.py), from reports whose figures
are known: each cell where it belongs, "–" where a figure is missing."""

from __future__ import annotations

from dataclasses import replace

import pytest

from imcic_ros.analysis import PHASES, ByPhase, PhaseStats, Report
from imcic_ros.analysis.tables import bag_table, paper_tables
from imcic_ros.core.impedance import Impedance
from imcic_ros.errors import AnalysisError

PAPER = {"max_free_deviation_mm": {"imc_tde": 0.02}, "impact_force_n_payload": {"imc_tde": 60.2}}


def _report(rms: float = 0.5) -> Report:
    """Figures by construction: σ RMS [rms, 2·rms] N in every phase but impact, which has none."""
    stats = PhaseStats((rms, 2.0 * rms), (4.0 * rms, 8.0 * rms))
    return Report(
        impedance=Impedance(damping=(1200.0, 1200.0), stiffness=(2000.0, 2000.0)),
        max_free_deviation_mm=0.0123456,
        first_contact_s=3.904,
        contact_threshold_n=0.0,
        impact_force_n=61.23,
        contact_lost_s=0.0,
        contact_intervals=((3.904, 19.0),),
        task_windows=None,
        phases=ByPhase.of(lambda p: ()),
        sigma=ByPhase.of(lambda p: PhaseStats() if p == "impact" else stats),
        samples=20000,
        duration_s=20.0,
    )


def test_bag_table_has_one_row_per_segment_with_its_span_and_sigma() -> None:
    seg = replace(_report(), name="run1#0", law="imc_tde", payload_mass=6.0, t_start=0.0, t_end=6.507)
    rows = bag_table([seg, replace(seg, name="run1#1", law="pb_ic", t_start=6.507, t_end=8.0)]).splitlines()
    assert rows[0].startswith("| run | law | payload kg | t s |") and set(rows[1]) == {"|", " ", "-"}
    assert rows[2] == "| run1#0 | imc_tde | 6 | 0.000–6.507 | 0.0123 | 61.2 | 0 | 0.5 / 1 | – | 0.5 / 1 |"
    assert rows[3].startswith("| run1#1 | pb_ic | 6 | 6.507–8.000 |") and len(rows) == 4


def test_bag_table_asks_for_the_segment_metadata_it_needs() -> None:
    with pytest.raises(AnalysisError, match=r"has no name.*dataclasses.replace\(report, name=...\)"):
        bag_table([_report()])


def test_paper_tables_put_each_run_beside_the_papers_figures() -> None:
    laws = replace(_report(), name="imc_tde_payload6", group="laws", law="imc_tde", payload_mass=6.0, label="Prop")
    variant = replace(laws, name="imc_tde_variant", payload_mass=0.0, label="Prop variant", saturated_steps=3)
    imp = replace(_report(0.25), name="imc_tde_impedance_c", group="impedance", law="imc_tde", payload_mass=0.0)
    md = paper_tables([laws, variant, imp], PAPER)
    lines = md.splitlines()
    assert lines[0] == "# Paper reproduction (docs/scenario.md experiments 1 and 2), profile: paper"
    head = next(line for line in lines if line.startswith("| law |"))
    assert head.count("|") - 1 == 6 + len(PHASES) + 1 and "σ_true" not in md  # ideal sensors: no σ_true
    row = next(line for line in lines if line.startswith("| Prop |"))
    # The paper's deviation beside the law's own run, its impact force beside a run with the payload.
    assert row == (
        "| Prop | 6 | 0.0123 (0.02) | 61.2 (60.2) | 3.9 | 0 | 0.5 / 1 | – | 0.5 / 1 | 0.5 / 1 | 0.5 / 1 | – |"
    )
    assert next(line for line in lines if line.startswith("| Prop variant |")).startswith(
        "| Prop variant | 0 | 0.0123 (–) | 61.2 (–) |"
    )
    assert next(line for line in lines if line.startswith("| Prop variant |")).endswith(" | 3 |")
    assert "| c | 1200 | 2000 | 0.0123 | 61.2 | 0 | 0.25 / 0.5 | – | 0.25 / 0.5 |" in md


def test_paper_tables_add_sigma_true_under_a_profile_with_real_sensors() -> None:
    truth = ByPhase.of(lambda p: PhaseStats((0.125, 0.25), (1.0, 1.0)))
    run = replace(_report(), name="pb_ic_payload0", group="laws", law="pb_ic", payload_mass=0.0, profile="realistic")
    md = paper_tables([run, replace(run, name="pb_ic_old", sigma_true=truth)], PAPER)
    assert "profile: realistic" in md
    assert "| σ_true contact RMS x / y N | σ_true rest RMS x / y N | σ_true slide RMS x / y N |" in md
    # A run without the truth gets "–" in its σ_true cells; one with it, its figures.
    assert " | 0.5 / 1 | – | – | – | – |" in md and " | 0.125 / 0.25 | 0.125 / 0.25 | 0.125 / 0.25 | – |" in md
    assert "σ_true" not in paper_tables([replace(run, profile="paper", sigma_true=truth)], PAPER)
