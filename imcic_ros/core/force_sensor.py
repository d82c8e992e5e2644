"""The force/torque sensor chain between the measured wrench and the F_e the law reads.

    F_e = LPF( R(q1 + q2)^{wrench.frame} · (F_measured − ft.offset) )

- `ft.offset` [x, y] (N) is the sensor's bias in its own frame; `~/tare` sets it to the mean
  of the last `ft.tare_samples` measurements taken at rest in free space.
- `wrench.frame`: `base` (the force is already in base_link, as the simulator publishes it) or
  `tool` (a sensor at the tip whose x axis is along link 2: rotated by q1 + q2 into base_link).
- `ft.filter_cutoff` (Hz, 0 = off): a second-order Butterworth low-pass (ζ = 1/√2), discretised
  with the bilinear transform pre-warped at the cutoff, on each base-frame axis. It starts at
  the first sample it sees (no start-up transient) and again after `reset`.

On a URDF arm (`WrenchChain`) the same chain runs on the six-axis wrench:

    F_e = LPF( R(q)^{wrench.frame} · (F_measured − ft.offset[0:3]) )
    M_e = LPF( R(q)^{wrench.frame} · (M_measured − ft.offset[3:6]) )

with R(q) the tool frame's rotation in the base frame, and `ft.offset` [fx, fy, fz, mx, my, mz]
(N, N·m; fewer values: the rest 0). A tare of either chain is the same (`tare_offset`): the
mean of the last samples, refused when the force it leaves after the present offset exceeds
`ft.tare_max_force` (the tip in contact). A tare removes the bias at the orientation it is taken
at: a tool's weight on the sensor turns with the tool, so it holds while the orientation does.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable, Sequence
from typing import Any, Self

import numpy as np
from numpy.typing import NDArray

from imcic_ros.core.arm import Pair
from imcic_ros.errors import ParameterError

__all__ = [
    "WRENCH_FRAMES",
    "ForceSensorChain",
    "LowPass2",
    "TareError",
    "WrenchChain",
    "base_to_tool",
    "sensor_to_base",
    "tool_to_base",
]

#: `wrench.frame` values.
WRENCH_FRAMES: tuple[str, ...] = ("base", "tool")


class TareError(ParameterError):
    """A tare that cannot be taken now (inactive, in contact, too few samples)."""


def tool_to_base(f: Pair, q1: float, q2: float) -> Pair:
    """A planar force in the tool frame (x along link 2) expressed in base_link: R(q1 + q2) f."""
    c, s = math.cos(q1 + q2), math.sin(q1 + q2)
    return (c * f[0] - s * f[1], s * f[0] + c * f[1])


def base_to_tool(f: Pair, q1: float, q2: float) -> Pair:
    """A planar force in base_link expressed in the tool frame: R(−(q1 + q2)) f, what a sensor
    at the tip reports (the inverse of `tool_to_base`)."""
    c, s = math.cos(q1 + q2), math.sin(q1 + q2)
    return (c * f[0] + s * f[1], -s * f[0] + c * f[1])


def sensor_to_base(f: Pair, q: Pair, offset: Pair, frame: str) -> Pair:
    """The chain before its low-pass: R(q1 + q2)^{frame} · (f − offset), in base_link (N), of a
    measured force f (N, in the sensor's frame) at joints q (rad) with `ft.offset` and
    `wrench.frame` as given. The node's chain and the bag reader's rebuilt forces are this."""
    g = (f[0] - offset[0], f[1] - offset[1])
    return tool_to_base(g, q[0], q[1]) if frame == "tool" else g


class LowPass2:
    """Second-order Butterworth low-pass of cutoff `cutoff_hz` at sample period `period` (s),
    one biquad per axis (transposed direct form II)."""

    def __init__(self, cutoff_hz: float, period: float) -> None:
        nyquist = 0.5 / period
        if not 0.0 < cutoff_hz < nyquist:
            raise ParameterError(
                f"ft.filter_cutoff {cutoff_hz:g} Hz must lie between 0 and the Nyquist frequency "
                f"{nyquist:g} Hz of the control period {period:g} s (0 turns the filter off)"
            )
        k = math.tan(math.pi * cutoff_hz * period)  # pre-warped ω_c·T/2
        q = 1.0 / math.sqrt(2.0)
        norm = 1.0 / (1.0 + k / q + k * k)
        self.b = (k * k * norm, 2.0 * k * k * norm, k * k * norm)
        self.a = (2.0 * (k * k - 1.0) * norm, (1.0 - k / q + k * k) * norm)
        self._z: list[list[float]] | None = None

    def reset(self) -> None:
        self._z = None

    def __call__(self, f: Sequence[float]) -> tuple[float, ...]:
        """The filtered sample of `f` (any number of axes, the same at every call)."""
        b0, b1, b2 = self.b
        a1, a2 = self.a
        if self._z is None:  # at rest at the first sample: y = x for all the past
            self._z = [[x * (1.0 - b0), x * (b2 - a2)] for x in f]
        out = []
        for i, x in enumerate(f):
            z = self._z[i]
            y = b0 * x + z[0]
            z[0] = b1 * x - a1 * y + z[1]
            z[1] = b2 * x - a2 * y
            out.append(y)
        return tuple(out)


class _Chain:
    """What both chains keep between samples: the raw samples a tare averages (`_raw`) and the
    low-pass (`filter`, None: off) of the forces in `frame`."""

    _raw: deque[Any]

    def __init__(self, frame: str, cutoff_hz: float, period: float, tare_samples: int) -> None:
        if frame not in WRENCH_FRAMES:
            raise ParameterError(f"wrench.frame {frame!r} is not one of {', '.join(WRENCH_FRAMES)}")
        self.frame = frame
        self.filter = LowPass2(cutoff_hz, period) if cutoff_hz > 0.0 else None
        self.tare_samples = int(tare_samples)
        self._raw = deque(maxlen=self.tare_samples)

    def continued_by(self, new: Self) -> Self:
        """`new` (a chain of other settings) with this one's raw samples, and its filter state
        when the filter and frame are unchanged, so that a parameter change (a tare's offset) is
        no step of the filtered force."""
        if new is self:
            return self
        new._raw.extend(self._raw)
        same = self.filter is not None and new.filter is not None and new.filter.b == self.filter.b
        if same and new.frame == self.frame:
            new.filter = self.filter
        return new

    def reset(self) -> None:
        """Forget the filter state (the next sample starts it) and the samples of a tare."""
        self._raw.clear()
        if self.filter is not None:
            self.filter.reset()


class ForceSensorChain(_Chain):
    """Offset, frame and filter of the measured force; keeps the raw samples a tare averages."""

    def __init__(self, offset: Iterable[float], frame: str, cutoff_hz: float, period: float, tare_samples: int) -> None:
        super().__init__(frame, cutoff_hz, period, tare_samples)
        ox, oy = (float(v) for v in offset)
        if not (math.isfinite(ox) and math.isfinite(oy)):
            raise ParameterError(f"ft.offset must be finite, got [{ox}, {oy}] N")
        self.offset: Pair = (ox, oy)

    def __call__(self, f: Pair, q: Pair) -> Pair:
        """F_e in base_link (N) of a measured force f (N, in the sensor's frame) at joints q (rad)."""
        self._raw.append(f)
        g = sensor_to_base(f, q, self.offset, self.frame)
        if self.filter is None:
            return g
        y = self.filter(g)
        return (y[0], y[1])

    def tare(self, max_force: float) -> Pair:
        """The offset a tare sets: the mean of the last `tare_samples` raw samples (`tare_offset`).
        Raises TareError, changing nothing, when there are fewer or the tip is in contact."""
        mx, my = tare_offset(self._raw, self.tare_samples, self.offset, max_force)
        return (mx, my)


def tare_offset(raw: Sequence[Sequence[float]], needed: int, offset: Sequence[float],
                max_force: float) -> tuple[float, ...]:
    """The offset a tare sets from the raw samples `raw` (each in the sensor's frame: a planar
    force [x, y], or a wrench [fx, fy, fz(, mx, my, mz)]): their mean on every axis. Raises
    TareError when there are fewer than `needed`, or when the force left after the present
    `offset` exceeds `max_force` (N, on the force axes, the first three at most): the tip is
    then in contact, and a tare would take the contact force for the sensor's bias."""
    n = len(raw)
    if n < needed:
        raise TareError(f"a tare needs {needed} force samples (ft.tare_samples), {n} came so far")
    axes = len(raw[0])
    mean = tuple(math.fsum(f[i] for f in raw) / n for i in range(axes))
    residual = math.hypot(*(mean[i] - offset[i] for i in range(min(axes, 3))))
    if residual > max_force:
        raise TareError(
            f"refused: the measured force is {residual:.2f} N after the present offset, above "
            f"ft.tare_max_force {max_force:g} N: the tip is in contact (or the sensor's bias is larger "
            "than that bound); move the tip into free space, at rest, and tare again"
        )
    return mean


#: How many values a URDF arm's `ft.offset` takes: [x, y], the force [x, y, z], the wrench.
WRENCH_OFFSET_SIZES = (2, 3, 6)


def wrench_offset(values: Sequence[float], name: str = "ft.offset") -> tuple[float, ...]:
    """A URDF arm's F/T bias `name` (the controller's `ft.offset`, the simulator's
    `sensors.force_bias`) as six values [fx, fy, fz, mx, my, mz] (N, N·m, the sensor's frame),
    the ones not given 0. ParameterError for another number of values or one not finite."""
    v = [float(x) for x in values]
    if len(v) not in WRENCH_OFFSET_SIZES:
        raise ParameterError(
            f"{name} has {len(v)} values: give the F/T sensor's bias in its own frame as [fx, fy, fz] (N) "
            "or [fx, fy, fz, mx, my, mz] (N, N·m), or [x, y] (z and the moment 0)"
        )
    if not all(math.isfinite(x) for x in v):
        raise ParameterError(f"{name} must be finite, got {v}")
    return (*v, *(0.0,) * (6 - len(v)))


class WrenchChain(_Chain):
    """A URDF arm's F/T chain: the offset, the frame and the low-pass (`LowPass2` on each
    base-frame axis, `cutoff_hz` 0: off) of the measured wrench (the module); keeps the raw
    samples a tare averages."""

    def __init__(self, offset: Sequence[float], frame: str, tare_samples: int, cutoff_hz: float = 0.0,
                 period: float = 1e-3) -> None:
        super().__init__(frame, cutoff_hz, period, tare_samples)
        self.offset = wrench_offset(offset)
        self._offset = np.array(self.offset)
        self._any = bool(np.any(self._offset))

    def __call__(self, wrench: Sequence[float] | NDArray[np.float64],
                 rotation: NDArray[np.float64]) -> NDArray[np.float64]:
        """The wrench (3,) or (6,) in the base frame of a measured one in the sensor's frame (the
        force, or the force and the moment), the tool's rotation `rotation` (3, 3) in the base frame."""
        w = np.asarray(wrench, dtype=np.float64)
        self._raw.append(tuple(w.tolist()))
        if self._any:
            w = w - self._offset[: w.size]
        if self.frame == "tool":
            w = rotation @ w[:3] if w.size < 6 else np.concatenate((rotation @ w[:3], rotation @ w[3:6]))
        if self.filter is None:
            return w
        return np.array(self.filter(w.tolist()))

    def tare(self, max_force: float) -> tuple[float, ...]:
        """The six-value offset a tare sets (`tare_offset`): the mean of the last `tare_samples`
        raw samples; a moment that was not measured (force samples) keeps the present offset's."""
        mean = tare_offset(self._raw, self.tare_samples, self.offset, max_force)
        return (*mean, *self.offset[len(mean):])
