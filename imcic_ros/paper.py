"""docs/scenario.md's experiments 1 and 2 under a named profile, their reports and the results folder.

Experiment 1 (Section IV-B): the four laws under the controller's 10 % mass error, without
and with the 6 kg payload (carried from t = 0, unknown to the controller), plus PB-IC at the
paper's gains (ωn = 100 rad/s, ζ = 1: the gains whose free-space deviation is the paper's
0.6 mm, labelled as such). Experiment 2 (Section IV-C): the proposed law under four impedance
sets, no payload (*assumed*: the paper does not say whether Fig. 10 carries the payload).
Every run is made under one profile (imcic_ros/core/profiles.py: `paper` or `realistic`), whose
name each report carries.

The results folder of a profile holds `paper.json` ({"runs": [...]}, docs/interface.md's keys),
`paper.md` (the tables beside the paper's figures) and `fig7_paths.png` …
`fig10_impedance_sets.png`. The same writer serves the offline runs and the runs recorded
through ROS.
"""

from __future__ import annotations

import contextlib
import json
import multiprocessing
import pickle
import queue
import signal
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from imcic_ros.analysis import Report, Samples, analyze, contact_threshold_from, task_windows_from
from imcic_ros.analysis.tables import paper_tables
from imcic_ros.bags.reader import analyze_segments
from imcic_ros.core.laws import LAWS
from imcic_ros.core.parameters import SIM_NODE, runtime_names
from imcic_ros.core.profiles import experiment_profile
from imcic_ros.core.profiles import profile as get_profile
from imcic_ros.errors import ImcicError
from imcic_ros.experiment import Session
from sim_node.compiled import simulate_compiled, warn_uncompiled
from sim_node.simulation import simulate

__all__ = [
    "PAPER_FIGURES",
    "Experiment",
    "experiments",
    "markdown",
    "read_json",
    "run_in_process",
    "run_offline",
    "run_ros",
    "write_json",
    "write_results",
]

#: The paper's own figures (its trajectory differs from ours: compare order and ratios).
PAPER_FIGURES: dict[str, Any] = {
    "max_free_deviation_mm": {"db_ic": 56.04, "im_ic": 55.97, "pb_ic": 0.6, "imc_tde": 0.02},
    "impact_force_n_payload": {"pb_ic": 75.6, "imc_tde": 60.2},
    "keeps_contact_6_15_payload": {"db_ic": False, "im_ic": False, "pb_ic": False, "imc_tde": True},
}

#: PB-IC at the inner-loop gains whose free-space deviation is the paper's Table 1 0.6 mm.
PB_IC_PAPER_GAINS = {"pb_ic.kp": [1e4, 1e4], "pb_ic.kv": [200.0, 200.0]}
PB_IC_PAPER_LABEL = "PB-IC, paper gains (ωn = 100 rad/s: the paper's 0.6 mm)"

IMPEDANCE_SETS: dict[str, tuple[float, float]] = {
    # name: (Bd N·s/m, Kd N/m), Md = 20 kg; (b) is *assumed* (cut from the paper's text).
    "a": (900.0, 400.0),
    "b": (900.0, 1000.0),
    "c": (1200.0, 1000.0),
    "d": (1200.0, 2000.0),
}


@dataclass(frozen=True)
class Experiment:
    """One run: a name, its group ("laws" or "impedance"), the profile it runs under and the
    parameter overrides on top of the profile's."""

    name: str
    group: str
    controller: dict[str, Any]
    sim: dict[str, Any] = field(default_factory=dict)
    label: str = ""
    profile: str = "paper"

    def values(self) -> tuple[dict[str, Any], dict[str, Any]]:
        """(controller, simulator) overrides: the profile's, then the experiment's."""
        p = get_profile(self.profile)
        return {**p.controller, **self.controller}, {**p.sim, **self.sim}

    @property
    def law(self) -> str:
        return str(self.controller["law"])

    @property
    def title(self) -> str:
        """The report's label: `label`, else the law's `title` (its name if unregistered)."""
        cls = LAWS.get(self.law)
        return self.label or (cls.title if cls else self.law)

    @property
    def payload_mass(self) -> float:
        return float(self.sim.get("payload_mass", 0.0))


