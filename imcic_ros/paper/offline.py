"""The paper's experiments in-process, without ROS: one run (`run_in_process`) or many in
worker processes (`run_offline`)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from functools import partial

from imcic_ros.analysis import Report, Samples, analyze, contact_threshold_from, task_windows_from
from imcic_ros.paper.definitions import Experiment
from imcic_ros.sim.simulation import simulate
from sim_node.compiled import simulate_compiled, warn_uncompiled

__all__ = ["run_in_process", "run_offline"]


def run_in_process(exp: Experiment, compiled: bool = False) -> tuple[Report, Samples]:
    """One experiment in-process (imcic_ros.sim.simulation) and its report, with the run's metadata;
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
    law the compiled loop does not carry runs uncompiled, and a warning says so."""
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
