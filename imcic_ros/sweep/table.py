"""A sweep's tidy table (one row per run: every input parameter and every report figure as a
column), its files `runs.parquet` and `runs.csv`, and `summary.md`.

Columns, in order:
- `run` (its index in the sweep), `key` (the configuration's hash), `profile`, `error` (null, or
  why the run was refused or failed: its figures are then null), `run_s` and `cpu_s` (the run's
  wall and CPU time, s);
- every parameter of both nodes as `controller.NAME` / `sim.NAME`; an array of fixed length as
  one column per element, `NAME[0]`, `NAME[1]`; one of free length (the trajectory's knots) as
  its JSON text;
- `model_mass_error_pct`: 100·(1 − Σ model.link_masses / Σ arm.link_masses), the controller's
  model error (10 % by default), derived from the two parameters;
- every figure of the report (docs/interface.md, "Reports") that is a number: `max_free_deviation_mm`,
  `first_contact_s`, `contact_threshold_n`, `impact_force_n`, `contact_lost_s`, `samples`,
  `duration_s`, `saturated_steps`, `max_abs_torque_nm[0|1]`, and `sigma.PHASE.STAT.AXIS`,
  `sigma_true.PHASE.STAT.AXIS` (STAT rms | max, AXIS x | y) with `.norm` = √(x² + y²) for rms.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from imcic_ros.analysis import PHASES
from imcic_ros.core.parameters import CONTROLLER_NODE, SIM_NODE, specs
from imcic_ros.core.paramspec import ParamSpec
from imcic_ros.errors import ImcicError, ParameterError
from imcic_ros.sweep.grid import NODES, Configuration

__all__ = [
    "FIGURES",
    "build_table",
    "column_of",
    "read_table",
    "series_of",
    "summary_markdown",
    "sweep_meta",
    "write_table",
]

_SCALAR_FIGURES = (
    "max_free_deviation_mm",
    "first_contact_s",
    "contact_threshold_n",
    "impact_force_n",
    "contact_lost_s",
    "samples",
    "duration_s",
    "saturated_steps",
)
_INT_FIGURES = ("samples", "saturated_steps")


def _sigma_columns(kind: str) -> list[str]:
    out = []
    for phase in PHASES:
        for stat in ("rms", "max"):
            out += [f"{kind}.{phase}.{stat}.x", f"{kind}.{phase}.{stat}.y"]
            if stat == "rms":
                out.append(f"{kind}.{phase}.rms.norm")
    return out


#: The report's figures, as columns.
FIGURES: tuple[str, ...] = (
    *_SCALAR_FIGURES,
    "max_abs_torque_nm[0]",
    "max_abs_torque_nm[1]",
    *_sigma_columns("sigma"),
    *_sigma_columns("sigma_true"),
)


def column_of(node: str, name: str) -> str:
    """The column of parameter `name` of node `node` ("controller" | "sim"), its first element's
    for an array of fixed length."""
    spec = specs(NODES[node])[name]
    return f"{node}.{name}[0]" if spec.kind.endswith("_array") and spec.length else f"{node}.{name}"


def _param_columns(node: str, spec: ParamSpec, value: Any) -> dict[str, Any]:
    base = f"{node}.{spec.name}"
    if spec.kind.endswith("_array"):
        if spec.length:
            vals = (
                list(value) if isinstance(value, (list, tuple)) and len(value) == spec.length else [None] * spec.length
            )
            return {f"{base}[{i}]": _convert(spec, v) for i, v in enumerate(vals)}
        return {base: json.dumps(value)}
    return {base: _convert(spec, value)}


def _convert(spec: ParamSpec, v: Any) -> Any:
    """The value as the column's type, or None where it is not one (a refused value)."""
    try:
        if spec.kind.startswith("double"):
            return float(v)
        if spec.kind == "integer":
            return None if isinstance(v, bool) else int(v) if float(v) == int(v) else None
        if spec.kind == "bool":
            return v if isinstance(v, bool) else None
        return str(v)
    except (TypeError, ValueError):
        return None


