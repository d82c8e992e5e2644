"""The executor every node spins with, and spinning it: always with a timeout, and for a
while inside its C++ loop rather than one callback at a time."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

__all__ = ["SPIN_TIMEOUT_S", "make_executor", "spin", "spin_for"]

#: Longest single wait of an executor, s. Always pass a timeout: rclpy 7.1's EventsExecutor
#: busy-waits in `spin()` and in `spin_once()` without one, holding the GIL.
SPIN_TIMEOUT_S = 0.01


def spin_for(executor: Any, seconds: float = SPIN_TIMEOUT_S) -> None:
    """Run every callback that comes within `seconds`, all inside the executor's C++ loop (it
    waits on a Future that nothing completes): `spin_once` returns to Python after each
    callback, which at 1 kHz and several messages a step costs the recorder about a sixth of
    its CPU (the loop and `rclpy.ok()` around each call). With a timeout it waits without
    spinning (idle CPU 0.00 s per second)."""
    from rclpy.task import Future

    executor.spin_until_future_complete(Future(), timeout_sec=seconds)


def make_executor(context: Any) -> Any:
    """The executor the nodes spin with: rclpy's EventsExecutor, whose wait is in C++. The
    SingleThreadedExecutor rebuilds its wait set in Python at every wake-up (~0.3 ms here),
    which alone would keep a 1 kHz lockstep loop below real time (bench/floor.py)."""
    from rclpy.experimental import EventsExecutor

    return EventsExecutor(context=context)


def spin(executor: Any, context: Any, stop: Sequence[int] = ()) -> None:
    """Spin until shutdown, or until `stop` (the list of `process.signals_noted`) holds a
    signal, always with a timeout (see SPIN_TIMEOUT_S)."""
    import rclpy

    while not stop and rclpy.ok(context=context):
        spin_for(executor)
