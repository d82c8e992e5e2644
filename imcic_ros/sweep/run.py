"""Running a sweep's configurations on Dask, each once: the compiled in-process runner per
configuration (sim_node/compiled.py: the single-run runner's runs to the bit, ~20x faster; a law
the compiled loop does not carry runs uncompiled, which a warning says once), a batch of them per Dask
task, results cached by configuration, a failed run a result with its error.

Where the runs go is Dask's business: a `dask.distributed.LocalCluster` of this machine's cores by
default (`workers` processes of one thread each: a run is pure Python), or any running cluster
through its scheduler's address (`tcp://host:8786`), whose workers must have this version of the
package installed (checked before anything is submitted). Dask schedules, retries a run whose
worker died (`RETRIES`), and carries the results back; each task is a batch of configurations
(`batch_size`: a run takes ~50 ms, a task costs Dask a few ms), and the client writes each
configuration's result to the cache as its batch arrives, so a sweep killed at any point keeps
what was done and loses at most the batches in flight.
"""

from __future__ import annotations

import logging
import os
import time
import traceback
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from imcic_ros.errors import ImcicError, ParameterError, SweepError
from imcic_ros.paper import Experiment, run_in_process
from imcic_ros.sweep.cache import ResultCache, package_salt
from imcic_ros.sweep.grid import Configuration
from sim_node.compiled import warn_uncompiled

if TYPE_CHECKING:
    from distributed import Client

__all__ = [
    "RETRIES",
    "Outcome",
    "SweepResult",
    "batch_size",
    "dask_client",
    "default_cache",
    "run_all",
    "run_batch",
    "run_configuration",
    "sweep",
]

#: How often Dask re-runs a configuration whose worker died under it (not one that raised:
#: that is a result).
RETRIES = 1
#: The most configurations in one Dask task.
MAX_BATCH = 16


def run_configuration(config: Configuration) -> dict[str, Any]:
    """Run one configuration in-process: {"report": the report's JSON, "error": None} or, for a
    set that was refused or a run that failed, {"report": None, "error": "Type: message"}; with
    the run's wall time and the CPU time of the thread that ran it (s: on a shared machine they differ)."""
    start, cpu = time.perf_counter(), time.thread_time()
    report: dict[str, Any] | None = None
    error: str | None = None
    try:
        ctl, sim = config.values()
        exp = Experiment("sweep", "sweep", ctl, sim, profile=config.profile)
        rep, _ = run_in_process(exp, compiled=True)
        report = rep.to_json()
    except Exception as err:
        error = f"{type(err).__name__}: {err}"
        if not isinstance(err, ImcicError):  # not a refused set: say where it failed
            frame = traceback.extract_tb(err.__traceback__)[-1]
            error += f" (at {Path(frame.filename).name}:{frame.lineno})"
    return {
        "report": report,
        "error": error,
        "run_s": time.perf_counter() - start,
        "cpu_s": time.thread_time() - cpu,
    }


def run_batch(configs: Sequence[Configuration]) -> list[dict[str, Any]]:
    """`run_configuration` of each configuration, in order: one Dask task."""
    return [run_configuration(c) for c in configs]


