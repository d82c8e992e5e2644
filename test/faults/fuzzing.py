"""Hypothesis strategies and settings shared by the fuzz tests of test/faults.

`FAST`: many examples of the pure-Python layer in-process; `PROCESS`: a few against real node
processes; `in_process`: a node of the project in the test's own rclpy context. In CI (`CI`
set) the examples are derandomized, so that a CI run is repeatable; on a developer's machine
they are new each run. No example database is written into the checkout.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

_COMMON: dict[str, Any] = dict(
    deadline=None,  # a loaded 2-core VM: time is not the property
    database=None,
    derandomize=bool(os.environ.get("CI")),
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
#: Examples per in-process property: 100 (a third of it for the bags, 0.15 s an analysis) keep
#: all the fuzzing of `make test` within about a minute here; IMCIC_FUZZ_EXAMPLES sets more
#: (`make test-long` runs 2000).
FAST = settings(max_examples=int(os.environ.get("IMCIC_FUZZ_EXAMPLES", "100")), **_COMMON)
BAGS = settings(FAST, max_examples=max(1, FAST.max_examples // 3))
PROCESS = settings(max_examples=int(os.environ.get("IMCIC_FUZZ_PROCESS_EXAMPLES", "8")), **_COMMON)

#: Doubles as a fuzzer wants them: ordinary, huge, tiny, signed zero, inf and NaN.
doubles = st.floats(allow_nan=True, allow_infinity=True, width=64)


def mutated(valid: bytes) -> st.SearchStrategy[bytes]:
    """`valid` cut short, with bits flipped, bytes overwritten, inserted or removed, or random
    bytes altogether: what a broken writer, a bad link or a malicious one would send."""
    n = len(valid)

    def flip(bits: list[int]) -> bytes:
        out = bytearray(valid)
        for b in bits:
            out[b // 8] ^= 1 << (b % 8)
        return bytes(out)

    def overwrite(at_and_data: tuple[int, bytes]) -> bytes:
        at, data = at_and_data
        return valid[:at] + data + valid[at + len(data) :]

    def insert(at_and_data: tuple[int, bytes]) -> bytes:
        at, data = at_and_data
        return valid[:at] + data + valid[at:]

    def remove(span: tuple[int, int]) -> bytes:
        at, k = span
        return valid[:at] + valid[at + k :]

    positions = st.integers(0, max(n - 1, 0))
    return st.one_of(
        st.integers(0, max(n - 1, 0)).map(lambda k: valid[:k]),
        st.lists(st.integers(0, 8 * n - 1), min_size=1, max_size=8).map(flip),
        st.tuples(positions, st.binary(min_size=1, max_size=8)).map(overwrite),
        st.tuples(positions, st.binary(min_size=1, max_size=16)).map(insert),
        st.tuples(positions, st.integers(1, 16)).map(remove),
        st.binary(max_size=2 * n + 8),
    )


@contextmanager
def in_process(node_name: str, context: Any, **kwargs: Any) -> Iterator[Any]:
    """The controller or the simulator node (by node name) in `context`, in this process,
    destroyed afterwards: its callbacks can be called directly, many times a second."""
    from imcic_ros.core.parameters import CONTROLLER_NODE
    from imcic_ros.nodes.controller_node import ControllerNode
    from sim_node.node import SimNode

    node = (ControllerNode if node_name == CONTROLLER_NODE else SimNode)(context=context, **kwargs)
    try:
        yield node
    finally:
        node.destroy_node()
