"""The documented, repeatable gain tuning: the paper tuned "each control to minimise σ under
10 % model error" (Section IV-A) without saying how; this is how this project does it.

Procedure (deterministic; `imcic tune --profile NAME` runs it): each law is tuned under the
profile it will run in (imcic_ros/core/profiles.py: sensors, noise, quantisation, delay), no
payload, the controller's 10 % mass error, the scenario's task.
- objective J = √(mean over the run of σx² + σy²), N, with σ from the TRUE state of the arm
  (`/imcic/ground_truth`; the measured σ of a noisy profile is mostly the noise of the
  differentiated velocity, which no gain can lower); a run that saturates the torque or
  faults scores +inf, as does a set the controller refuses;
- PB-IC: Kp = ωn², Kv = 2ζωn on ωn ∈ {30 … 1600} rad/s, ζ ∈ {0.5, 0.7, 1, 1.5}. The grid reaches
  past what the loop can take at 1 kHz (a sampled PD loop on a double integrator diverges at
  Kv·L = 2, i.e. ωn ≈ 1000 rad/s at ζ = 1, a little later through the 10 % light model), so
  what stops ωn is the loop itself: the sampling in `paper`, the period of delay and the
  quantisation noise amplified by Kv in `realistic`;
- IM-IC: Kp ∈ {1 … 10⁵} 1/s², Kv ∈ {1 … 1000} 1/s. In this project's reading of IM-IC
  (laws/im_ic.py) ẋ_r − ẋ = a_r·L, so Kv·L > 1 would command more than the impedance model's
  own acceleration: the inner loop would no longer track the model but amplify it (J keeps
  falling up to Kv = 3·10⁴ in `paper`, where IM-IC stops resembling the paper's IM-IC). Kv is
  therefore bounded by the reading, Kv·L ≤ 1, and docs/results.md says so;
- proposed: the effective TDE gain g·M̄x ∈ {0.25, 0.3, … 0.95, 1.05, 1.1} × the upper end of
  the stable range that the controller checks (2.62 kg with the scenario's model; M̄x = that / g;
  the last two the controller refuses), and the low-pass λ ∈ {0 (off), 3000, 1000, 300} rad/s
  of (41)–(43). Under a profile that names the variant `imc_tde_observer` (`profiles.py`;
  the `realistic` one), also the observer estimate of core/laws/tde_estimators.py with that
  variant's fixed settings (estimator, delay, velocity model): M̄x ∈ {2.5, 3.5, 5, 8} kg, its
  cut-offs tde.observer_cutoff ∈ {1, 3, 10, 30} rad/s and tde.imc_cutoff ∈ {100, 200, 400, 800}
  rad/s, scored by the same J; the winner of the law is the best of both grids.
A gain must also survive a better model and less friction: each candidate, best first, is run
again with the controller's model exact and the joints frictionless (8 s: approach, impact,
contact) and is rejected if it then saturates, faults or its J grows tenfold: a sampled loop
tuned onto its stability edge through the 10 % model error and the friction's damping
(PB-IC at Kv·L = 2 is stable only because the light model lowers the loop gain) is no design.
The winner of each law is the first robust candidate of least J (of those within 0.1 % of it,
the first in grid order: lower gains and no filter first); `imcic tune` prints the whole
table and the rejected candidates, and says whether the winner lies on the edge of its grid
(then the grid, not the loop, bounded it). The winners are the profile's gains (`profiles.py`; for
`paper` the parameter defaults).

A URDF arm (`imcic tune --robot NAME`, `tune_robot`): the task's runs in process
(sim/urdf/task_run.py, ideal sensors, no payload, the model 10 % light), J the same over x, y, z
of the base. The impedance is the paper's; the law's own gains are tuned in two stages: g·M̄x
∈ TDE_FRACTIONS × the top of the stable window against the operational inertia along the task
(the same M̄x on the three axes: the window's top is set by the smallest inertia, whatever the
axis), then, at the winning M̄x, the null-space posture's (K_n, B_n) ∈ ROBOT_POSTURES. Each
winner must also survive an exact model and frictionless joints (8 s), as above; the chosen
values are `imcic_ros.paper.robots.ROBOT_GAINS`.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from imcic_ros.analysis import Report, analyze, contact_threshold_from
from imcic_ros.core.controller import ImpedanceController
from imcic_ros.core.impedance import impedance_error
from imcic_ros.core.laws import ImcTde, law_class
from imcic_ros.core.laws.imc_tde import filter_gain
from imcic_ros.core.parameters import CONTROLLER_NODE, SIM_NODE
from imcic_ros.core.profiles import experiment_profile
from imcic_ros.core.profiles import profile as get_profile
from imcic_ros.core.robot.tasks import default_urdf_dir, robot_task
from imcic_ros.errors import ImcicError
from imcic_ros.sim.simulation import simulate
from imcic_ros.sim.urdf.task_run import TaskRunSettings, run_task

__all__ = [
    "GRIDS",
    "PB_IC_OMEGAS",
    "ROBOT_POSTURES",
    "Candidate",
    "TuningResult",
    "candidates",
    "robot_score",
    "score",
    "tune",
    "tune_robot",
]

PB_IC_OMEGAS = (30.0, 50.0, 70.0, 100.0, 150.0, 200.0, 300.0, 400.0, 600.0, 800.0, 1000.0, 1300.0, 1600.0)
PB_IC_ZETAS = (0.5, 0.7, 1.0, 1.5)
IM_IC_KP = (1.0, 100.0, 1000.0, 1e4, 3e4, 1e5)
IM_IC_KV = (1.0, 10.0, 100.0, 300.0, 1000.0)
#: × the top of the stable range: 0.25 … 0.95, then 1.05 and 1.1, which the controller refuses
#: (J = +inf): the grid reaches past the stability limit so that the limit, not the grid,
#: bounds the optimum; 1.0 itself is left out, a gain on the limit has no margin at all.
TDE_FRACTIONS = (*(round(0.25 + 0.05 * i, 2) for i in range(15)), 1.05, 1.1)
TDE_CUTOFFS = (0.0, 3000.0, 1000.0, 300.0)
#: The observer variant's grid (tde.mbar kg, tde.observer_cutoff and tde.imc_cutoff rad/s).
OBSERVER_MBARS = (2.5, 3.5, 5.0, 8.0)
OBSERVER_CUTOFFS = (1.0, 3.0, 10.0, 30.0)
OBSERVER_IMC_CUTOFFS = (100.0, 200.0, 400.0, 800.0)
OBSERVER_VARIANT = "imc_tde_observer"
TIE = 1e-3  # J within 0.1 % of the least: a tie, decided by the grid order


@dataclass(frozen=True)
class Candidate:
    """One set of gains for one law (controller parameter overrides) and its grid position."""

    law: str
    params: Mapping[str, Any]
    grid: tuple[int, ...] = ()  # index along each grid axis
    shape: tuple[int, ...] = ()  # size of each grid axis

    def label(self) -> str:
        def text(v: Any) -> str:
            v = v[0] if isinstance(v, list) else v
            return v if isinstance(v, str) else f"{v:g}"

        return ", ".join(f"{k}={text(v)}" for k, v in self.params.items())

    def on_edge(self) -> bool:
        """Does this candidate sit at the end of one of its grid axes?"""
        return any(i in (0, n - 1) and n > 1 for i, n in zip(self.grid, self.shape))


def _pb_ic_grid(profile: str) -> list[Candidate]:
    shape = (len(PB_IC_OMEGAS), len(PB_IC_ZETAS))
    out = []
    for (i, wn), (j, zeta) in itertools.product(enumerate(PB_IC_OMEGAS), enumerate(PB_IC_ZETAS)):
        params = {"pb_ic.kp": [wn * wn] * 2, "pb_ic.kv": [2 * zeta * wn] * 2}
        out.append(Candidate("pb_ic", params, (i, j), shape))
    return out


def _im_ic_grid(profile: str) -> list[Candidate]:
    shape = (len(IM_IC_KP), len(IM_IC_KV))
    return [
        Candidate("im_ic", {"im_ic.kp": [kp] * 2, "im_ic.kv": [kv] * 2}, (i, j), shape)
        for (i, kp), (j, kv) in itertools.product(enumerate(IM_IC_KP), enumerate(IM_IC_KV))
    ]


def _imc_tde_grid(profile: str) -> list[Candidate]:
    values = get_profile(profile).values(CONTROLLER_NODE)
    config = ImpedanceController({**values, "law": "pb_ic"}).settings.law_config
    limit = ImcTde.stable_range(config)[1]
    out = []
    for (i, frac), lam in itertools.product(enumerate(TDE_FRACTIONS), TDE_CUTOFFS):
        mbar = round(frac * limit / filter_gain(lam, config.period), 3)
        tde: dict[str, Any] = {"tde.mbar": [mbar] * 2, "tde.lpf_cutoff": lam}
        # λ is a choice among filters, not an ordered range to extend: only M̄x has edges.
        out.append(Candidate("imc_tde", tde, (i,), (len(TDE_FRACTIONS),)))
    return out + _observer_grid(profile)


def _observer_grid(profile: str) -> list[Candidate]:
    """The observer variant's candidates under `profile` (none if it names no such variant)."""
    variant = get_profile(profile).variants.get(OBSERVER_VARIANT)
    if variant is None:
        return []
    fixed = {k: variant[k] for k in ("tde.estimator", "tde.delay_steps", "tde.velocity_model")}
    axes = (OBSERVER_MBARS, OBSERVER_CUTOFFS, OBSERVER_IMC_CUTOFFS)
    shape = tuple(len(a) for a in axes)
    out = []
    for (i, mbar), (j, lam_h), (n, lam_e) in itertools.product(*(enumerate(a) for a in axes)):
        params = {**fixed, "tde.mbar": [mbar] * 2, "tde.observer_cutoff": lam_h, "tde.imc_cutoff": lam_e}
        out.append(Candidate("imc_tde", params, (i, j, n), shape))
    return out


