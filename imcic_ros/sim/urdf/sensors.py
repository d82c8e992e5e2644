"""The sensors of a URDF plant: per joint what the planar simulator's chain gives per joint
(imcic_ros/sim/sensors.py), and a six-axis force/torque sensor in the tool frame.

Per control period, from the true state at t_k:
- joint positions: q + n_q (position_noise, std), then an absolute encoder of N counts per
  revolution (encoder_resolution, 0 = ideal) reports floor(q / Δ)·Δ, Δ = 2π/N;
- joint velocities (velocity): `ideal` the true q̇ + n_v (velocity_noise, std); `difference`
  the backward difference of the reported positions, (q_k − q_{k−1})/L; `filtered` that
  difference through a first-order low-pass of cut-off f_c (velocity_cutoff, Hz),
  v_k = v_{k−1} + α(d_k − v_{k−1}), α = 1 − exp(−2π f_c L);
- the wrench: the contact wrench [F; M] on the wall (force, N, and moment about the tool
  frame's origin, N·m; the contact is at that origin, so M = 0 for the plane wall) expressed
  in the tool frame, plus the sensor's bias (wrench_bias, tool frame), + noise (force_noise N,
  moment_noise N·m, std per axis), then rounded to the sensor's resolution (force_resolution
  N, moment_resolution N·m, 0 = ideal);
- effort: `applied` the torque applied over the last period, `measured` that + n_τ
  (effort_noise, std per joint);
- delay (delay_steps = d): what is read at t_k is what was sensed at t_{k−d} (the first d
  periods repeat the first reading), with the time t_k.
Noise comes from one generator seeded with `seed`, drawn the same number of times every
period, so a run is repeatable to the bit. Units per joint are rad and rad/s (m and m/s for
a prismatic joint), N·m (N).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from imcic_ros.errors import ParameterError
from imcic_ros.sim.sensors import DelayLine, check_sensor_values

__all__ = ["ArmSensors", "SensorParams", "SensorReading"]

Vec = NDArray[np.float64]
#: Periods of noise drawn from the generator at a time.
NOISE_BLOCK = 1024


class SensorReading(NamedTuple):
    """What the sensors give at time t (s): the joints' names (the URDF's, in chain order),
    position (n,), velocity (n,), effort (n,), and the wrench (6,) [F, N; M, N·m] in the tool
    frame."""

    t: float
    joint_names: tuple[str, ...]
    position: Vec
    velocity: Vec
    effort: Vec
    wrench: Vec


@dataclass(frozen=True)
class SensorParams:
    """The sensor chain's parameters (see the module docstring for each); the defaults are
    ideal sensors."""

    encoder_resolution: int = 0  # counts per revolution, 0 = ideal
    velocity: str = "ideal"
    velocity_cutoff: float = 100.0  # Hz, `filtered` only
    position_noise: float = 0.0  # rad std
    velocity_noise: float = 0.0  # rad/s std, `ideal` only
    force_noise: float = 0.0  # N std
    moment_noise: float = 0.0  # N·m std
    force_resolution: float = 0.0  # N, 0 = ideal
    moment_resolution: float = 0.0  # N·m, 0 = ideal
    delay_steps: int = 0
    seed: int = 0
    wrench_bias: tuple[float, ...] = (0.0,) * 6  # N and N·m, tool frame
    effort: str = "applied"
    effort_noise: float = 0.0  # N·m std, `measured` only

    def __post_init__(self) -> None:
        check_sensor_values(
            self,
            (),
            ("velocity_cutoff", "position_noise", "velocity_noise", "force_noise", "moment_noise",
             "force_resolution", "moment_resolution", "effort_noise"),
        )
        bias = tuple(float(b) for b in self.wrench_bias)
        if len(bias) != 6 or not all(math.isfinite(b) for b in bias):
            raise ParameterError(f"sensors.wrench_bias must be six finite values (N, N·m), got {self.wrench_bias!r}")
        object.__setattr__(self, "wrench_bias", bias)


class ArmSensors:
    """Turns the true state of each period into a `SensorReading` (module docstring). Call
    `sense` exactly once per period, in order."""

    def __init__(self, params: SensorParams, period: float, joint_names: Sequence[str]) -> None:
        self.params = params
        self.period = period
        self.joint_names = tuple(joint_names)
        n = len(self.joint_names)
        p = params
        self._alpha = 1.0 - math.exp(-2.0 * math.pi * p.velocity_cutoff * period)
        velocity_noise = p.velocity_noise if p.velocity == "ideal" else 0.0
        effort_noise = p.effort_noise if p.effort == "measured" else 0.0
        # Columns of the standard normals per period: (std, first column) per noisy signal.
        widths = (("q", p.position_noise, n), ("v", velocity_noise, n), ("f", p.force_noise, 3),
                  ("m", p.moment_noise, 3), ("e", effort_noise, n))
        self._columns: dict[str, tuple[float, int, int]] = {}
        k = 0
        for name, std, width in widths:
            if std:
                self._columns[name] = (std, k, k + width)
                k += width
        self._width = k
        self._bias = np.array(p.wrench_bias)
        self._resolution = np.array([p.force_resolution] * 3 + [p.moment_resolution] * 3)
        self.reset()

    def set_wrench_bias(self, bias: Sequence[float]) -> None:
        """A new bias of the F/T sensor (six values, N and N·m, tool frame) from the next
        reading on (a bias that drifts while the arm runs); ParameterError, nothing changed,
        for another number of values or one that is not finite."""
        self.params = replace(self.params, wrench_bias=tuple(float(b) for b in bias))
        self._bias = np.array(self.params.wrench_bias)

    def reset(self) -> None:
        """Forget the past (the generator restarts from its seed)."""
        self._rng = np.random.default_rng(self.params.seed)
        self._block: Vec = np.empty((0, self._width))
        self._row = 0
        self._q_prev: Vec | None = None
        self._v_filt: Vec = np.zeros(len(self.joint_names))
        self._delayed: DelayLine[SensorReading] = DelayLine(int(self.params.delay_steps))

    def _noise(self, z: Vec | None, name: str) -> Vec | float:
        if z is None or name not in self._columns:
            return 0.0
        std, a, b = self._columns[name]
        return std * z[a:b]

    def sense(self, t: float, q: Vec, dq: Vec, tau: Vec, wrench: Vec) -> SensorReading:
        """The reading at t (s) of the true q (n,), q̇ (n,), applied τ (n,) and the contact
        wrench (6,) in the tool frame."""
        p = self.params
        z: Vec | None = None
        if self._width:
            if self._row == len(self._block):
                self._block, self._row = self._rng.standard_normal((NOISE_BLOCK, self._width)), 0
            z = self._block[self._row]
            self._row += 1
        pos = q + self._noise(z, "q")
        if p.encoder_resolution:
            step = 2.0 * math.pi / p.encoder_resolution
            pos = np.floor(pos / step) * step
        if p.velocity == "ideal":
            vel = dq + self._noise(z, "v")
        else:
            prev = self._q_prev
            diff = np.zeros_like(pos) if prev is None else (pos - prev) / self.period
            if p.velocity == "filtered":
                self._v_filt = self._v_filt + self._alpha * (diff - self._v_filt)
                vel = self._v_filt
            else:
                vel = diff
        self._q_prev = pos
        w = np.asarray(wrench, dtype=np.float64) + self._bias
        w[:3] += self._noise(z, "f")
        w[3:] += self._noise(z, "m")
        res = self._resolution
        if res.any():
            w = np.where(res > 0.0, np.rint(w / np.where(res > 0.0, res, 1.0)) * res, w)
        effort = tau + self._noise(z, "e")
        reading = SensorReading(t, self.joint_names, np.array(pos), np.array(vel), np.array(effort), w)
        return self._delayed(reading)._replace(t=t) if p.delay_steps else reading
