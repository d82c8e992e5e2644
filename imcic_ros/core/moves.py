"""Minimum-jerk moves on any number of axes (the planar task's x, y, a URDF arm's x, y, z; m):
the quintic from a position, velocity and acceleration to rest (`QuinticMove`), the one that
keeps to a speed limit (`move_within`), and the stop of a moving tip (`stopping`), of which the
reference sources (core/reference.py) are made.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from imcic_ros.core.trajectory import ReferencePoint
from imcic_ros.errors import ParameterError

__all__ = [
    "MIN_JERK_PEAK",
    "MIN_MOVE_TIME_S",
    "STOP_DECELERATION",
    "STOP_TIME_S",
    "Point",
    "QuinticMove",
    "move_within",
    "path_distances",
    "rest_to_rest_time",
    "stopping",
]

#: A point on the task's position axes, m: the planar task's (x, y), a URDF arm's (x, y, z).
Point = tuple[float, ...]
#: Shortest move to a target, s: a target a hair away is still reached smoothly.
MIN_MOVE_TIME_S = 0.05
#: Peak speed of a rest-to-rest minimum-jerk move over distance d in time T is 1.875·d/T.
MIN_JERK_PEAK = 1.875
#: The stop of a tip moving at activation: at least this long (s), at most this deceleration
#: on average (m/s²); it ends |ẋ|·T/2 ahead, where a linear deceleration would.
STOP_TIME_S = 0.2
STOP_DECELERATION = 0.5


class QuinticMove:
    """x(τ) on τ ∈ [0, T] from (p0, v0, a0) to (p1, 0, 0), per axis the quintic that matches
    position, velocity and acceleration at both ends; with v0 = a0 = 0 the minimum-jerk
    profile p0 + (p1 − p0)(10s³ − 15s⁴ + 6s⁵), s = τ/T. Before 0 it is at p0, after T at p1.
    On any number of axes: the planar task's x, y, a URDF arm's x, y, z (m)."""

    def __init__(self, p0: Point, p1: Point, duration: float, v0: Point | None = None, a0: Point | None = None) -> None:
        if not duration > 0.0:
            raise ParameterError(f"a move needs a positive duration, got {duration} s")
        self.p0, self.p1, self.duration = p0, p1, float(duration)
        T, rest = self.duration, (0.0,) * len(p0)
        self._rest = rest
        self._coeffs = []
        for x0, x1, dx0, ddx0 in zip(p0, p1, rest if v0 is None else v0, rest if a0 is None else a0, strict=True):
            # x(τ) = c0 + c1 τ + c2 τ² + c3 τ³ + c4 τ⁴ + c5 τ⁵ with x(T) = p1, ẋ(T) = ẍ(T) = 0.
            c0, c1, c2 = x0, dx0, 0.5 * ddx0
            h = x1 - c0 - c1 * T - c2 * T * T  # what the cubic-and-up terms must add at T
            hv = -c1 - 2.0 * c2 * T
            ha = -2.0 * c2
            c3 = (10.0 * h - 4.0 * hv * T + 0.5 * ha * T * T) / T**3
            c4 = (-15.0 * h + 7.0 * hv * T - ha * T * T) / T**4
            c5 = (6.0 * h - 3.0 * hv * T + 0.5 * ha * T * T) / T**5
            self._coeffs.append((c0, c1, c2, c3, c4, c5))

    def __call__(self, tau: float) -> ReferencePoint:
        if tau >= self.duration:
            return ReferencePoint(self.p1, self._rest, self._rest)  # type: ignore[arg-type]  # m floats
        tau = max(tau, 0.0)
        x, v, a = [], [], []
        for c0, c1, c2, c3, c4, c5 in self._coeffs:
            x.append(c0 + tau * (c1 + tau * (c2 + tau * (c3 + tau * (c4 + tau * c5)))))
            v.append(c1 + tau * (2.0 * c2 + tau * (3.0 * c3 + tau * (4.0 * c4 + tau * 5.0 * c5))))
            a.append(2.0 * c2 + tau * (6.0 * c3 + tau * (12.0 * c4 + tau * 20.0 * c5)))
        # ReferencePoint is typed for the planar task's pairs; its fields hold one float per axis.
        return ReferencePoint(tuple(x), tuple(v), tuple(a))  # type: ignore[arg-type]

    def positions(self, samples: int) -> list[list[float]]:
        """x at `samples` + 1 times evenly over [0, T] (rows, one per time; m): the path a check
        takes, in one pass (the same Horner form as `__call__`, on all the times at once)."""
        taus = [self.duration * i / samples for i in range(samples)]
        rows = [[c0 + t * (c1 + t * (c2 + t * (c3 + t * (c4 + t * c5)))) for c0, c1, c2, c3, c4, c5 in self._coeffs]
                for t in taus]
        return [*rows, list(self.p1)]

    def peak_speed(self, samples: int = 64) -> float:
        """The largest |ẋ| over the move, m/s (sampled)."""
        return max(math.hypot(*self(self.duration * k / samples).dx) for k in range(samples + 1))


def rest_to_rest_time(distance: float, duration: float, max_speed: float) -> float:
    """How long a minimum-jerk move from rest to rest over `distance` (m) takes: `duration`
    (s), or longer where that would peak above `max_speed` (m/s)."""
    return max(duration, MIN_JERK_PEAK * distance / max_speed) if math.isfinite(max_speed) else duration


def move_within(
    p0: Point, p1: Point, duration: float, max_speed: float, v0: Point | None = None, a0: Point | None = None
) -> QuinticMove:
    """The quintic move from (p0, v0, a0) to rest at p1 (any number of axes, m) that takes at
    least `duration` (s) and peaks at no more than `max_speed` (m/s; inf: no bound)."""
    duration = rest_to_rest_time(math.dist(p0, p1), duration, max_speed)
    move = QuinticMove(p0, p1, duration, v0, a0)
    for _ in range(20):  # a move that starts in motion can overshoot the rest-to-rest bound
        peak = move.peak_speed()
        if peak <= max_speed * 1.001:
            break
        duration *= peak / max_speed
        move = QuinticMove(p0, p1, duration, v0, a0)
    return move


def stopping(x: Point, dx: Point | None = None, ddx: Point | None = None) -> QuinticMove:
    """From (x, ẋ, ẍ) (any number of axes; None: 0) to rest |ẋ|·T/2 ahead in T ≥ STOP_TIME_S
    (at rest: stay at x)."""
    x = tuple(float(v) for v in x)
    v = tuple(float(d) for d in dx) if dx is not None else (0.0,) * len(x)
    a = tuple(float(d) for d in ddx) if ddx is not None else (0.0,) * len(x)
    duration = max(STOP_TIME_S, math.hypot(*v) / STOP_DECELERATION)
    end = tuple(xi + 0.5 * vi * duration for xi, vi in zip(x, v, strict=True))
    return QuinticMove(x, end, duration, v, a)


def path_distances(points: NDArray[np.float64], path: NDArray[np.float64]) -> NDArray[np.float64]:
    """Each point's (k, m) distance to the polyline `path` (j, m): to its nearest segment, m."""
    a, b = path[:-1], path[1:]
    ab = b - a
    length2 = np.einsum("ij,ij->i", ab, ab)
    rel = points[:, None, :] - a[None, :, :]
    u = np.clip(np.einsum("kij,ij->ki", rel, ab) / np.where(length2 > 0.0, length2, 1.0), 0.0, 1.0)
    nearest = a[None, :, :] + u[:, :, None] * ab[None, :, :]
    return np.asarray(np.linalg.norm(points[:, None, :] - nearest, axis=2).min(axis=1))
