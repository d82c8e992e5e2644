"""numba for the kernels of imcic_ros/core: the functions that the laws, the arm and the reference
run in Python are compiled as they are, with no second copy of their maths.

A kernel is a plain function (floats, sequences, the `ArmState` / `ReferencePoint` tuples,
math.*), and may call other kernels by their bare names. numba cannot compile a call to a plain
Python function, so `jit_family` compiles a function together with every plain function it
calls, transitively: each is compiled from a copy of itself whose globals name the compiled
copies of the others instead (the modules of core keep their plain functions and import no
numba). The few functions of the standard library that numba lacks are given a compiled
equivalent (STAND_INS: `bisect.bisect_right` is `np.searchsorted(…, side="right")`, the same
index on a sorted array).

The copies are cached on disk by numba (cache=True). numba's cache of a function does not see a
change in the functions it calls; each copy's name therefore carries a fingerprint of the source
files of the whole family (and of the compiled functions it calls), so that an edited kernel is
compiled anew instead of being read stale from the cache.
"""

from __future__ import annotations

import bisect
import hashlib
import inspect
import types
from collections.abc import Callable
from typing import Any

import numpy as np
from numba import njit
from numba.core.dispatcher import Dispatcher

__all__ = ["STAND_INS", "jit_family"]


@njit(cache=True)
def _bisect_right(a, x):  # type: ignore[no-untyped-def]
    """`bisect.bisect_right` on a sorted float64 array."""
    return np.searchsorted(a, x, side="right")


#: id of a standard-library function numba lacks → the compiled equivalent its callers get.
STAND_INS: dict[int, Dispatcher] = {id(bisect.bisect_right): _bisect_right}


def _called(function: types.FunctionType) -> list[types.FunctionType]:
    """The plain Python functions that `function` names among its globals."""
    names = function.__code__.co_names
    return [v for v in (function.__globals__.get(n) for n in names) if isinstance(v, types.FunctionType)]


def _family(roots: tuple[Callable[..., Any], ...]) -> list[types.FunctionType]:
    family: dict[int, types.FunctionType] = {}
    todo = [f for f in roots if isinstance(f, types.FunctionType)]
    if len(todo) != len(roots):
        raise TypeError("jit_family compiles plain Python functions only")
    while todo:
        f = todo.pop()
        if id(f) not in family:
            family[id(f)] = f
            todo.extend(_called(f))
    return list(family.values())


def _fingerprint(family: list[types.FunctionType]) -> str:
    """8 hex digits of the source of every file the family's code comes from."""
    files = {inspect.getfile(f) for f in family} | {__file__}
    for f in family:
        for name in f.__code__.co_names:
            v = f.__globals__.get(name)
            if isinstance(v, Dispatcher):
                files.add(inspect.getfile(v.py_func))
    digest = hashlib.sha256()
    for path in sorted(files):
        with open(path, "rb") as src:
            digest.update(src.read())
    return digest.hexdigest()[:8]


def jit_family(*roots: Callable[..., Any]) -> dict[str, Dispatcher]:
    """numba.njit(cache=True) of each of `roots` and of every plain Python function they call,
    transitively, each calling the others' compiled copies: name → dispatcher. Two functions of
    the family may not share a name."""
    family = _family(roots)
    names = [f.__name__ for f in family]
    if len(set(names)) != len(names):
        twice = sorted({n for n in names if names.count(n) > 1})
        raise ValueError(f"jit_family: two functions named {', '.join(twice)}; rename one")
    stamp = _fingerprint(family)
    compiled: dict[int, Dispatcher] = {}
    namespaces = []
    for f in family:
        namespace = dict(f.__globals__)
        copy = types.FunctionType(f.__code__, namespace, f.__name__, f.__defaults__, f.__closure__)
        copy.__qualname__ = f"{f.__qualname__}_{stamp}"
        copy.__module__, copy.__doc__ = f.__module__, f.__doc__
        compiled[id(f)] = njit(cache=True)(copy)
        namespaces.append(namespace)
    for namespace in namespaces:  # numba reads the globals when it compiles, at the first call
        for name, value in namespace.items():
            swap = compiled.get(id(value)) or STAND_INS.get(id(value))
            if swap is not None:
                namespace[name] = swap
    return {f.__name__: compiled[id(f)] for f in family}
