"""The paper's experiments through the real nodes: lockstep runs recorded one bag each, in
`experiment.Session`s side by side in worker processes, each bag analysed alone."""

from __future__ import annotations

import contextlib
import multiprocessing
import pickle
import queue
import signal
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from imcic_ros.analysis import Report, Samples
from imcic_ros.bags import analyze_segments
from imcic_ros.core.parameters import SIM_NODE, runtime_names
from imcic_ros.core.profiles import profile as get_profile
from imcic_ros.errors import ImcicError
from imcic_ros.experiment import Session
from imcic_ros.paper.definitions import Experiment

__all__ = ["LOCKSTEP_COMMAND_TIMEOUT_S", "WORKER_STOP_S", "run_ros"]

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
