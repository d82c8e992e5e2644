"""The slow, pure parts of a parameter check, kept by their arguments.

A new impedance costs the TDE stability analysis (a bisection over eigenvalues, ~1-3 ms per
task axis here) and new knots an inverse kinematics along the task; the rest of a check takes
~0.3 ms. Each such function is `memoized`: its results are kept (least recently used first
out) under a name, and can be handed from one process to another (`new_entries`, `absorb`),
so that a worker process can do the slow part of a check for a node whose own thread must
not wait (nodes/parameter_checks.py). A result taken from another process is the one this
process would compute: the functions are pure and their arguments are plain values.
"""

from __future__ import annotations

import functools
import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable, Iterable, Iterator
from contextlib import contextmanager
from typing import Any, Generic, ParamSpec, TypeVar

__all__ = ["Memo", "absorb", "memoized", "recording"]

P = ParamSpec("P")
R = TypeVar("R")

#: Every memoized function of the process, by "module.qualname".
_MEMOS: dict[str, Memo[Any, Any]] = {}
_recorded = threading.local()  # the (name, key) pairs computed under `recording`, per thread


class Memo(Generic[P, R]):
    """`function` with its last `maxsize` results kept by its (positional, hashable) arguments."""

    def __init__(self, function: Callable[P, R], maxsize: int) -> None:
        self.function, self.maxsize = function, maxsize
        self.name = f"{function.__module__}.{function.__qualname__}"
        self._results: OrderedDict[Hashable, R] = OrderedDict()
        self._lock = threading.Lock()
        functools.update_wrapper(self, function)

    def __call__(self, *args: P.args, **kwargs: P.kwargs) -> R:
        if kwargs:
            raise TypeError(f"{self.name} is memoized by its positional arguments only")
        key: Hashable = args
        with self._lock:
            if key in self._results:
                self._results.move_to_end(key)
                return self._results[key]
        value = self.function(*args)  # type: ignore[call-arg]
        self._keep(key, value)
        log = getattr(_recorded, "log", None)
        if log is not None:
            log.append((self.name, key, value))
        return value

    def _keep(self, key: Hashable, value: R) -> None:
        with self._lock:
            self._results[key] = value
            self._results.move_to_end(key)
            while len(self._results) > self.maxsize:
                self._results.popitem(last=False)

    def cache_clear(self) -> None:
        with self._lock:
            self._results.clear()

    def __len__(self) -> int:
        return len(self._results)


def memoized(maxsize: int) -> Callable[[Callable[P, R]], Memo[P, R]]:
    """Decorate a pure function of plain, hashable, picklable arguments (see the module's text)."""

    def wrap(function: Callable[P, R]) -> Memo[P, R]:
        memo = Memo(function, maxsize)
        _MEMOS[memo.name] = memo
        return memo

    return wrap


@contextmanager
def recording() -> Iterator[list[tuple[str, Hashable, Any]]]:
    """Collect the results computed (not found kept) by this thread inside the block, as
    (name, arguments, result) entries for `absorb` in another process."""
    outer = getattr(_recorded, "log", None)
    log: list[tuple[str, Hashable, Any]] = []
    _recorded.log = log
    try:
        yield log
    finally:
        _recorded.log = outer
        if outer is not None:
            outer.extend(log)


def absorb(entries: Iterable[tuple[str, Hashable, Any]]) -> int:
    """Keep results that another process computed (`recording`); returns how many were taken.
    Entries of functions this process does not have are ignored."""
    taken = 0
    for name, key, value in entries:
        memo = _MEMOS.get(name)
        if memo is not None:
            memo._keep(key, value)
            taken += 1
    return taken
