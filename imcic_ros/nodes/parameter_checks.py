"""The slow part of the controller's parameter checks, done in a worker process.

A parameter set is answered on the control executor (nodes/parameter_sets.py), between two
steps. Most of a check takes ~0.3 ms; the TDE stability analysis of a new impedance and the
inverse kinematics along new knots take 3-20 ms (core/memo.py), as many periods without a
command if done there. They are first done here, in a process of its own that imports only the
ROS-free core, at a lower priority, while the executor goes on answering states: the worker
runs the node's own check on a controller core of its own (the planar arm's, or the URDF arm's,
made once from the node's first values, as the node made its own), returns the results of the
slow functions it computed (`memo.recording`), the node absorbs them (`memo.absorb`), and its
own check then finds them kept. The node's own check stays the one
that decides: a worker that is not there, is late (ANSWER_TIMEOUT_S) or dies only makes the
check slower, never different.

The worker reads requests from one pipe and writes answers to another, each a 4-byte length
and a pickle: (values, [changes, ...]) in (the changes applied one after the other, each kept
if it passes, as rclpy applies the parameters of one SetParameters request), the recorded
entries out. It ends at the end of its input, which is also what happens when the node's
process ends in any way.

Run as `python -m imcic_ros.nodes.parameter_checks IN_FD OUT_FD` by `CheckWorker` only.
"""

from __future__ import annotations

import os
import pickle
import select
import signal
import struct
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from typing import Any

__all__ = ["ANSWER_TIMEOUT_S", "WORKER_NICE", "CheckWorker"]

#: Longest wait for the worker's answer, s: past it the node's own check computes what is
#: missing (3-20 ms on the control thread), and the late answer is taken with the next request.
#: The first answer comes after the worker's imports (~1 s here).
ANSWER_TIMEOUT_S = 1.0
#: The worker's nice value: it yields the CPU to the control loop and a driver, without being
#: starved on a busy machine (SCHED_IDLE was: a set then waited for its first answer > 20 s).
WORKER_NICE = 10
_HEADER = struct.Struct("!I")


def _write(fd: int, obj: Any) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    view = memoryview(_HEADER.pack(len(data)) + data)
    while view:
        view = view[os.write(fd, view) :]


def _read_exactly(fd: int, n: int) -> bytes:
    """n bytes from fd; EOFError at its end."""
    chunks, left = [], n
    while left:
        chunk = os.read(fd, left)
        if not chunk:
            raise EOFError
        chunks.append(chunk)
        left -= len(chunk)
    return b"".join(chunks)


def _read(fd: int, deadline: float | None = None) -> Any:
    """The next message from fd, or `_LATE` if none has begun by `deadline` (time.monotonic; a
    message that has begun is read whole: the writer writes it at once)."""
    if deadline is not None:
        wait = max(0.0, deadline - time.monotonic())  # 0: only what has come
        if not select.select([fd], [], [], wait)[0]:
            return _LATE
    size = _HEADER.unpack(_read_exactly(fd, _HEADER.size))[0]
    return pickle.loads(_read_exactly(fd, size))


_LATE = object()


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
        #: Requests sent and answers read (a request's ticket is `sent` after it).
        self.sent = self.answered = 0
        #: Why the worker is no longer used ("" while it is).
        self.gone = ""
        self._told = False

    @property
    def pid(self) -> int | None:
        return None if self._proc is None else self._proc.pid

    def submit(self, values: Mapping[str, Any], steps: Sequence[Mapping[str, Any]]) -> int:
        """Ask the worker to check `steps` over `values` (each step kept if it passes); returns
        the request's ticket: its answer has come when `answered` reaches it. Does not wait."""
        if self.gone:
            return self.sent
        try:
            _write(self._request_w, (dict(values), [dict(step) for step in steps]))
        except OSError as err:
            self._end(str(err) or type(err).__name__)
            return self.sent
        self.sent += 1
        return self.sent

    def collect(self, timeout: float = 0.0) -> int:
        """Absorb the answers that have come (waiting up to `timeout` s for the next one while
        any is due); returns the number of results taken."""
        from imcic_ros.core.memo import absorb

        taken = 0
        deadline = time.monotonic() + timeout
        try:
            while not self.gone and self.answered < self.sent:
                entries = _read(self._answer_r, deadline)
                if entries is _LATE:
                    break
                self.answered += 1
                taken += absorb(entries)
        except (OSError, EOFError, pickle.UnpicklingError) as err:
            self._end(str(err) or type(err).__name__)
        return taken

    def warm(self, values: Mapping[str, Any], changes: Mapping[str, Any], timeout: float | None = None) -> int:
        """`submit` one step and wait for its answer, `timeout` s at most (ANSWER_TIMEOUT_S by
        default); returns the number of results taken (also those of earlier, late answers).
        0 when it is gone or late: the caller's check then computes them."""
        ticket = self.submit(values, [changes])
        taken = 0
        deadline = time.monotonic() + (ANSWER_TIMEOUT_S if timeout is None else timeout)
        while not self.gone and self.answered < ticket:
            left = deadline - time.monotonic()
            if left <= 0:
                break
            taken += self.collect(left)
        return taken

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
        if not self.gone:
            self._end("closed")


def _yield_the_cpu() -> None:
    """Yield the CPU to the node's threads and a driver (WORKER_NICE); leave Ctrl-C to the node
    (the worker ends at the end of its input, when the node's process ends)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        os.nice(WORKER_NICE)
    except OSError:
        pass


def _serve(request_fd: int, answer_fd: int) -> None:
    _yield_the_cpu()
    import numpy as np

    from imcic_ros.core.memo import recording
    from imcic_ros.core.robot.arm_controller import ArmController, controller_for, read_at_start
    from imcic_ros.errors import ImcicError

    refused = (ImcicError, ArithmeticError, ValueError, np.linalg.LinAlgError)
    core: Any = None  # the controller core of the node's values, as the node has it
    while True:
        try:
            values, steps = _read(request_fd)
        except EOFError:
            return
        with recording() as log:
            # The node's values over the core's own, as the node's check takes changes over them:
            # a URDF arm's chain and knots are its core's, read when it is made (once here too).
            drift = {} if core is None else {k: v for k, v in values.items() if core.values.get(k) != v}
            if core is None or (isinstance(core, ArmController) and any(map(read_at_start, drift))):
                try:
                    core, drift = controller_for(values), {}
                except refused:
                    core = None
            if core is not None:
                for changes in steps:
                    try:
                        core.check_parameters({**drift, **changes})
                    except refused:
                        continue  # the node's own check says why
                    drift = {**drift, **changes}
        _write(answer_fd, log)


if __name__ == "__main__":
    _serve(int(sys.argv[1]), int(sys.argv[2]))