#: law name → its grid under a profile, in the order tuned; a law without a grid is not tuned.
GRIDS: Mapping[str, Callable[[str], list[Candidate]]] = {
    "pb_ic": _pb_ic_grid,
    "im_ic": _im_ic_grid,
    "imc_tde": _imc_tde_grid,
}


def candidates(laws: Iterable[str] | None = None, profile: str = "paper") -> list[Candidate]:
    """The grid of the procedure above, per law of `laws` (default: every law in `GRIDS`)."""
    out: list[Candidate] = []
    for law in GRIDS if laws is None else laws:
        cls = law_class(law)  # an unknown name: UnknownLawError lists the known laws
        if law not in GRIDS:
            why = "it has no gains of its own" if not cls.parameters else "add one to imcic_ros.tuning.GRIDS"
            raise ImcicError(
                f"no tuning grid for law {law!r} ({cls.title}): {why}; the laws with a grid are {', '.join(GRIDS)}"
            )
        out.extend(GRIDS[law](profile))
    return out


def score(candidate: Candidate, profile: str = "paper") -> tuple[float, Report | None]:
    """(J, report) of one candidate under `profile`; J = +inf for a saturated, faulted or
    refused set, and the report None for a refused one (there is no run to report on)."""
    prof = get_profile(profile)
    try:
        run = simulate({**prof.controller, "law": candidate.law, **candidate.params}, dict(prof.sim))
    except ImcicError:
        return math.inf, None
    imp = run.controller.settings.law_config.impedance
    sigma = run.samples.sigma_true(imp) if run.samples.has_truth else run.samples.sigma(imp)
    report = analyze(run.samples, imp, contact_threshold=contact_threshold_from(run.sim_values))
    j = float(np.sqrt(np.nanmean(np.sum(sigma**2, axis=1))))
    if run.controller.saturated_steps or run.controller.faults or not math.isfinite(j):
        j = math.inf
    return j, replace(report, saturated_steps=run.controller.saturated_steps)


