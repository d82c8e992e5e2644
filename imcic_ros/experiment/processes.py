"""Processes that a run, a test or a benchmark starts: each in a process group of its own,
its output in a log, stopped by its own PID with SIGINT, then SIGTERM, then SIGKILL, and a
SIGTERM to the parent turned into KeyboardInterrupt so that the clean-up runs. The one copy of
these helpers: the runner, the tests (conftest.py) and the benchmarks use it."""

from __future__ import annotations

import contextlib
import os
import shlex
import signal
import subprocess
import threading
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from imcic_ros.errors import RunError

__all__ = [
    "LOG_TAIL",
    "STOP_STEPS",
    "Process",
    "group_alive",
    "interrupt",
    "signal_all",
    "sigterm_as_interrupt",
    "start",
    "stop",
    "wait_all",
]

#: Stopping a process group: SIGINT, then SIGTERM, then SIGKILL, each with this much wall time.
STOP_STEPS: tuple[tuple[signal.Signals, float], ...] = (
    (signal.SIGINT, 15.0),
    (signal.SIGTERM, 5.0),
    (signal.SIGKILL, 5.0),
)
LOG_TAIL = 2000  # characters of a log quoted in an error


@dataclass
class Process:
    name: str
    popen: subprocess.Popen[bytes]
    log: Path
    done: bool = False  # the leader is reaped and its process group is empty

    def running(self) -> bool:
        if not self.done and self.popen.poll() is not None and not group_alive(self.popen.pid):
            self.done = True
        return not self.done

    def tail(self) -> str:
        try:
            return self.log.read_text(errors="replace")[-LOG_TAIL:]
        except OSError:
            return ""

    def exit_message(self, when: str) -> str:
        """How the process exited, `when` (e.g. "at start-up"), with the tail of its log."""
        return f"{self.name} exited with code {self.popen.returncode} {when}; {self.log}:\n{self.tail()}"


def group_alive(pgid: int) -> bool:
    """True while any process of group `pgid` exists (zombies are reaped slowly here)."""
    try:
        os.killpg(pgid, 0)
        return True
    except ProcessLookupError:
        return False
    except PermissionError:
        return True


def start(name: str, cmd: list[str], env: Mapping[str, str], logs: Path, note: str = "") -> Process:
    """`cmd` in a session (process group) of its own, its output in logs/NAME.log after the
    command line (and `note`, as a `#` line)."""
    log = logs / f"{name}.log"
    with open(log, "wb") as f:
        f.write(f"$ {shlex.join(cmd)}\n".encode())
        if note:
            f.write(f"# {note}\n".encode())
        f.flush()
        popen = subprocess.Popen(
            cmd, env=dict(env), stdin=subprocess.DEVNULL, stdout=f, stderr=subprocess.STDOUT, start_new_session=True
        )
    return Process(name, popen, log)


def signal_all(procs: Sequence[Process], sig: signal.Signals) -> None:
    for p in procs:
        if p.running():
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.popen.pid, sig)  # the child leads its own group: pgid = its PID


def wait_all(procs: Sequence[Process], seconds: float) -> bool:
    deadline = time.monotonic() + seconds
    while True:
        if not any(p.running() for p in procs):
            return True
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)


def stop(procs: Sequence[Process], steps: Sequence[tuple[signal.Signals, float]] = STOP_STEPS) -> None:
    """SIGINT to every process group, then SIGTERM, then SIGKILL (`steps`: each signal and how
    long to wait after it), until all are gone; a second interrupt while waiting goes straight
    to SIGKILL. Raises RunError for a process that survives SIGKILL."""
    try:
        for sig, wait in steps:
            if not any(p.running() for p in procs):
                break
            signal_all(procs, sig)
            wait_all(procs, wait)
    except KeyboardInterrupt:
        signal_all(procs, signal.SIGKILL)
        wait_all(procs, 5.0)
        raise
    for p in procs:
        if p.running():
            raise RunError(f"{p.name} (pid {p.popen.pid}) survived SIGKILL")


def stop_recorder_last(procs: Sequence[Process]) -> None:
    """`stop` the processes of a run, the recorder after the others: the controller, at exit,
    waits until its readers have acknowledged its last answers (over UDP one may have to be
    sent again), which a recorder stopped at the same moment would not take any more."""
    try:
        stop([p for p in procs if p.name != "recorder"])
    finally:
        stop([p for p in procs if p.name == "recorder"])


def interrupt(signum: int, frame: Any) -> None:
    """A signal handler that raises KeyboardInterrupt, so that `finally` clean-ups run."""
    raise KeyboardInterrupt(f"signal {signum}")


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """A SIGTERM to this process raises KeyboardInterrupt while inside (if SIGTERM still has
    its default handler and this is the main thread), so that the clean-up runs."""
    install = threading.current_thread() is threading.main_thread() and signal.getsignal(signal.SIGTERM) in (
        signal.SIG_DFL,
        None,
    )
    previous = signal.signal(signal.SIGTERM, interrupt) if install else None
    try:
        yield
    finally:
        if install:
            signal.signal(signal.SIGTERM, previous)