def batch_size(runs: int, workers: int) -> int:
    """Configurations per Dask task: about four tasks per worker (so that the last tasks spread
    over the workers and the progress bar moves), at most MAX_BATCH, at least 1."""
    return max(1, min(MAX_BATCH, -(-runs // (4 * max(1, workers)))))


@contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None) -> Iterator[Client]:
    """A Client of the scheduler at `scheduler`, or of a new LocalCluster of `workers` processes
    (default: this machine's cores) bound to 127.0.0.1, closed on exit."""
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as err:
            raise SweepError(f"cannot reach the Dask scheduler at {scheduler}: {err}") from None
        try:
            yield client
        finally:
            client.close()
        return
    n = workers or os.cpu_count() or 1
    with (
        LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
            silence_logs=logging.ERROR,
        ) as cluster,
        Client(cluster) as client,
    ):
        yield client


def _check_workers(client: Client, salt: str) -> None:
    """SweepError unless every worker runs the package with the same salt (version and sources)."""
    theirs = client.run(package_salt)
    if not theirs:
        raise SweepError("the Dask cluster has no workers")
    other = {w: s for w, s in theirs.items() if s != salt}
    if other:
        listing = ", ".join(f"{w}: {s}" for w, s in sorted(other.items()))
        raise SweepError(
            f"workers of the cluster run another imcic_ros than this client ({salt}): {listing}; "
            "install the same version on every worker"
        )


@dataclass(frozen=True)
class Outcome:
    """What `run_all` did: the result of every configuration (in order), how many ran now and how
    many came from the cache."""

    results: list[dict[str, Any]]
    keys: list[str]
    ran: int
    cached: int
    salt: str  # the package_salt the keys were made with


def run_all(
    configs: Sequence[Configuration],
    cache: ResultCache,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Outcome:
    """The result of each configuration: from `cache`, or run on Dask and then cached."""
    salt = package_salt()
    keys = [c.key(salt) for c in configs]
    todo: dict[str, Configuration] = {}
    for key, config in zip(keys, configs):
        if key not in cache and key not in todo:
            todo[key] = config
    unique = len(set(keys))
    done = unique - len(todo)
    if progress:
        progress(done, unique)
    if todo:
        from distributed import as_completed

        warn_uncompiled(_laws(todo.values()))
        with dask_client(scheduler, workers) as client:
            _check_workers(client, salt)
            pending = list(todo)
            size = batch_size(len(pending), sum(client.nthreads().values()))
            batches = [pending[i : i + size] for i in range(0, len(pending), size)]
            futures = client.map(
                run_batch,
                [[todo[k] for k in batch] for batch in batches],
                key=[f"imcic-runs-{batch[0]}-{len(batch)}" for batch in batches],
                retries=RETRIES,
            )
            keys_of = {f.key: batch for f, batch in zip(futures, batches)}
            for future in as_completed(futures):
                batch = keys_of[future.key]
                results: list[dict[str, Any]]
                if future.status == "error":  # the batch's worker died RETRIES + 1 times under it
                    exc = future.exception()
                    failed = {"report": None, "error": f"{type(exc).__name__}: {exc}", "run_s": None, "cpu_s": None}
                    results = [failed] * len(batch)
                else:
                    results = future.result()
                for key, result in zip(batch, results):
                    cache.put(key, result)
                future.release()
                done += len(batch)
                if progress:
                    progress(done, unique)
    stored_results = []
    for key in keys:
        stored = cache.get(key)
        if stored is None:
            raise SweepError(f"the result of run {key} is missing from the cache {cache.folder}")
        stored_results.append(stored)
    return Outcome(stored_results, keys, len(todo), unique - len(todo), salt)


def _laws(configs: Iterable[Configuration]) -> Iterator[str]:
    """The law of each configuration that validates (a refused one runs into its error)."""
    for config in configs:
        try:
            yield str(config.values()[0]["law"])
        except ParameterError:
            continue


def default_cache(out_dir: Path) -> ResultCache:
    """The cache of a sweep's output folder: OUT/cache."""
    return ResultCache(Path(out_dir) / "cache")


@dataclass(frozen=True)
class SweepResult:
    """A finished sweep: its table (pyarrow), the files written, how many runs ran now, how many
    came from the cache, and the wall time of the whole, s."""

    table: Any
    written: dict[str, Path]
    ran: int
    cached: int
    elapsed_s: float

    @property
    def failed(self) -> int:
        return sum(1 for e in self.table.column("error").to_pylist() if e)


def sweep(
    configs: Sequence[Configuration],
    out_dir: Path,
    *,
    swept: Sequence[tuple[str, str]] = (),
    axes: Sequence[tuple[str, str]] | None = None,
    series: Sequence[tuple[str, str]] = (("controller", "law"),),
    scheduler: str | None = None,
    workers: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    plots: bool = True,
    heatmap_axes: Sequence[str] | None = None,
) -> SweepResult:
    """Run `configs` (cached in OUT/cache) and write runs.parquet, runs.csv, summary.md and the
    figures into `out_dir`; `swept` names the (node, parameter) that the design varies, `axes`
    the one that names each axis in the plots (default: all of `swept`), `series` those that
    tell the plots' lines apart (grid.series_names)."""
    from imcic_ros.sweep.table import build_table, column_of, summary_markdown, write_table

    if not configs:
        raise SweepError("the sweep has no configuration to run")
    start = time.perf_counter()
    out_dir = Path(out_dir)
    outcome = run_all(configs, default_cache(out_dir), scheduler=scheduler, workers=workers, progress=progress)
    profiles = sorted({c.profile for c in configs})
    columns = [column_of(node, name) for node, name in swept]
    if ("controller", "model.link_masses") in swept:
        columns.append("model_mass_error_pct")  # the model error, as one number
    heads = [
        "model_mass_error_pct" if n == ("controller", "model.link_masses") else column_of(*n)
        for n in (swept if axes is None else axes)
    ]
    lines = [column_of(node, name) for node, name in series]
    meta = {"swept": columns, "axes": heads, "series": lines, "profile": ", ".join(profiles), "salt": outcome.salt}
    table = build_table(configs, outcome.keys, outcome.results, meta)
    written = write_table(table, out_dir)
    if plots:
        from imcic_ros.sweep.plots import sweep_figures

        written.update({k: p for k, p in sweep_figures(table, out_dir, heatmap_axes).items()})
    elapsed = time.perf_counter() - start
    summary = out_dir / "summary.md"
    summary.write_text(summary_markdown(table, elapsed, outcome.ran))
    written["summary.md"] = summary
    return SweepResult(table, written, outcome.ran, outcome.cached, elapsed)