def experiments(laws: Sequence[str] = tuple(LAWS), profile: str = "paper") -> list[Experiment]:
    """Experiments 1 and 2 of docs/scenario.md under `profile` (12 runs with all four laws), plus
    PB-IC at the paper's gains and each of the profile's variants of the proposed law
    (`Profile.variants`), with and without the payload (2 runs each)."""
    experiment_profile(profile)
    out = []
    for payload in (0.0, 6.0):
        sim = {"payload_mass": payload}
        for law in laws:
            out.append(Experiment(f"{law}_payload{payload:g}", "laws", {"law": law}, sim, profile=profile))
        if "pb_ic" in laws:
            ctl = {"law": "pb_ic", **PB_IC_PAPER_GAINS}
            name = f"pb_ic_wn100_payload{payload:g}"
            out.append(Experiment(name, "laws", ctl, sim, PB_IC_PAPER_LABEL, profile=profile))
        if "imc_tde" in laws:
            # The profile's variants of the proposed law (e.g. the observer estimate, tuned for
            # the realistic profile's sensors), beside the law as published.
            for variant, overrides in get_profile(profile).variants.items():
                ctl = {"law": "imc_tde", **overrides}
                label = f"proposed, {overrides.get('tde.estimator', variant)} estimate ({variant})"
                out.append(Experiment(f"{variant}_payload{payload:g}", "laws", ctl, sim, label, profile=profile))
    if "imc_tde" in laws:
        for key, (bd, kd) in IMPEDANCE_SETS.items():
            ctl = {"law": "imc_tde", "impedance.damping": [bd, bd], "impedance.stiffness": [kd, kd]}
            out.append(Experiment(f"imc_tde_impedance_{key}", "impedance", ctl, profile=profile))
    return out


def run_in_process(exp: Experiment, compiled: bool = False) -> tuple[Report, Samples]:
    """One experiment in-process (sim_node.simulation) and its report, with the run's metadata;
    `compiled`: through the compiled loop (sim_node.compiled), the same run ~10x faster."""
    ctl, sim = exp.values()
    run = simulate_compiled(ctl, sim) if compiled else simulate(ctl, sim)
    imp = run.controller.settings.law_config.impedance
    windows = task_windows_from(run.controller.values, run.sim_values)
    report = analyze(run.samples, imp, contact_threshold=contact_threshold_from(run.sim_values), windows=windows)
    report = replace(
        report,
        name=exp.name,
        group=exp.group,
        law=exp.law,
        payload_mass=exp.payload_mass,
        label=exp.title,
        profile=exp.profile,
        saturated_steps=run.controller.saturated_steps,
    )
    return report, run.samples


def run_offline(
    exps: Sequence[Experiment],
    jobs: int = 2,
    progress: Callable[[int, int], None] | None = None,
    compiled: bool = True,
) -> list[tuple[Report, Samples]]:
    """Run every experiment in-process (`jobs` processes); (report, samples) in order.
    `compiled`: through the compiled loop (sim_node.compiled: the same runs to the last bit,
    test/test_compiled.py), ~10x faster once numba has compiled it (~8 s, once: it caches); a
    law without a compiled twin runs uncompiled, and a warning says so."""
    if compiled:
        warn_uncompiled(e.law for e in exps)
    one = partial(run_in_process, compiled=compiled)
    if jobs <= 1:
        out = []
        for i, e in enumerate(exps):
            out.append(one(e))
            if progress:
                progress(i + 1, len(exps))
        return out
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        out = []
        for i, res in enumerate(pool.map(one, exps)):
            out.append(res)
            if progress:
                progress(i + 1, len(exps))
        return out


#: How long a lockstep run of `imcic paper` waits for each command, wall s.
LOCKSTEP_COMMAND_TIMEOUT_S = 10.0


