"""What stands between a law and the arm: per-joint torque limits, a rate limit, the guard that
stops a law that runs away, and the check of the poses a reference may ask for.

- `Limits.apply`: τ clamped per joint to `effort_limit`, then moved at most
  `effort_rate_limit`·Δt from the last command (Δt: the time between the two states). A stop
  is not rate limited: zero goes out at once.
- `Guard`: the reflexes an arm's own controller has. The tip farther than
  `safety.max_tracking_error` from its reference, faster than `safety.max_speed`, or a joint
  at its torque limit for longer than `safety.max_saturated_time` is a `Breach`; the
  controller then commands zero and waits to be activated again.
- `PoseCheck`: the inverse kinematics (elbow q2 > 0) of every point a reference will pass must
  lie inside `joint_limits.*`, and the operational-space inertia there inside what the laws'
  stability checks allow (the TDE window on g·M̄x): the task along its path, a target along the
  straight move to it, a hold pose and an approach at activation.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from imcic_ros.core.arm import ArmModel, Pair
from imcic_ros.errors import ImcicError, ParameterError, WorkspaceError

__all__ = [
    "Breach",
    "Guard",
    "Limits",
    "PoseCheck",
    "inertia_range",
    "joint_limit_violation",
    "limited",
    "segment",
]


@dataclass(frozen=True)
class Limits:
    """effort: N·m per joint (the planar arm's two, or a URDF chain's n); rate: N·m/s (0 = off)."""

    effort: tuple[float, ...]
    rate: float

    @classmethod
    def from_values(cls, v: Mapping[str, Any], joints: int = 2) -> Limits:
        e = [float(x) for x in v["effort_limit"]]
        if len(e) != joints:
            raise ParameterError(f"effort_limit needs one value or one per joint ({joints}), got {len(e)}: {e}")
        return cls(tuple(e), float(v["effort_rate_limit"]))

    def apply(self, tau: Sequence[float], last: Sequence[float], dt: float) -> tuple[tuple[float, ...], bool, bool]:
        """(τ within the limits, whether a joint was saturated, whether the rate limit bound)."""
        effort = self.effort
        if len(effort) == 2:
            return self._apply_two(tau, last, dt)
        saturated = any(abs(t) > e for t, e in zip(tau, effort))
        out = tuple(min(max(t, -e), e) for t, e in zip(tau, effort)) if saturated else tuple(tau)
        if self.rate <= 0.0:
            return out, saturated, False
        step = self.rate * dt
        limited = tuple(min(max(t, p - step), p + step) for t, p in zip(out, last))
        return limited, saturated, limited != out

    def _apply_two(
        self, tau: Sequence[float], last: Sequence[float], dt: float
    ) -> tuple[tuple[float, ...], bool, bool]:
        """`apply` unrolled for the planar arm's two joints (the same arithmetic; the 1 kHz loop
        pays ~1.4 µs for the generators of the general form)."""
        (t0, t1), (l0, l1) = tau, self.effort
        saturated = abs(t0) > l0 or abs(t1) > l1
        if saturated:
            t0, t1 = min(max(t0, -l0), l0), min(max(t1, -l1), l1)
        if self.rate <= 0.0:
            return (t0, t1), saturated, False
        step = self.rate * dt
        r0 = min(max(t0, last[0] - step), last[0] + step)
        r1 = min(max(t1, last[1] - step), last[1] + step)
        return (r0, r1), saturated, (r0, r1) != (t0, t1)


def limited(
    limits: Limits, guard: Guard, applied: Callable[[tuple[float, ...]], None], t: float, x: Sequence[float],
    dx: Sequence[float], xd: Sequence[float], tau: Sequence[float], last: Sequence[float], dt: float, period: float,
) -> tuple[tuple[float, ...], bool, Breach | None]:
    """One step's law torque `tau` through the `limits` (from the `last` command, Δt = `dt`) and
    the `guard` at state time t (tool x, ẋ and reference x_d on the task axes): (τ, saturated,
    the breach or None). A law is told (`applied`) what was really applied when it differs."""
    out, saturated, bound = limits.apply(tau, last, dt)
    if saturated or bound:
        applied(out)
    return out, saturated, guard.check(t, x, dx, xd, saturated, period)


@dataclass(frozen=True)
class Breach:
    """Why the guard stopped the law: `limit` (the parameter's name), the value it saw and the
    threshold, at state time t (s); `text` says it in words."""

    limit: str
    value: float
    threshold: float
    t: float
    text: str

    #: How the controller's log line for a breach begins (`stop_line`); a run's checks find it.
    STOPPED_BY: ClassVar[str] = "stopped by "

    def stop_line(self) -> str:
        """The controller's log line for this breach."""
        return f"{self.STOPPED_BY}{self.limit} at {self.t:.3f} s: {self.text}; zero torque, inactive"


class Guard:
    """The guard's state between steps: how long the torque has been saturated."""

    def __init__(self, values: Mapping[str, Any]) -> None:
        self.configure(values)
        self.saturated_since: float | None = None

    def configure(self, values: Mapping[str, Any]) -> None:
        self.max_error = float(values["safety.max_tracking_error"])
        self.max_saturated = float(values["safety.max_saturated_time"])
        self.max_speed = float(values["safety.max_speed"])

    @property
    def off(self) -> bool:
        return self.max_error == 0.0 and self.max_saturated == 0.0 and self.max_speed == 0.0

    def reset(self) -> None:
        self.saturated_since = None

    def check(
        self, t: float, x: Sequence[float], dx: Sequence[float], xd: Sequence[float], saturated: bool, period: float
    ) -> Breach | None:
        """The first limit that the step at state time t (s) breaks, or None, for the tool's
        position x, velocity dx and reference xd on any number of task axes (m, m/s). A run of
        saturated commands counts from one period before its first (a single one lasts L)."""
        if self.max_error > 0.0:
            err = math.dist(x, xd)
            if err > self.max_error:
                return Breach("safety.max_tracking_error", err, self.max_error, t,
                              f"the tip is {1e3 * err:.1f} mm from its reference (safety.max_tracking_error "
                              f"{1e3 * self.max_error:g} mm)")
        if self.max_speed > 0.0:
            speed = math.hypot(*dx)
            if speed > self.max_speed:
                return Breach("safety.max_speed", speed, self.max_speed, t,
                              f"the tip moves at {speed:.3f} m/s (safety.max_speed {self.max_speed:g} m/s)")
        if not saturated:
            self.saturated_since = None
            return None
        if self.saturated_since is None:
            self.saturated_since = t - period
        held = t - self.saturated_since
        # A hair of tolerance: sums of periods in floats land 1e-16 s either side of the limit.
        if self.max_saturated > 0.0 and held > self.max_saturated + 1e-9:
            return Breach("safety.max_saturated_time", held, self.max_saturated, t,
                          f"the torque has been at effort_limit for {held:.3f} s (safety.max_saturated_time "
                          f"{self.max_saturated:g} s)")
        return None


def joint_limit_violation(points: np.ndarray, q: np.ndarray, lower: Pair, upper: Pair) -> str | None:
    """Where the first of `points` (m, (n, 2)) whose joint angles `q` (rad, (n, 2)) leave
    [lower, upper] is, in words ("passes (x, y) m, which needs q1 = … rad, outside …"); None if
    none does."""
    for i in range(2):
        bad = np.flatnonzero((q[:, i] < lower[i]) | (q[:, i] > upper[i]))
        if bad.size:
            k = int(bad[0])
            return (
                f"passes ({points[k, 0]:.4f}, {points[k, 1]:.4f}) m, which needs q{i + 1} = {q[k, i]:.3f} rad, "
                f"outside joint_limits [{lower[i]:g}, {upper[i]:g}] rad"
            )
    return None


def inertia_range(model: ArmModel, joints: Iterable[np.ndarray]) -> tuple[float, float]:
    """(smallest, largest) eigenvalue of M_x = J⁻ᵀ M J⁻¹ over the joint angles `joints`, kg."""
    eig = np.array([np.linalg.eigvalsh(model.operational_inertia(q)) for q in joints])
    return float(eig[:, 0].min()), float(eig[:, 1].max())


@dataclass(frozen=True)
class PoseCheck:
    """Checks poses against the joint limits (rad, [q1, q2]) and the laws' stability checks.
    `stable(lo, hi)` raises an ImcicError when an operational-space inertia range (kg) is
    outside what the laws allow (controller.Settings gives it)."""

    model: ArmModel
    lower: Pair
    upper: Pair
    stable: Callable[[tuple[float, float]], None]

    def joints(self, points: Iterable[Pair], what: str) -> list[np.ndarray]:
        """The inverse kinematics of every point; WorkspaceError naming `what` and the first point
        that is out of reach or needs a joint beyond its limit."""
        xy = np.array([(float(p[0]), float(p[1])) for p in points]).reshape(-1, 2)
        q = np.array([self.model.inverse_kinematics(p) for p in xy]).reshape(-1, 2)
        where = joint_limit_violation(xy, q, self.lower, self.upper)
        if where is not None:
            raise WorkspaceError(f"{what} {where}")
        return list(q)

    def check(self, points: Iterable[Pair], what: str) -> None:
        """Raise (WorkspaceError or the laws' UnstableGainError, with `what` in the reason) unless
        every point is reachable within the joint limits and the laws are stable there."""
        qs = self.joints(points, what)
        if not qs:
            return
        try:
            self.stable(inertia_range(self.model, qs))
        except ImcicError as err:
            raise type(err)(f"{what}: {err}") from err


def segment(a: Sequence[float], b: Sequence[float], n: int = 32) -> list[Pair]:
    """n + 1 points (x, y) along the straight line from a to b (a planar minimum-jerk move's path)."""
    return [(a[0] + (b[0] - a[0]) * k / n, a[1] + (b[1] - a[1]) * k / n) for k in range(n + 1)]