def _inputs(config: Configuration) -> dict[str, Any]:
    try:
        ctl, sim = config.values()
    except ParameterError:  # a refused set: the raw values as far as they are of their type
        from imcic_ros.core.profiles import profile

        p = profile(config.profile)
        ctl = {**p.values(CONTROLLER_NODE), **config.controller}
        sim = {**p.values(SIM_NODE), **config.sim}
        if config.duration is not None:
            sim["duration"] = config.duration
    row: dict[str, Any] = {}
    for node, values in (("controller", ctl), ("sim", sim)):
        for spec in specs(NODES[node]).values():
            row.update(_param_columns(node, spec, values.get(spec.name)))
    try:
        model, plant = sum(map(float, ctl["model.link_masses"])), sum(map(float, sim["arm.link_masses"]))
        row["model_mass_error_pct"] = 100.0 * (1.0 - model / plant)
    except (TypeError, ValueError, ZeroDivisionError):
        row["model_mass_error_pct"] = None
    return row


def _figures(report: Mapping[str, Any] | None) -> dict[str, Any]:
    row: dict[str, Any] = dict.fromkeys(FIGURES)
    if report is None:
        return row
    for key in _SCALAR_FIGURES:
        row[key] = report.get(key)
    torque = report.get("max_abs_torque_nm")
    if torque is not None:
        row["max_abs_torque_nm[0]"], row["max_abs_torque_nm[1]"] = torque
    for kind in ("sigma", "sigma_true"):
        by_phase = report.get(kind) or {}
        for phase in PHASES:
            for stat in ("rms", "max"):
                pair = (by_phase.get(phase) or {}).get(stat)
                if pair is None:
                    continue
                row[f"{kind}.{phase}.{stat}.x"], row[f"{kind}.{phase}.{stat}.y"] = pair
                if stat == "rms":
                    row[f"{kind}.{phase}.rms.norm"] = math.hypot(*pair)
    return row


def build_table(
    configs: Sequence[Configuration], keys: Sequence[str], results: Sequence[Mapping[str, Any]], meta: Mapping[str, Any]
) -> Any:
    """The pyarrow Table of a sweep (module docstring), with `meta` as JSON in its schema metadata
    under b"imcic_sweep"."""
    import pyarrow as pa

    rows = []
    for i, (config, key, result) in enumerate(zip(configs, keys, results)):
        row: dict[str, Any] = {
            "run": i,
            "key": key,
            "profile": config.profile,
            "error": result.get("error"),
            "run_s": result.get("run_s"),
            "cpu_s": result.get("cpu_s"),
        }
        row.update(_inputs(config))
        row.update(_figures(result.get("report")))
        rows.append(row)
    columns = list(rows[0]) if rows else ["run", "key", "profile", "error", "run_s", "cpu_s", *FIGURES]
    types: dict[str, Any] = {"run": pa.int64(), "key": pa.string(), "profile": pa.string(), "error": pa.string()}
    for node in NODES:
        for spec in specs(NODES[node]).values():
            kind = {"double": pa.float64(), "double_array": pa.float64(), "integer": pa.int64(), "bool": pa.bool_()}
            t = (
                kind.get(spec.kind, pa.string())
                if not (spec.kind.endswith("_array") and not spec.length)
                else pa.string()
            )
            for col in _param_columns(node, spec, spec.default):
                types[col] = t
    types.update({k: pa.int64() for k in _INT_FIGURES})
    arrays = {c: pa.array([r[c] for r in rows], type=types.get(c, pa.float64())) for c in columns}
    table = pa.table(arrays)
    return table.replace_schema_metadata({b"imcic_sweep": json.dumps(meta).encode()})


def write_table(table: Any, out_dir: Path) -> dict[str, Path]:
    """runs.parquet and runs.csv of `table` in `out_dir`."""
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

    out_dir.mkdir(parents=True, exist_ok=True)
    parquet, csv = out_dir / "runs.parquet", out_dir / "runs.csv"
    pq.write_table(table, parquet)
    pacsv.write_csv(table, csv)
    return {"runs.parquet": parquet, "runs.csv": csv}


def read_table(path: Path) -> Any:
    """The table of a runs.parquet, and its sweep metadata under `.schema.metadata`."""
    import pyarrow.parquet as pq

    try:
        return pq.read_table(path)
    except (OSError, ValueError) as err:
        raise ImcicError(f"cannot read the sweep table {path}: {err}") from err


def sweep_meta(table: Any) -> dict[str, Any]:
    """The metadata `build_table` stored (swept columns, profile, salt)."""
    raw = (table.schema.metadata or {}).get(b"imcic_sweep")
    return json.loads(raw) if raw else {}