def run_ros(
    exps: Sequence[Experiment],
    out_dir: Path,
    progress: Callable[[int, int], None] | None = None,
    jobs: int = 2,
    composed: bool = True,
) -> list[tuple[Report, Samples]]:
    """Run every experiment through the real nodes (lockstep, recorded), one bag per run in
    `out_dir/bags/NAME`, and analyse each bag alone; (report, samples) in order.

    The experiments of one profile share a simulator, controller and recorder
    (`experiment.Session`, logs in `out_dir/bags/session-PROFILE-K`): only the controller's
    parameters and the payload differ between them, and both change at runtime. `jobs`
    sessions run side by side, each in a process of its own on a ROS_DOMAIN_ID of its own,
    with the runs dealt out in turn; `composed`: each session's three nodes in one process
    (`composed_nodes`), else three processes. Lockstep runs do not depend on either: the bags'
    reports are the same to the bit.

    The simulator waits up to LOCKSTEP_COMMAND_TIMEOUT_S for each command: on a loaded
    machine a command can come later than the default 0.1 s, and the simulator would then
    step with zero torque and the run would not be the lockstep run. A run that still stepped
    without a command is refused, with the count."""
    shares: list[tuple[str, list[Experiment]]] = []
    for profile_name in dict.fromkeys(e.profile for e in exps):
        mine = [e for e in exps if e.profile == profile_name]
        n = max(1, min(jobs, len(mine)))
        shares += [(f"session-{profile_name}-{k + 1}", mine[k::n]) for k in range(n)]
    done = 0

    def tick() -> None:
        nonlocal done
        done += 1
        if progress:
            progress(done, len(exps))

    if len(shares) == 1 or jobs <= 1:
        out: list[tuple[Report, Samples]] = []
        for name, share in shares:
            out += _session_runs(out_dir / "bags" / name, share, composed, tick)
    else:
        out = _in_workers(shares, out_dir, composed, tick)
    order = {e.name: i for i, e in enumerate(exps)}
    return sorted(out, key=lambda r: order[str(r[0].name)])


def _session_runs(
    session_dir: Path, exps: Sequence[Experiment], composed: bool, done: Callable[[], None]
) -> list[tuple[Report, Samples]]:
    """The experiments `exps` (one profile) through one Session in `session_dir`; `done()`
    after each run."""
    p = get_profile(exps[0].profile)
    # The simulator's read-only values (duration, sensors ...) are the session's: the first
    # experiment's (a share whose experiments differ there is refused by Session.run).
    fixed = {k: v for k, v in exps[0].values()[1].items() if k not in runtime_names(SIM_NODE)}
    sim = {"command_timeout": LOCKSTEP_COMMAND_TIMEOUT_S, **p.sim, **fixed}
    out: list[tuple[Report, Samples]] = []
    # Composed, the controller answers the last state in the simulator's own process, before
    # the recorder's switch: the runner need not follow the clock (Session, follow_clock).
    with Session(
        session_dir, controller=p.controller, sim=sim, composed=composed, follow_clock=not composed
    ) as session:
        for e in exps:
            ctl, sim = e.values()
            result = session.run(session_dir.parent / e.name, controller=ctl, sim=sim)
            if result.bag is None:
                raise ImcicError(f"the run {e.name} left no bag: see {result.log_dir}")
            if result.sim_stats.get("zero_torque_steps", 0):
                raise ImcicError(
                    f"the run {e.name} stepped {result.sim_stats['zero_torque_steps']} time(s) without a "
                    f"command (none within {LOCKSTEP_COMMAND_TIMEOUT_S:g} s): it is not the lockstep run; "
                    f"see {result.log_dir}"
                )
            (report, samples), *rest = analyze_segments(result.bag)
            if rest:
                raise ImcicError(f"the run {e.name} changed parameters while it ran: {len(rest) + 1} segments")
            done()
            out.append((replace(report, name=e.name, group=e.group, label=e.title, profile=e.profile), samples))
    return out


def _worker(session_dir: Path, exps: list[Experiment], composed: bool, events: Any) -> None:
    """A worker process of `_in_workers`: its share of the runs; ("done",) after each run,
    then ("results", [...]) or ("error", exception). SIGINT and SIGTERM raise
    KeyboardInterrupt (the session stops its nodes), but never inside a `put`: one inside
    Queue.put can leave the queue's feeder thread waiting for ever, and this process could then
    not exit; a signal that comes during a put is raised right after it."""
    putting, pending = False, 0

    def on_signal(signum: int, _frame: Any) -> None:
        nonlocal pending
        if putting:
            pending = signum
            return
        raise KeyboardInterrupt(f"signal {signum}")

    def put(item: tuple[Any, ...]) -> None:
        nonlocal putting, pending
        putting = True
        try:
            events.put(item)
        finally:
            putting = False
        if pending:
            signum, pending = pending, 0
            raise KeyboardInterrupt(f"signal {signum}")

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    try:
        put(("results", _session_runs(session_dir, exps, composed, lambda: put(("done",)))))
    except KeyboardInterrupt:
        put(("error", ImcicError(f"{session_dir.name} was interrupted")))
    except Exception as err:  # every failure goes to the parent, which raises it
        try:
            pickle.dumps(err)
        except Exception:  # an exception that cannot travel goes as its text
            err = ImcicError(f"{type(err).__name__}: {err}")
        put(("error", err))


