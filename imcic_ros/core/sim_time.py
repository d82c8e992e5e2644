"""Sim time as the messages carry it: (sec, nanosec) stamps ↔ seconds.

The simulator counts steps (t_k = k·L exactly, no accumulated rounding), the stamp holds t_k in
whole nanoseconds, and every consumer, the controller node and the in-process runner alike,
reads the time back through `from_stamp`, so both paths see bit-identical times.
"""

from __future__ import annotations

__all__ = ["NS_PER_S", "from_stamp", "stamp_ns", "to_stamp"]

NS_PER_S = 1_000_000_000


def to_stamp(t: float) -> tuple[int, int]:
    """(sec, nanosec) of t ≥ 0 s, rounded to the nanosecond."""
    return divmod(round(t * NS_PER_S), NS_PER_S)


def stamp_ns(sec: int, nanosec: int) -> int:
    """Whole nanoseconds of a (sec, nanosec) stamp: the exact key of a step."""
    return sec * NS_PER_S + nanosec


def from_stamp(sec: int, nanosec: int) -> float:
    """Seconds of a (sec, nanosec) stamp."""
    return sec + nanosec * 1e-9
