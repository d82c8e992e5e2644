"""The slow part of the controller's parameter checks in a worker process.

A parameter set is checked on the node's parameter thread (nodes/parameter_thread.py), beside
the thread that answers the states. Python runs one thread at a time, so a check that computes
for 20 ms there (the TDE stability analysis of a new impedance, core/memo.py) would still take
the interpreter from the control thread for most of those 20 ms. The check is first done here,
in a process of its own that imports only the ROS-free core: it returns the results of the slow
functions it computed (`memo.recording`), the node's own check then finds them kept
(`memo.absorb`) and takes ~0.3 ms, and the parameter thread waits for the worker without the
interpreter. The node's own check stays the one that decides: a worker that is not there, is
slow to start or dies only makes the check slower, never different.

The worker reads requests from one pipe and writes answers to another, each a 4-byte length
and a pickle: (values, changes) in, the recorded entries out. It ends at the end of its input,
which is also what happens when the node's process ends in any way.

Run as `python -m imcic_ros.nodes.parameter_checks IN_FD OUT_FD` by `CheckWorker` only.
"""

from __future__ import annotations

import os
import pickle
import select
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Mapping
from typing import Any

__all__ = ["START_TIMEOUT_S", "CheckWorker"]

#: Longest wait for the worker's answer to the first request (it imports numpy and the core
#: first, ~1 s here) and to any later one, s; past it the node checks alone.
START_TIMEOUT_S = 30.0
ANSWER_TIMEOUT_S = 10.0
_HEADER = struct.Struct("!I")


def _write(fd: int, obj: Any) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    view = memoryview(_HEADER.pack(len(data)) + data)
    while view:
        view = view[os.write(fd, view) :]


def _read_exactly(fd: int, n: int, deadline: float | None) -> bytes | None:
    """n bytes from fd, or None at its end or past `deadline` (time.monotonic)."""
    chunks, left = [], n
    while left:
        if deadline is not None:
            wait = deadline - time.monotonic()
            if wait <= 0 or not select.select([fd], [], [], wait)[0]:
                return None
        chunk = os.read(fd, left)
        if not chunk:
            return None
        chunks.append(chunk)
        left -= len(chunk)
    return b"".join(chunks)


def _read(fd: int, deadline: float | None = None) -> Any:
    header = _read_exactly(fd, _HEADER.size, deadline)
    if header is None:
        raise EOFError
    body = _read_exactly(fd, _HEADER.unpack(header)[0], deadline)
    if body is None:
        raise EOFError
    return pickle.loads(body)


class CheckWorker:
    """A worker process that does the slow part of the controller's parameter checks."""

    def __init__(self) -> None:
        request_r, self._request_w = os.pipe()
        self._answer_r, answer_w = os.pipe()
        self._proc: subprocess.Popen[bytes] | None = subprocess.Popen(
            [sys.executable, "-m", __name__, str(request_r), str(answer_w)],
            pass_fds=(request_r, answer_w),
            stdin=subprocess.DEVNULL,
        )
        os.close(request_r)
        os.close(answer_w)
        self._answered = False  # the first answer (after the worker's imports) has come
        self._lock = threading.Lock()
        #: Why the worker is no longer used ("" while it is).
        self.gone = ""
        self._told = False

    @property
    def pid(self) -> int | None:
        return None if self._proc is None else self._proc.pid

    def warm(self, values: Mapping[str, Any], changes: Mapping[str, Any]) -> int:
        """Have the worker check `changes` over `values` and keep what it computed; returns the
        number of results taken (0 when it is gone: the caller's check then computes them)."""
        from imcic_ros.core.memo import absorb

        with self._lock:
            if self.gone:
                return 0
            timeout = ANSWER_TIMEOUT_S if self._answered else START_TIMEOUT_S
            try:
                _write(self._request_w, (dict(values), dict(changes)))
                entries = _read(self._answer_r, time.monotonic() + timeout)
            except (OSError, EOFError, pickle.UnpicklingError) as err:
                self._end(f"no answer within {timeout:g} s" if isinstance(err, EOFError) else str(err))
                return 0
            self._answered = True
        return absorb(entries)

    def news(self) -> str:
        """Why the worker went, the first time it is asked after it went ("" otherwise, and
        after a `close`)."""
        if not self.gone or self._told or self.gone == "closed":
            return ""
        self._told = True
        return self.gone

    def _end(self, why: str) -> None:
        self.gone = why or "closed"
        for fd in (self._request_w, self._answer_r):
            try:
                os.close(fd)
            except OSError:
                pass
        proc, self._proc = self._proc, None
        if proc is not None:
            if proc.poll() is None:
                proc.terminate()
            try:
                proc.wait(timeout=2.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()

    def close(self) -> None:
        """End the worker (it exits at the end of its input) and wait for it."""
        with self._lock:
            if not self.gone:
                self._end("closed")


def _yield_the_cpu() -> None:
    """Run only on a CPU that nothing else wants (SCHED_IDLE, else the lowest nice): on a
    machine whose cores the control loop and a driver keep busy, the worker's 20 ms of
    eigenvalues must not take a core from them."""
    try:
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
    except (AttributeError, OSError):
        try:
            os.nice(19)
        except OSError:
            pass


def _serve(request_fd: int, answer_fd: int) -> None:
    _yield_the_cpu()
    import numpy as np

    from imcic_ros.core.controller import Settings
    from imcic_ros.core.memo import recording
    from imcic_ros.core.parameters import CONTROLLER_NODE, merge
    from imcic_ros.errors import ImcicError

    while True:
        try:
            values, changes = _read(request_fd)
        except EOFError:
            return
        with recording() as log:
            try:
                Settings.from_parameters(merge(CONTROLLER_NODE, values, changes))
            except (ImcicError, ArithmeticError, ValueError, np.linalg.LinAlgError):
                pass  # the node's own check says why
        _write(answer_fd, log)


if __name__ == "__main__":
    _serve(int(sys.argv[1]), int(sys.argv[2]))