#: How long a worker of `_in_workers` gets to stop its session after SIGTERM, s.
WORKER_STOP_S = 30.0


def _in_workers(
    shares: Sequence[tuple[str, list[Experiment]]], out_dir: Path, composed: bool, tick: Callable[[], None]
) -> list[tuple[Report, Samples]]:
    """Each share's runs in a worker process of its own (spawned: no ROS state of this
    process goes along), all at once; their results. The first failure stops the other
    workers (SIGTERM: each stops its nodes) and is raised here; so is an interruption (SIGINT,
    or a SIGTERM to this process, which reaches the workers as SIGTERM)."""
    from imcic_ros.experiment.processes import sigterm_as_interrupt

    ctx = multiprocessing.get_context("spawn")
    events = ctx.Queue()
    workers = [
        ctx.Process(target=_worker, args=(out_dir / "bags" / name, share, composed, events), name=name)
        for name, share in shares
    ]
    out: list[tuple[Report, Samples]] = []
    with sigterm_as_interrupt():
        _gather(workers, events, out, tick, out_dir)
    return out


def _gather(
    workers: Sequence[Any], events: Any, out: list[tuple[Report, Samples]], tick: Callable[[], None], out_dir: Path
) -> None:
    """Start the workers and gather their results into `out`. On the way out, whatever
    happened, no worker is left: those that are done are joined, the others get SIGTERM."""
    finished = 0
    try:
        for w in workers:
            w.start()
        while finished < len(workers):
            try:
                kind, *value = events.get(timeout=0.5)
            except queue.Empty:
                dead = [w for w in workers if w.exitcode not in (None, 0)]
                if dead:
                    why = f"{dead[0].name} exited with code {dead[0].exitcode}: see {out_dir / 'bags'}"
                    raise ImcicError(why) from None
                continue
            if kind == "done":
                tick()
            elif kind == "results":
                finished += 1
                out += value[0]
            else:
                raise value[0]
    finally:
        if finished < len(workers):
            for w in workers:
                if w.is_alive():
                    w.terminate()
        # Whatever the workers still send is read (and dropped): a worker exits only once its
        # queue's feeder has written everything, which a full pipe would stop.
        started = [w for w in workers if w.pid is not None]
        end = time.monotonic() + WORKER_STOP_S
        while any(w.is_alive() for w in started) and time.monotonic() < end:
            with contextlib.suppress(queue.Empty):
                events.get(timeout=0.1)
        for w in started:
            if w.is_alive():
                w.kill()
            w.join()


def markdown(reports: Sequence[Report]) -> str:
    """The results as Markdown (`analysis.tables.paper_tables`) beside PAPER_FIGURES."""
    return paper_tables(reports, PAPER_FIGURES)


def write_json(path: Path, reports: Sequence[Report]) -> Path:
    """{"runs": [each report's `to_json()`], "paper": PAPER_FIGURES} into `path`."""
    path.parent.mkdir(parents=True, exist_ok=True)
    runs = [r.to_json() for r in reports]
    path.write_text(json.dumps({"runs": runs, "paper": PAPER_FIGURES}, indent=2, default=_json_default) + "\n")
    return path


def read_json(path: Path) -> list[Report]:
    """The reports of a file that `write_json` wrote (paper.json)."""
    try:
        runs = json.loads(path.read_text())["runs"]
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise ImcicError(f'{path} is not a paper.json with its reports under "runs": {err}') from err
    return [Report.from_json(r) for r in runs]


def write_results(
    out_dir: Path, results: Sequence[tuple[Report, Samples]], json_path: Path | None = None, plots: bool = True
) -> dict[str, Path]:
    """Write paper.json, paper.md and the figures into `out_dir`; returns what was written."""
    out_dir.mkdir(parents=True, exist_ok=True)
    reports = [r for r, _ in results]
    written: dict[str, Path] = {}
    for path in {out_dir / "paper.json", *([json_path] if json_path else [])}:
        written[str(path)] = write_json(path, reports)
    md = out_dir / "paper.md"
    md.write_text(markdown(reports))
    written["paper.md"] = md
    if plots:
        from imcic_ros.analysis.plots import paper_figures

        written.update(paper_figures(out_dir, results))
    return written


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"{type(o).__name__} is not JSON serialisable")