def series_of(d: Mapping[str, Sequence[Any]], meta: Mapping[str, Any]) -> list[str]:
    """Each row's line in the plots and the summary: its law, and `NAME=value` of the other
    series parameters of the sweep (meta["series"], e.g. tde.estimator) where they vary."""
    others = [c for c in meta.get("series", []) if c != "controller.law" and c in d and len(set(d[c])) > 1]
    return [
        ", ".join([str(law), *(f"{c.split('.', 1)[1]}={d[c][i]}" for c in others)])
        for i, law in enumerate(d["controller.law"])
    ]


def _fmt(v: Any) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    if isinstance(v, float):
        return f"{v:.3g}"
    return str(v)


def _median(vals: Sequence[float]) -> float | None:
    vals = sorted(v for v in vals if v is not None and math.isfinite(v))
    if not vals:
        return None
    mid = len(vals) // 2
    return vals[mid] if len(vals) % 2 else 0.5 * (vals[mid - 1] + vals[mid])


#: The figures the summary and the plots lead with: (column, label).
KEY_FIGURES: tuple[tuple[str, str], ...] = (
    ("contact_lost_s", "contact lost in the slide, s"),
    ("sigma_true.contact.rms.norm", "‖σ_true‖ contact RMS, N"),
    ("sigma.contact.rms.norm", "‖σ‖ contact RMS (measured), N"),
    ("max_free_deviation_mm", "max free deviation, mm"),
)


def summary_markdown(table: Any, elapsed_s: float | None = None, ran: int | None = None) -> str:
    """summary.md: what was swept, and per law and per value of each swept parameter the
    median and the worst of the key figures; the failed runs with their errors."""
    meta = sweep_meta(table)
    d = table.to_pydict()
    n = table.num_rows
    errors = [(d["run"][i], d["error"][i]) for i in range(n) if d["error"][i]]
    swept = [c for c in meta.get("swept", []) if c in d]
    lines = [f"# Sweep: {n} runs under the `{meta.get('profile', '?')}` profile", ""]
    lines.append(f"{len(errors)} failed or refused (their figures are empty).")
    if elapsed_s is not None:
        lines.append(f"{ran if ran is not None else n} run now in {elapsed_s:.1f} s; the others from the cache.")
    lines.append(f"Package: {meta.get('salt', '?')}. Table: runs.parquet / runs.csv, one row per run.")
    lines += ["", "## Swept", ""]
    for col in swept:
        values = sorted({v for v in d[col] if v is not None}, key=lambda v: (isinstance(v, str), v))
        lines.append(f"- `{col}`: {', '.join(_fmt(v) for v in values)}")
    d["series"] = series_of(d, meta)
    laws = list(dict.fromkeys(d["series"]))
    heads = [label for _, label in KEY_FIGURES]
    lines += ["", "## Per law (median / worst over the sweep)", ""]
    lines.append("| law | runs | failed | " + " | ".join(heads) + " |")
    lines.append("| --- " * (3 + len(heads)) + "|")
    for law in laws:
        idx = [i for i in range(n) if d["series"][i] == law]
        cells = []
        for col, _ in KEY_FIGURES:
            vals = [d[col][i] for i in idx if d[col][i] is not None]
            cells.append(f"{_fmt(_median(vals))} / {_fmt(max(vals) if vals else None)}")
        failed = sum(1 for i in idx if d["error"][i])
        lines.append(f"| {law} | {len(idx)} | {failed} | " + " | ".join(cells) + " |")
    for col in swept:
        if col == "controller.law":
            continue
        values = sorted({v for v in d[col] if v is not None}, key=lambda v: (isinstance(v, str), v))
        lines += ["", f"## Against `{col}`: median contact lost s / median ‖σ_true‖ contact RMS N", ""]
        lines.append(f"| `{col}` | " + " | ".join(laws) + " |")
        lines.append("| --- " * (1 + len(laws)) + "|")
        for v in values:
            cells = []
            for law in laws:
                idx = [i for i in range(n) if d[col][i] == v and d["series"][i] == law]
                lost = _median([d["contact_lost_s"][i] for i in idx])
                sig = _median([d["sigma_true.contact.rms.norm"][i] for i in idx])
                cells.append(f"{_fmt(lost)} / {_fmt(sig)}")
            lines.append(f"| {_fmt(v)} | " + " | ".join(cells) + " |")
    if errors:
        lines += ["", "## Failed or refused runs", ""]
        for run, err in errors[:50]:
            lines.append(f"- run {run}: {err}")
        if len(errors) > 50:
            lines.append(f"- … and {len(errors) - 50} more (the `error` column)")
    return "\n".join(lines) + "\n"