def _score_star(args: tuple[Candidate, str]) -> tuple[float, Report | None]:
    return score(*args)


ROBUST_DURATION_S = 8.0


def robust(candidate: Candidate, j: float, profile: str = "paper") -> bool:
    """Does `candidate` (J = j under the scenario's model error) also work with an exact model
    and frictionless joints?"""
    prof = get_profile(profile)
    sim = prof.values(SIM_NODE)
    exact = {"model.link_masses": list(sim["arm.link_masses"]), "model.link_lengths": list(sim["arm.link_lengths"])}
    try:
        ctl = {**prof.controller, "law": candidate.law, **candidate.params, **exact}
        frictionless = {"friction.coulomb": [0.0, 0.0], "friction.viscous": [0.0, 0.0]}
        run = simulate(ctl, {**prof.sim, **frictionless}, ROBUST_DURATION_S)
    except ImcicError:
        return False
    imp = run.controller.settings.law_config.impedance
    sigma = run.samples.sigma_true(imp)
    j_exact = float(np.sqrt(np.nanmean(np.sum(sigma**2, axis=1))))
    return not run.controller.saturated_steps and not run.controller.faults and j_exact < 10.0 * j + 1.0


@dataclass(frozen=True)
class TuningResult:
    """The scored grid of one law, best first."""

    law: str
    rows: Sequence[tuple[Candidate, float]]

    order: Sequence[Candidate] = ()  # the grid order, for ties
    rejected: Sequence[Candidate] = ()  # not robust to an exact model (see `robust`)

    @property
    def best(self) -> tuple[Candidate, float] | None:
        """The winner, or None when no candidate is stable and robust."""
        rows = [(c, j) for c, j in self.rows if math.isfinite(j) and all(c is not r for r in self.rejected)]
        if not rows:
            return None
        j_min = rows[0][1]
        ties = [(c, j) for c, j in rows if j <= j_min * (1.0 + TIE)]
        rank = {id(c): i for i, c in enumerate(self.order)}
        return min(ties, key=lambda r: rank.get(id(r[0]), 0))

    def verdict(self) -> str:
        """Where the optimum lies: inside the grid, on its edge, or nowhere."""
        if self.best is None:
            return "no stable candidate: every set of the grid saturates, faults or is refused"
        cand, _ = self.best
        if cand.on_edge():
            return "on the edge of the grid: the grid, not the loop, bounded this optimum"
        failed = sum(1 for _, j in self.rows if not math.isfinite(j))
        return (
            f"inside the grid: the loop, not the grid, bounded this optimum "
            f"({failed} of {len(self.rows)} candidates saturate, fault or are refused as unstable)"
        )


