"""The desired tip trajectory x_d(t): minimum-jerk (quintic) segments between waypoints.

The paper's Fig. 6 is not in the text; docs/scenario.md fixes a task of knots (t_i, p_i): between
consecutive knots the tip moves from p_i to p_{i+1} along a straight line with the quintic
profile s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ (zero velocity and acceleration at both ends); equal
consecutive points make a hold. Before the first knot and after the last, x_d rests.
The knots come from the controller's parameters `trajectory.times`, `trajectory.x`,
`trajectory.y` (config/), not from code.
"""

from __future__ import annotations

import itertools
import math
from bisect import bisect_right
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from imcic_ros.core.arm import ArmModel, Pair, pair
from imcic_ros.errors import ParameterError, WorkspaceError

__all__ = ["MinimumJerkTrajectory", "ReferencePoint", "minimum_jerk"]


class ReferencePoint(NamedTuple):
    """x_d (m), ẋ_d (m/s), ẍ_d (m/s²) at one instant, as float pairs [x, y]."""

    x: Pair
    dx: Pair
    ddx: Pair


def minimum_jerk(
    times: Sequence[float], segments: Sequence[Sequence[float]], ends: Sequence[Sequence[float]], t: float
) -> ReferencePoint:
    """The reference at t (s) of knots `times` whose segments are rows (t0, T, x0, y0, Δx, Δy)
    and whose first and last points are `ends`: the per-step kernel of `MinimumJerkTrajectory`
    (floats and sequences, math only; sim_node/compiled.py compiles it with numba)."""
    n = len(times)
    if t <= times[0] or n == 1:
        return ReferencePoint((ends[0][0], ends[0][1]), (0.0, 0.0), (0.0, 0.0))
    if t >= times[n - 1]:
        return ReferencePoint((ends[1][0], ends[1][1]), (0.0, 0.0), (0.0, 0.0))
    seg = segments[bisect_right(times, t) - 1]
    t0, T, x0, y0, ddx, ddy = seg[0], seg[1], seg[2], seg[3], seg[4], seg[5]
    tau = (t - t0) / T
    s = tau * tau * tau * (10.0 + tau * (-15.0 + 6.0 * tau))
    ds = 30.0 * tau * tau * (1.0 - tau) * (1.0 - tau) / T
    dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / (T * T)
    return ReferencePoint((x0 + s * ddx, y0 + s * ddy), (ds * ddx, ds * ddy), (dds * ddx, dds * ddy))


class MinimumJerkTrajectory:
    """Piecewise quintic x_d(t) through knots (times in s, points in m)."""

    def __init__(self, times: Sequence[float], xs: Sequence[float], ys: Sequence[float]) -> None:
        t = [float(v) for v in times]
        if len(t) < 1 or len(t) != len(xs) or len(t) != len(ys):
            raise ParameterError(
                "trajectory.times, trajectory.x and trajectory.y must be non-empty and of one length, "
                f"got {len(t)}, {len(xs)}, {len(ys)}"
            )
        pts = np.column_stack([np.asarray(xs, dtype=float), np.asarray(ys, dtype=float)])
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(pts))):
            raise ParameterError("trajectory knots must be finite numbers")
        if any(b <= a for a, b in itertools.pairwise(t)):
            raise ParameterError(f"trajectory.times must be strictly increasing, got {t}")
        self.times = t
        self.points = pts  # (n, 2)
        # Per segment (t0, T, x0, y0, Δx, Δy) in floats: __call__ runs at every control step.
        self._segments = [
            (t[i], t[i + 1] - t[i], *(float(v) for v in pts[i]), *(float(v) for v in pts[i + 1] - pts[i]))
            for i in range(len(t) - 1)
        ]
        self._ends = (pair(pts[0]), pair(pts[-1]))

    @property
    def duration(self) -> float:
        """Time of the last knot, s."""
        return self.times[-1]

    @property
    def first_point(self) -> Pair:
        """The first knot (x, y), m."""
        return (float(self.points[0][0]), float(self.points[0][1]))

    def same_knots(self, other: object) -> bool:
        """Whether `other` runs through the same knots at the same times."""
        return isinstance(other, MinimumJerkTrajectory) and bool(
            np.array_equal(self.times, other.times) and np.array_equal(self.points, other.points))

    def __call__(self, t: float) -> ReferencePoint:
        return minimum_jerk(self.times, self._segments, self._ends, t)

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """x_d, ẋ_d, ẍ_d at every time in t, each of shape (len(t), 2)."""
        out = [self(float(ti)) for ti in t]
        return (np.array([r.x for r in out]), np.array([r.dx for r in out]), np.array([r.ddx for r in out]))

    def check_reachable(self, arm: ArmModel, margin: float = 1e-3) -> None:
        """Raise WorkspaceError if any point of the straight-line path leaves the annulus of
        reach |l1 − l2| + margin ≤ |x| ≤ l1 + l2 − margin (m)."""
        l1, l2 = arm.link_lengths
        r_min, r_max = abs(l1 - l2) + margin, l1 + l2 - margin
        for i, p in enumerate(self.points):
            r = math.hypot(p[0], p[1])
            if not (r_min <= r <= r_max):
                raise WorkspaceError(
                    f"trajectory point {i} ({p[0]:.4f}, {p[1]:.4f}) m is out of reach: its distance "
                    f"{r:.4f} m from the base must lie in [{r_min:.4f}, {r_max:.4f}] m"
                )
        for i in range(len(self.points) - 1):
            a, b = self.points[i], self.points[i + 1]
            d = b - a
            dd = float(d @ d)
            s = 0.0 if dd == 0.0 else min(1.0, max(0.0, -float(a @ d) / dd))
            closest = a + s * d
            r = math.hypot(closest[0], closest[1])
            if r < r_min:
                raise WorkspaceError(
                    f"trajectory segment {i} passes {r:.4f} m from the base, closer than the "
                    f"arm can reach ({r_min:.4f} m)"
                )
