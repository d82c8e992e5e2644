"""The documented, repeatable gain tuning: the paper tuned "each control to minimise σ under
10 % model error" (Section IV-A) without saying how; this is how this project does it.

Procedure (deterministic, noise-free, no payload, the controller's 10 % mass error, the
scenario's task; `imcic tune` runs it):
- objective J = √(mean over the run of σx² + σy²), N, from the same analysis as every report;
  a run that saturates the torque or leaves the stable range scores +inf;
- PB-IC: Kp = ωn², Kv = 2ζωn on the grid ωn ∈ {50 … 300} rad/s, ζ ∈ {0.7, 1, 1.5}. ωn stops
  at 300 rad/s, ωs/20 for the 1 kHz loop (a common sampled-data bound; beyond it the
  inner loop is no longer a continuous-time design);
- IM-IC: Kp ∈ {1, 100, 1000, 10⁴, 3·10⁴} 1/s², Kv ∈ {1, 10, 100, 300} 1/s (Kp·L must stay below
  about Bd/Md = 45 1/s, see im_ic.py);
- proposed: M̄x ∈ {0.3, 0.4, … 0.9} × the upper end of the stable range that the controller
  checks (2.62 kg with the scenario's model), keeping a 10 % margin to the boundary; λ = 0. The
  low-pass filter only lowers the effective M̄x without noise (eq. (43)), so λ is a noise
  parameter, swept in the noise study, not here.
The winners are the defaults in `parameters.py`; `imcic tune` prints the whole table, so a
change of scenario can be re-tuned the same way.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterable, Mapping
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import ImcicError

__all__ = ["Candidate", "candidates", "score", "tune"]


@dataclass(frozen=True)
class Candidate:
    """One set of gains for one law (controller parameter overrides)."""

    law: str
    params: Mapping[str, Any]

    def label(self) -> str:
        return ", ".join(f"{k}={v[0] if isinstance(v, list) else v:g}" for k, v in self.params.items())


def candidates(laws: Iterable[str] = ("pb_ic", "im_ic", "imc_tde")) -> list[Candidate]:
    """The grid of the procedure above, per law."""
    out: list[Candidate] = []
    for law in laws:
        if law == "pb_ic":
            for wn, zeta in itertools.product((50.0, 100.0, 150.0, 200.0, 250.0, 300.0), (0.7, 1.0, 1.5)):
                out.append(Candidate(law, {"pb_ic.kp": [wn * wn] * 2, "pb_ic.kv": [2 * zeta * wn] * 2}))
        elif law == "im_ic":
            for kp, kv in itertools.product((1.0, 100.0, 1000.0, 10000.0, 30000.0), (1.0, 10.0, 100.0, 300.0)):
                out.append(Candidate(law, {"im_ic.kp": [kp] * 2, "im_ic.kv": [kv] * 2}))
        elif law == "imc_tde":
            from .controller import ImpedanceController
            from .laws import ImcTde

            limit = ImcTde.stable_range(ImpedanceController({"law": "pb_ic"}).settings.law_config)[1]
            for frac in (0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9):
                out.append(Candidate(law, {"tde.mbar": [round(frac * limit, 2)] * 2, "tde.lpf_cutoff": 0.0}))
        else:
            raise ImcicError(f"no tuning grid for law {law!r} (DB-IC has no gains of its own)")
    return out


def score(candidate: Candidate, sim_values: Mapping[str, Any] | None = None) -> tuple[float, dict[str, Any]]:
    """(J, report) of one candidate; J = +inf for a saturated, unstable or rejected set."""
    from .analysis import analyze
    from .simulation import simulate

    try:
        run = simulate({"law": candidate.law, **candidate.params}, sim_values or {})
    except ImcicError as err:
        return math.inf, {"error": str(err)}
    imp = run.controller.settings.law_config.impedance
    sigma = run.samples.sigma(imp)
    report = analyze(run.samples, imp)
    j = float(np.sqrt(np.mean(np.sum(sigma**2, axis=1))))
    if run.controller.saturated_steps or run.controller.faults or not math.isfinite(j):
        j = math.inf
    report["saturated_steps"] = run.controller.saturated_steps
    return j, report


def _score_star(args: tuple[Candidate, Mapping[str, Any] | None]) -> tuple[float, dict[str, Any]]:
    return score(*args)


def tune(
    laws: Iterable[str] = ("pb_ic", "im_ic", "imc_tde"),
    jobs: int = 2,
    progress: Callable[[int, int], None] | None = None,
) -> dict[str, list[tuple[Candidate, float]]]:
    """law → [(candidate, J)], best first."""
    grid = candidates(laws)
    results: list[tuple[float, dict[str, Any]]] = []
    with ProcessPoolExecutor(max_workers=max(1, jobs)) as pool:
        for i, res in enumerate(pool.map(_score_star, [(c, None) for c in grid])):
            results.append(res)
            if progress:
                progress(i + 1, len(grid))
    table: dict[str, list[tuple[Candidate, float]]] = {}
    for cand, (j, _) in zip(grid, results):
        table.setdefault(cand.law, []).append((cand, j))
    for rows in table.values():
        rows.sort(key=lambda r: r[1])
    return table