def tune(
    laws: Iterable[str] | None = None,
    profile: str = "paper",
    jobs: int = 2,
    progress: Callable[[int, int], None] | None = None,
) -> dict[str, TuningResult]:
    """law → its scored grid under `profile`, for `laws` (default: every law with a grid)."""
    experiment_profile(profile)  # an unknown name fails before any run
    grid = candidates(laws, profile)
    results: list[tuple[float, Report | None]] = []
    with ProcessPoolExecutor(max_workers=max(1, jobs)) as pool:
        for i, res in enumerate(pool.map(_score_star, [(c, profile) for c in grid])):
            results.append(res)
            if progress:
                progress(i + 1, len(grid))
    table: dict[str, list[tuple[Candidate, float]]] = {}
    for cand, (j, _) in zip(grid, results):
        table.setdefault(cand.law, []).append((cand, j))
    out = {}
    for law, rows in table.items():
        result = TuningResult(law, sorted(rows, key=lambda r: r[1]), [c for c, _ in rows])
        rejected: list[Candidate] = []
        while (best := result.best) is not None and not robust(best[0], best[1], profile):
            rejected.append(best[0])
            result = TuningResult(law, result.rows, result.order, tuple(rejected))
        out[law] = result
    return out


# ---- a URDF arm, in process --------------------------------------------------------------
#: The null-space posture's candidates (K_n N·m/rad, B_n N·m·s/rad), softest first.
ROBOT_POSTURES = ((10.0, 2.0), (20.0, 5.0), (50.0, 10.0), (100.0, 20.0), (200.0, 40.0))


