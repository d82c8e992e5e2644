"""Every Markdown table of the project's reports, rendered from `Report`s: the paper's
(`paper_tables`: experiments 1 and 2 of docs/scenario.md beside the paper's own figures, which the
caller passes in) and the recorded runs' (`bag_table`: one row per segment of a bag)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from imcic_ros.analysis.phases import PHASES
from imcic_ros.analysis.report import ByPhase, PhaseStats, Report
from imcic_ros.errors import AnalysisError

__all__ = ["bag_table", "paper_tables"]

#: The phases whose σ_true the paper tables add under a profile with real sensors.
TRUE_PHASES = ("contact", "rest", "slide")
NONE = "–"


def _fmt(v: Any, digits: int = 3) -> str:
    """A figure in a table cell: `digits` significant digits, [x, y] as "x / y", None as "–"."""
    if v is None:
        return NONE
    if isinstance(v, (list, tuple)):
        return " / ".join(_fmt(x, digits) for x in v)
    if isinstance(v, bool):
        return "yes" if v else "no"
    return f"{v:.{digits}g}" if abs(v) < 1e4 else f"{v:.3e}"


def _sigma_cells(table: ByPhase[PhaseStats] | None, phases: Sequence[str]) -> list[str]:
    """The RMS of σ (or σ_true) x / y of each of `phases`, "–" where there is none."""
    return [_fmt(None if table is None else table[p].rms) for p in phases]


def _need(r: Report, field: str) -> Any:
    value = getattr(r, field)
    if value is None:
        raise AnalysisError(
            f"the report {r.name or r.label or '(unnamed)'} has no {field}, which its table needs: "
            f"set it with dataclasses.replace(report, {field}=...)"
        )
    return value


def _head(first: str, truth: bool, last: str = "") -> list[str]:
    """The header and rule of a paper table: `first` columns, σ RMS per phase (and σ_true in
    contact, rest and slide with `truth`), then `last`."""
    head = (
        f"| {first} | "
        + " | ".join(f"σ {p} RMS x / y N" for p in PHASES)
        + ("".join(f" | σ_true {p} RMS x / y N" for p in TRUE_PHASES) if truth else "")
        + f"{last} |"
    )
    return [head, "|" + " --- |" * (head.count("|") - 1)]


def paper_tables(reports: Sequence[Report], paper_figures: Mapping[str, Mapping[str, Any]]) -> str:
    """The paper's results as Markdown: Table 1, Fig. 8, contact, σ per phase beside the
    paper's figures (`paper_figures`: "max_free_deviation_mm" and "impact_force_n_payload",
    law → value, as `imcic_ros.paper.PAPER_FIGURES`). Reports of group "laws" make the table of
    experiment 1, of group "impedance" that of experiment 2; under a profile with real sensors
    σ is also given from the true state (σ_true)."""
    profile = [r.profile if r.profile is not None else "paper" for r in reports]
    truth = any(p != "paper" and r.sigma_true is not None for p, r in zip(profile, reports))
    title = f"# Paper reproduction (docs/scenario.md experiments 1 and 2), profile: {', '.join(sorted(set(profile)))}"
    lines = [title, ""]
    laws = [r for r in reports if r.group == "laws"]
    if laws:
        lines += [
            "## Experiment 1: four laws, 10 % model error",
            "",
            *_head(
                "law | payload kg | max free deviation mm (paper) | impact force N (paper, payload) | "
                "first contact s | contact lost in the slide s",
                truth,
                " | saturated steps",
            ),
        ]
        for r in laws:
            law, name, payload = str(_need(r, "law")), str(_need(r, "name")), float(_need(r, "payload_mass"))
            # The paper's deviation is of each law at its tuned gains, not of the variants.
            paper_dev = paper_figures["max_free_deviation_mm"].get(law) if name.startswith(law + "_payload") else None
            paper_imp = paper_figures["impact_force_n_payload"].get(law) if payload > 0 else None
            cells = [
                r.label if r.label is not None else law,
                f"{payload:g}",
                f"{_fmt(r.max_free_deviation_mm)} ({_fmt(paper_dev)})",
                f"{_fmt(r.impact_force_n)} ({_fmt(paper_imp)})",
                _fmt(r.first_contact_s),
                _fmt(r.contact_lost_s),
                *_sigma_cells(r.sigma, PHASES),
                *(_sigma_cells(r.sigma_true, TRUE_PHASES) if truth else []),
                NONE if r.saturated_steps is None else str(r.saturated_steps),
            ]
            lines.append("| " + " | ".join(cells) + " |")
        lines += [
            "",
            "Paper (its own trajectory, so compare order and ratios): max free deviation DB-IC 56.04 mm, "
            "IM-IC 55.97 mm, PB-IC 0.6 mm, proposed 0.02 mm; impact force with the payload proposed 60.2 N, "
            "PB-IC 75.6 N; only the proposed law keeps contact from 6 s to 15 s with the payload.",
            "",
        ]
    imp = [r for r in reports if r.group == "impedance"]
    if imp:
        lines += [
            "## Experiment 2: the proposed law under four impedance sets (Md = 20 kg)",
            "",
            *_head(
                "set | Bd N·s/m | Kd N/m | max free deviation mm | impact force N | contact lost in the slide s", truth
            ),
        ]
        for r in imp:
            cells = [
                str(_need(r, "name"))[-1],  # imc_tde_impedance_a … _d
                f"{float(r.impedance.damping[0]):g}",
                f"{float(r.impedance.stiffness[0]):g}",
                _fmt(r.max_free_deviation_mm),
                _fmt(r.impact_force_n),
                _fmt(r.contact_lost_s),
                *_sigma_cells(r.sigma, PHASES),
                *(_sigma_cells(r.sigma_true, TRUE_PHASES) if truth else []),
            ]
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def bag_table(reports: Sequence[Report]) -> str:
    """The reports of recorded runs (their segments, `imcic_ros.bags.reader.analyze_segments`)
    side by side, as Markdown: one row per segment, t its span of sim time in s."""
    rows = [
        "| run | law | payload kg | t s | max free deviation mm | impact force N | contact lost 6–15 s | "
        "σ free RMS x / y N | σ impact RMS x / y N | σ contact RMS x / y N |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in reports:
        s = r.sigma
        rows.append(
            f"| {_need(r, 'name')} | {_need(r, 'law')} | {float(_need(r, 'payload_mass')):g} | "
            f"{float(_need(r, 't_start')):.3f}–{float(_need(r, 't_end')):.3f} | "
            f"{_fmt(r.max_free_deviation_mm)} | {_fmt(r.impact_force_n)} | {_fmt(r.contact_lost_s)} | "
            f"{_fmt(s.free.rms)} | {_fmt(s.impact.rms)} | {_fmt(s.contact.rms)} |"
        )
    return "\n".join(rows)
