"""sim_node/jit.py: a family of plain Python functions compiled with numba as they are, each calling
the others' compiled copies, the standard library's bisect_right given its compiled equivalent;
the copies' cache names change with any source of the family."""

from __future__ import annotations

import bisect
import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from sim_node.jit import jit_family

KERNELS = """
import math
from bisect import bisect_right


def scale(x, k):
    return k * math.tanh(x)


def knot(times, t):
    return bisect_right(times, t) - 1


def top(times, x, out):
    for i in range(len(out)):
        out[i] = scale(x[i], 2.0) + knot(times, x[i])
    return len(out)
"""


def _module(path: Path, source: str, name: str) -> ModuleType:
    path.write_text(source)
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def test_a_family_compiles_with_its_callees_and_gives_the_python_results(tmp_path: Path) -> None:
    mod = _module(tmp_path / "kernels_a.py", KERNELS, "kernels_a")
    family = jit_family(mod.top)
    assert set(family) == {"top", "scale", "knot"}, "the callees are found transitively"
    times = [0.0, 1.0, 1.0, 2.5]
    x = [-1.0, 0.0, 1.0, 1.5, 2.5, 3.0]  # before, at and between the knots, on a tie, after
    want = [0.0] * len(x)
    assert mod.top(times, x, want) == len(x)
    got = np.zeros(len(x))
    assert family["top"](np.array(times), np.array(x), got) == len(x)
    assert got.tolist() == want, "the same bits as CPython"
    assert [family["knot"](np.array(times), t) for t in x] == [bisect.bisect_right(times, t) - 1 for t in x]
    assert mod.top.__globals__["scale"] is mod.scale, "the module keeps its plain functions"


def test_the_cache_names_follow_the_sources_of_the_family(tmp_path: Path) -> None:
    first = jit_family(_module(tmp_path / "kernels_b.py", KERNELS, "kernels_b").top)
    again = jit_family(_module(tmp_path / "kernels_b.py", KERNELS, "kernels_b").top)
    edited = jit_family(_module(tmp_path / "kernels_b.py", KERNELS.replace("2.0", "3.0"), "kernels_b").top)
    names = [f["scale"].py_func.__qualname__ for f in (first, again, edited)]
    assert names[0] == names[1] != names[2]
    assert all(n.startswith("scale_") for n in names)


def test_two_functions_of_one_name_are_refused(tmp_path: Path) -> None:
    a = _module(tmp_path / "kernels_c.py", "def f(x):\n    return x\n", "kernels_c")
    b = _module(tmp_path / "kernels_d.py", "from kernels_c import f as g\n\ndef f(x):\n    return g(x)\n", "kernels_d")
    assert a.f is not b.f
    with pytest.raises(ValueError, match="two functions named f"):
        jit_family(b.f)
    with pytest.raises(TypeError, match="plain Python functions"):
        jit_family(len)  # type: ignore[arg-type]