def robot_score(robot: str, settings: TaskRunSettings) -> float:
    """J (N) of one in-process run of `robot`'s task with `settings`; +inf for a set the law
    refuses or a run that diverges."""
    try:
        run = run_task(robot_task(robot), default_urdf_dir(), settings)
    except ImcicError:
        return math.inf
    ddx = np.gradient(run.dx, settings.period, axis=0)
    sigma = impedance_error(settings.impedance, run.xd, run.dxd, run.ddxd, run.x, run.dx, ddx, run.f_ext)
    j = float(np.sqrt(np.mean(np.sum(sigma**2, axis=1))))
    return j if math.isfinite(j) else math.inf


def _robot_score_star(args: tuple[str, TaskRunSettings]) -> float:
    return robot_score(*args)


def _robot_stage(
    robot: str, name: str, grid: Sequence[tuple[Candidate, TaskRunSettings]], pool: ProcessPoolExecutor,
    progress: Callable[[], None],
) -> tuple[TuningResult, dict[int, TaskRunSettings]]:
    """The scored `grid`, its winner the first that is robust (an exact model, no friction)."""
    js = []
    for j in pool.map(_robot_score_star, [(robot, s) for _, s in grid]):
        js.append(j)
        progress()
    settings = {id(c): s for c, s in grid}
    rows = sorted(zip((c for c, _ in grid), js), key=lambda r: r[1])
    result = TuningResult(name, rows, [c for c, _ in grid])
    rejected: list[Candidate] = []
    while (best := result.best) is not None:
        s = settings[id(best[0])]
        exact = replace(s, mass_scale=1.0, joint_coulomb=0.0, joint_viscous=0.0,
                        duration=min(ROBUST_DURATION_S, s.duration or ROBUST_DURATION_S))
        if robot_score(robot, exact) < 10.0 * best[1] + 1.0:
            break
        rejected.append(best[0])
        result = TuningResult(name, result.rows, result.order, tuple(rejected))
    return result, settings


def tune_robot(
    robot: str,
    jobs: int = 2,
    progress: Callable[[int, int], None] | None = None,
    duration: float | None = None,
    fractions: Sequence[float] = TDE_FRACTIONS,
    postures: Sequence[tuple[float, float]] = ROBOT_POSTURES,
) -> dict[str, TuningResult]:
    """The two stages of the module's procedure for `robot` (a name of ROBOT_TASKS; runs of
    `duration` s, None: the task's): "g·M̄x", then "posture" at its winner (absent if no
    M̄x is stable)."""
    robot_task(robot)  # an unknown robot fails before any run
    base = TaskRunSettings(duration=duration)
    total, done = len(fractions) + len(postures), [0]

    def step() -> None:
        done[0] += 1
        if progress:
            progress(done[0], total)

    out = {}
    with ProcessPoolExecutor(max_workers=max(1, jobs)) as pool:
        grid = [(Candidate("imc_tde", {"mbar_fraction": f}, (i,), (len(fractions),)), replace(base, mbar_fraction=f))
                for i, f in enumerate(fractions)]
        out["g·M̄x"], settings = _robot_stage(robot, "g·M̄x", grid, pool, step)
        best = out["g·M̄x"].best
        if best is None:
            return out
        chosen = settings[id(best[0])]
        grid = [(Candidate("imc_tde", {"posture_stiffness": k, "posture_damping": b}, (i,), (len(postures),)),
                 replace(chosen, posture_stiffness=k, posture_damping=b)) for i, (k, b) in enumerate(postures)]
        out["posture"], _ = _robot_stage(robot, "posture", grid, pool, step)
    return out
