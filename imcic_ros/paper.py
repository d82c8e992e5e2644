"""SCENARIO.md's experiments 1 and 2, their reports and the results folder.

Experiment 1 (Section IV-B): the four laws under the controller's 10 % mass error, without
and with the 6 kg payload (carried from t = 0, unknown to the controller). Experiment 2
(Section IV-C): the proposed law under four impedance sets, no payload (*assumed*: the paper
does not say whether Fig. 10 carries the payload).

The results folder holds `paper.json` ({"runs": [...]}, INTERFACE.md's keys), `paper.md`
(the tables beside the paper's figures) and `fig7_paths.png` … `fig10_impedance_sets.png`.
The same writer serves the offline runs and, later, the runs recorded through ROS.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .analysis import Samples, analyze
from .errors import ImcicError

__all__ = ["PAPER_FIGURES", "Experiment", "experiments", "run_offline", "run_ros", "write_results"]

#: The paper's own figures (its trajectory differs from ours: compare order and ratios).
PAPER_FIGURES: dict[str, Any] = {
    "max_free_deviation_mm": {"db_ic": 56.04, "im_ic": 55.97, "pb_ic": 0.6, "imc_tde": 0.02},
    "impact_force_n_payload": {"pb_ic": 75.6, "imc_tde": 60.2},
    "keeps_contact_6_15_payload": {"db_ic": False, "im_ic": False, "pb_ic": False, "imc_tde": True},
}

LAW_TITLES = {"db_ic": "DB-IC", "pb_ic": "PB-IC", "im_ic": "IM-IC", "imc_tde": "Proposed (IMC+TDE)"}

IMPEDANCE_SETS: dict[str, tuple[float, float]] = {
    # name: (Bd N·s/m, Kd N/m), Md = 20 kg; (b) is *assumed* (cut from the paper's text).
    "a": (900.0, 400.0),
    "b": (900.0, 1000.0),
    "c": (1200.0, 1000.0),
    "d": (1200.0, 2000.0),
}


@dataclass(frozen=True)
class Experiment:
    """One run: a name, its group ("laws" or "impedance") and the parameter overrides."""

    name: str
    group: str
    controller: dict[str, Any]
    sim: dict[str, Any] = field(default_factory=dict)
    label: str = ""

    @property
    def law(self) -> str:
        return str(self.controller["law"])

    @property
    def payload_mass(self) -> float:
        return float(self.sim.get("payload_mass", 0.0))


def experiments(laws: Sequence[str] = ("db_ic", "pb_ic", "im_ic", "imc_tde")) -> list[Experiment]:
    """Experiments 1 and 2 of SCENARIO.md (12 runs with all four laws), plus PB-IC at the
    paper-like inner-loop bandwidth with and without the payload (2 runs)."""
    out = []
    for payload in (0.0, 6.0):
        for law in laws:
            out.append(Experiment(f"{law}_payload{payload:g}", "laws", {"law": law}, {"payload_mass": payload}))
        if "pb_ic" in laws:
            # Beyond the paper: PB-IC with the inner-loop bandwidth whose free-space deviation
            # matches the paper's Table 1 (0.6 mm): ωn = 100 rad/s, ζ = 1, instead of the tuned 300.
            ctl = {"law": "pb_ic", "pb_ic.kp": [1e4, 1e4], "pb_ic.kv": [200.0, 200.0]}
            out.append(
                Experiment(
                    f"pb_ic_wn100_payload{payload:g}", "laws", ctl, {"payload_mass": payload}, "PB-IC, ωn = 100 rad/s"
                )
            )
    if "imc_tde" in laws:
        for key, (bd, kd) in IMPEDANCE_SETS.items():
            ctl = {"law": "imc_tde", "impedance.damping": [bd, bd], "impedance.stiffness": [kd, kd]}
            out.append(Experiment(f"imc_tde_impedance_{key}", "impedance", ctl))
    return out


def _run_one(exp: Experiment) -> tuple[dict[str, Any], Samples]:
    from .simulation import simulate

    run = simulate(exp.controller, exp.sim)
    imp = run.controller.settings.law_config.impedance
    meta = {
        "name": exp.name,
        "group": exp.group,
        "law": exp.law,
        "payload_mass": exp.payload_mass,
        "label": exp.label or LAW_TITLES.get(exp.law, exp.law),
    }
    report = analyze(run.samples, imp, meta)
    report["saturated_steps"] = run.controller.saturated_steps
    return report, run.samples


def run_offline(
    exps: Sequence[Experiment], jobs: int = 2, progress: Callable[[int, int], None] | None = None
) -> list[tuple[dict[str, Any], Samples]]:
    """Run every experiment in-process (`jobs` processes); (report, samples) in order."""
    if jobs <= 1:
        out = []
        for i, e in enumerate(exps):
            out.append(_run_one(e))
            if progress:
                progress(i + 1, len(exps))
        return out
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        out = []
        for i, res in enumerate(pool.map(_run_one, exps)):
            out.append(res)
            if progress:
                progress(i + 1, len(exps))
        return out


def run_ros(
    exps: Sequence[Experiment], out_dir: Path, progress: Callable[[int, int], None] | None = None
) -> list[tuple[dict[str, Any], Samples]]:
    """Run every experiment through the real nodes (lockstep, recorded), one bag per run in
    `out_dir/bags/NAME`, and analyse each bag alone; (report, samples) in order."""
    from .bag import analyze_segments
    from .runner import run_experiment

    out = []
    for i, e in enumerate(exps):
        result = run_experiment(out_dir / "bags" / e.name, controller=e.controller, sim=e.sim, progress=False)
        if result.bag is None:
            raise ImcicError(f"the run {e.name} left no bag: see {result.log_dir}")
        (report, samples), *rest = analyze_segments(result.bag)
        if rest:
            raise ImcicError(f"the run {e.name} changed parameters while it ran: {len(rest) + 1} segments")
        report.update(name=e.name, group=e.group, label=e.label or LAW_TITLES.get(e.law, e.law))
        out.append((report, samples))
        if progress:
            progress(i + 1, len(exps))
    return out


def _fmt(v: Any, digits: int = 3) -> str:
    if v is None:
        return "–"
    if isinstance(v, (list, tuple)):
        return " / ".join(_fmt(x, digits) for x in v)
    if isinstance(v, bool):
        return "yes" if v else "no"
    return f"{v:.{digits}g}" if abs(v) < 1e4 else f"{v:.3e}"


def markdown(reports: Sequence[dict[str, Any]]) -> str:
    """The results as Markdown: Table 1, Fig. 8, contact, σ per phase, and the paper's figures."""
    lines = ["# Paper reproduction (SCENARIO.md experiments 1 and 2)", ""]
    laws = [r for r in reports if r.get("group") == "laws"]
    if laws:
        lines += [
            "## Experiment 1: four laws, 10 % model error",
            "",
            "| law | payload kg | max free deviation mm (paper) | impact force N (paper, payload) | "
            "first contact s | contact lost 6–15 s | σ free RMS x / y N | σ impact RMS x / y N | "
            "σ contact RMS x / y N | σ contact max x / y N |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
        ]
        for r in laws:
            law = r["law"]
            paper_dev = (
                PAPER_FIGURES["max_free_deviation_mm"].get(law) if r["name"].startswith(law + "_payload") else None
            )
            paper_imp = PAPER_FIGURES["impact_force_n_payload"].get(law) if r["payload_mass"] > 0 else None
            s = r["sigma"]
            lines.append(
                f"| {r.get('label', law)} | {r['payload_mass']:g} | {_fmt(r['max_free_deviation_mm'])} "
                f"({_fmt(paper_dev)}) | {_fmt(r['impact_force_n'])} ({_fmt(paper_imp)}) | "
                f"{_fmt(r['first_contact_s'])} | {_fmt(r['contact_lost_s'])} s | {_fmt(s['free']['rms'])} | "
                f"{_fmt(s['impact']['rms'])} | {_fmt(s['contact']['rms'])} | {_fmt(s['contact']['max'])} |"
            )
        lines += [
            "",
            "Paper (its own trajectory, so compare order and ratios): max free deviation DB-IC 56.04 mm, "
            "IM-IC 55.97 mm, PB-IC 0.6 mm, proposed 0.02 mm; impact force with the payload proposed 60.2 N, "
            "PB-IC 75.6 N; only the proposed law keeps contact from 6 s to 15 s with the payload.",
            "",
        ]
    imp = [r for r in reports if r.get("group") == "impedance"]
    if imp:
        lines += [
            "## Experiment 2: the proposed law under four impedance sets (Md = 20 kg)",
            "",
            "| set | Bd N·s/m | Kd N/m | max free deviation mm | impact force N | contact lost 6–15 s | "
            "σ free RMS x / y N | σ impact RMS x / y N | σ contact RMS x / y N |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
        ]
        for r in imp:
            s = r["sigma"]
            lines.append(
                f"| {r['name'][-1]} | {r['impedance']['damping'][0]:g} | {r['impedance']['stiffness'][0]:g} | "
                f"{_fmt(r['max_free_deviation_mm'])} | {_fmt(r['impact_force_n'])} | {_fmt(r['contact_lost_s'])} s | "
                f"{_fmt(s['free']['rms'])} | {_fmt(s['impact']['rms'])} | {_fmt(s['contact']['rms'])} |"
            )
        lines.append("")
    return "\n".join(lines)


def write_results(
    out_dir: Path, results: Sequence[tuple[dict[str, Any], Samples]], json_path: Path | None = None, plots: bool = True
) -> dict[str, Path]:
    """Write paper.json, paper.md and the figures into `out_dir`; returns what was written."""
    out_dir.mkdir(parents=True, exist_ok=True)
    reports = [r for r, _ in results]
    written: dict[str, Path] = {}
    doc = {"runs": reports, "paper": PAPER_FIGURES}
    for path in {out_dir / "paper.json", *([json_path] if json_path else [])}:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(doc, indent=2, default=_json_default) + "\n")
        written[str(path)] = path
    md = out_dir / "paper.md"
    md.write_text(markdown(reports))
    written["paper.md"] = md
    if plots:
        from .plots import paper_figures

        written.update(paper_figures(out_dir, results))
    return written


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"{type(o).__name__} is not JSON serialisable")
