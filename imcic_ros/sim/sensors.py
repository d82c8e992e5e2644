"""The sensor and actuator chain between the true arm and the controller (*assumed*: the
paper's simulation is silent about it; the `paper` profile makes it ideal, the `realistic`
profile gives it the values of a real arm of this size, see imcic_ros/core/profiles.py).

Per control period k, from the true state (q, q̇, F_e) at t_k:
- joint angles: q + n_q (noise.position, rad std), then an absolute encoder of N counts per
  revolution (sensors.encoder_resolution, 0 = ideal) reports floor(q / Δ)·Δ, Δ = 2π/N;
- joint velocities (sensors.velocity): `ideal` the true q̇ + n_v (noise.velocity, rad/s std);
  `difference` the backward difference of the reported angles, (q_k − q_{k−1})/L, as a drive
  without a velocity observer gives it; `filtered` that difference through a first-order
  low-pass of cut-off f_c (sensors.velocity_cutoff, Hz), v_k = v_{k−1} + α(d_k − v_{k−1}),
  α = 1 − exp(−2π f_c L), which lags the true velocity by about 1/(2π f_c) s;
- F_e: in the sensor's frame (sensors.wrench_frame: `base`, base_link, or `tool`, rotated by
  −(q1 + q2) at the true angles, where the sensor at the tip is), plus the sensor's bias
  (sensors.force_bias, N, in its frame), + n_F (noise.force, N std, each axis), then quantised
  to the sensor's resolution (sensors.force_resolution, N, 0 = ideal), rounded to the nearest step;
- effort (sensors.effort): `applied` the torque applied over the last period, `measured` a
  driver's reading of it, + n_τ (noise.effort, N·m std, each joint);
- delay (sensors.delay_steps = d): what is published at t_k is what was sensed at t_{k−d}
  (the first d periods repeat the first measurement). It is stamped t_k, the time at which
  it becomes available, as a driver stamps what it receives: a controller that reads the
  stamp cannot see the delay, as on a real arm.
The actuator chain delays commands by a periods (actuator.delay_steps = a): the torque
applied over [t_k, t_k + L] is the command that answered the state of t_{k−a} (zero torque
before the first). A real 1 kHz loop that samples at t_k and writes its command at the next
bus cycle has a = 1; the lockstep loop without delay has a = 0.
Noise comes from one generator seeded with noise.seed and is drawn the same number of times
every period, so a lockstep run is repeatable to the bit.
What the sensors publish beyond these numbers (the joints' names and order, the wrench's frame
name and stamp, the clock) is the simulator node's: the in-process runner has no messages.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from functools import cached_property
from typing import Any, Generic, TypeVar

import numpy as np

from imcic_ros.core.arm import Pair
from imcic_ros.core.force_sensor import WRENCH_FRAMES, base_to_tool
from imcic_ros.core.parameters.driver import EFFORT_SENSORS
from imcic_ros.errors import ParameterError
from imcic_ros.sim.plant import Measurement

__all__ = ["VELOCITY_ESTIMATES", "ActuatorDelay", "DelayLine", "SensorChain", "SensorParams", "check_sensor_values"]

VELOCITY_ESTIMATES = ("ideal", "difference", "filtered")
T = TypeVar("T")
#: Periods of noise drawn from the generator at a time (`SensorChain._normals`).
NOISE_BLOCK = 1024


def check_sensor_values(
    params: Any, choices: tuple[tuple[str, str, tuple[str, ...]], ...], non_negative: tuple[str, ...]
) -> None:
    """The checks every sensor chain's parameters share (this one's and the URDF plant's,
    sim/urdf/sensors.py): `velocity` and `effort` among theirs (and `choices`), the numbers
    named in `non_negative` finite and >= 0, the velocity filter's cut-off, the counts."""
    for name, choice, allowed in (
        ("sensors.velocity", params.velocity, VELOCITY_ESTIMATES),
        *choices,
        ("sensors.effort", params.effort, EFFORT_SENSORS),
    ):
        if choice not in allowed:
            raise ParameterError(f"{name} = {choice!r} is not allowed: one of {', '.join(allowed)}")
    for name in non_negative:
        value = float(getattr(params, name))
        if not (math.isfinite(value) and value >= 0.0):
            raise ParameterError(f"sensor parameter {name} must be finite and >= 0, got {value}")
    if params.velocity == "filtered" and not params.velocity_cutoff > 0.0:
        raise ParameterError("sensors.velocity_cutoff must be > 0 Hz with sensors.velocity = filtered")
    if int(params.encoder_resolution) < 0 or int(params.delay_steps) < 0:
        raise ParameterError("sensors.encoder_resolution and sensors.delay_steps must be >= 0")


@dataclass(frozen=True)
class SensorParams:
    """The sensor chain's parameters (see the module docstring for each)."""

    encoder_resolution: int = 0  # counts per revolution, 0 = ideal
    velocity: str = "ideal"
    velocity_cutoff: float = 100.0  # Hz, `filtered` only
    position_noise: float = 0.0  # rad std
    velocity_noise: float = 0.0  # rad/s std, `ideal` only
    force_noise: float = 0.0  # N std
    force_resolution: float = 0.0  # N, 0 = ideal
    delay_steps: int = 0
    seed: int = 0
    force_bias: Pair = (0.0, 0.0)  # N, in the sensor's frame
    wrench_frame: str = "base"
    effort: str = "applied"
    effort_noise: float = 0.0  # N·m std, `measured` only

    def __post_init__(self) -> None:
        check_sensor_values(
            self,
            (("sensors.wrench_frame", self.wrench_frame, WRENCH_FRAMES),),
            ("velocity_cutoff", "position_noise", "velocity_noise", "force_noise", "force_resolution", "effort_noise"),
        )
        if len(self.force_bias) != 2 or not all(math.isfinite(b) for b in self.force_bias):
            raise ParameterError(f"sensors.force_bias must be two finite forces, got {self.force_bias!r}")

    @classmethod
    def from_parameters(cls, v: Mapping[str, Any]) -> SensorParams:
        """From the simulator's validated parameter values."""
        return cls(
            encoder_resolution=int(v["sensors.encoder_resolution"]),
            velocity=str(v["sensors.velocity"]),
            velocity_cutoff=float(v["sensors.velocity_cutoff"]),
            position_noise=float(v["noise.position"]),
            velocity_noise=float(v["noise.velocity"]),
            force_noise=float(v["noise.force"]),
            force_resolution=float(v["sensors.force_resolution"]),
            delay_steps=int(v["sensors.delay_steps"]),
            seed=int(v["noise.seed"]),
            force_bias=(float(v["sensors.force_bias"][0]), float(v["sensors.force_bias"][1])),
            wrench_frame=str(v["sensors.wrench_frame"]),
            effort=str(v["sensors.effort"]),
            effort_noise=float(v["noise.effort"]),
        )

    @cached_property
    def velocity_noise_used(self) -> float:
        """noise.velocity where it applies (sensors.velocity = ideal), else 0."""
        return self.velocity_noise if self.velocity == "ideal" else 0.0

    @cached_property
    def effort_noise_used(self) -> float:
        """noise.effort where it applies (sensors.effort = measured), else 0."""
        return self.effort_noise if self.effort == "measured" else 0.0

    @cached_property
    def noisy(self) -> bool:
        """Does any signal get noise?"""
        return bool(self.noise_columns)

    @cached_property
    def noise_columns(self) -> int:
        """Standard normals drawn per period: two per noisy signal."""
        stds = (self.position_noise, self.velocity_noise_used, self.force_noise, self.effort_noise_used)
        return 2 * sum(1 for std in stds if std)

    @property
    def encoder_step(self) -> float:
        """Δ = 2π/N, rad (0 for an ideal encoder)."""
        return 2.0 * math.pi / self.encoder_resolution if self.encoder_resolution else 0.0

    @cached_property
    def ideal(self) -> bool:
        """No noise, no quantisation, no delay, the true velocity: measurement = truth."""
        return (
            self.encoder_resolution == 0
            and self.velocity == "ideal"
            and self.position_noise == 0.0
            and self.velocity_noise == 0.0
            and self.force_noise == 0.0
            and self.force_resolution == 0.0
            and self.delay_steps == 0
            and self.force_bias == (0.0, 0.0)
            and self.wrench_frame == "base"
            and self.effort_noise_used == 0.0
        )


def _quantised(x: float, step: float, to_int: Callable[[float], int]) -> float:
    """to_int(x / step) · step (math.floor, or round: half to even), as numpy's floor and rint
    give it, the sign of a zero included (numpy's floor(−0.3) · step is −0.0, Python's int 0)."""
    n = to_int(x / step)
    return n * step if n else math.copysign(0.0, x) * step


class SensorChain:
    """Turns the true state of each period into what the sensors publish (module docstring).
    Call `sense` exactly once per period, in order."""

    def __init__(self, params: SensorParams, period: float) -> None:
        self.params = params
        self.period = period
        self._alpha = 1.0 - math.exp(-2.0 * math.pi * params.velocity_cutoff * period)
        self.reset()

    def reset(self) -> None:
        """Forget the past (the generator restarts from its seed)."""
        self._rng = np.random.default_rng(self.params.seed)
        self._noise: list[list[float]] = []  # standard normals of the periods to come, last first
        self._q_prev: Pair | None = None
        self._v_filt: Pair = (0.0, 0.0)
        self._delayed: DelayLine[Measurement] = DelayLine(int(self.params.delay_steps))

    def set_force_bias(self, bias: Pair) -> None:
        """The F/T sensor's bias from the next period on (it drifts while the arm runs)."""
        self.params = replace(self.params, force_bias=(float(bias[0]), float(bias[1])))

    def _normals(self) -> list[float]:
        """This period's standard normals, two per noisy signal in the order position, velocity,
        force, effort: the generator's stream in the order in which `rng.normal(0, std, 2)` per
        signal would draw it, taken NOISE_BLOCK periods at a time (one call instead of one per
        signal and period)."""
        if not self._noise:
            k = self.params.noise_columns
            self._noise = self._rng.standard_normal((NOISE_BLOCK, k)).tolist()[::-1]
        return self._noise.pop()

    def sense(self, truth: Measurement) -> Measurement:
        """The measurement published at truth.t. In floats, element by element: the same IEEE
        operations as on 2-vectors, and ~1 µs less per operation (`arm.Pair`)."""
        p = self.params
        if p.ideal:
            return truth
        z: list[float] = self._normals() if p.noisy else []
        i = 0
        q0, q1 = truth.q
        if p.position_noise:
            std = p.position_noise  # normal(0, std) is 0.0 + std·z, the sign of a zero included
            q0, q1 = q0 + (0.0 + std * z[0]), q1 + (0.0 + std * z[1])
            i = 2
        step = p.encoder_step
        if step:
            q0, q1 = _quantised(q0, step, math.floor), _quantised(q1, step, math.floor)
        q = (q0, q1)
        dq: Pair
        if p.velocity == "ideal":
            dq = truth.dq
            if p.velocity_noise:
                std = p.velocity_noise
                dq = (dq[0] + (0.0 + std * z[i]), dq[1] + (0.0 + std * z[i + 1]))
                i += 2
        else:
            prev = self._q_prev
            L = self.period
            diff = (0.0, 0.0) if prev is None else ((q0 - prev[0]) / L, (q1 - prev[1]) / L)
            if p.velocity == "filtered":
                a, (v0, v1) = self._alpha, self._v_filt
                self._v_filt = (v0 + a * (diff[0] - v0), v1 + a * (diff[1] - v1))
                dq = self._v_filt
            else:
                dq = diff
        self._q_prev = q
        f = truth.f_ext
        if p.wrench_frame == "tool":
            f = base_to_tool(f, truth.q[0], truth.q[1])
        bx, by = p.force_bias
        if bx or by:
            f = (f[0] + bx, f[1] + by)
        if p.force_noise:
            std = p.force_noise
            f = (f[0] + (0.0 + std * z[i]), f[1] + (0.0 + std * z[i + 1]))
            i += 2
        if p.force_resolution:
            r = p.force_resolution
            f = (_quantised(f[0], r, round), _quantised(f[1], r, round))
        tau = truth.tau
        if p.effort_noise_used:
            std = p.effort_noise_used
            tau = (tau[0] + (0.0 + std * z[i]), tau[1] + (0.0 + std * z[i + 1]))
        sensed = Measurement(truth.t, q, dq, tau, f)
        if not p.delay_steps:
            return sensed
        old = self._delayed(sensed)
        return Measurement(truth.t, old.q, old.dq, old.tau, old.f_ext)


class DelayLine(Generic[T]):
    """What was given `steps` calls ago; the first item until there is one that old (the
    sensors' `delay_steps`: a delayed sensor starts at its first reading)."""

    def __init__(self, steps: int) -> None:
        self.steps = steps
        self._queue: deque[T] = deque()

    def __call__(self, item: T) -> T:
        if not self.steps:
            return item
        if not self._queue:
            self._queue.extend([item] * self.steps)
        self._queue.append(item)
        return self._queue.popleft()

    def pending(self) -> list[T]:
        """The items still to come out, oldest first."""
        return list(self._queue)


class ActuatorDelay:
    """Commands applied `steps` periods after they were given (zero torque before the first)."""

    def __init__(self, steps: int) -> None:
        if steps < 0:
            raise ParameterError(f"actuator.delay_steps must be >= 0, got {steps}")
        self.steps = steps
        self.reset()

    def reset(self) -> None:
        self._queue: deque[Pair] = deque([(0.0, 0.0)] * self.steps)

    def apply(self, command: Pair) -> Pair:
        """The torque to apply over this period, given this period's command."""
        if not self.steps:
            return command
        self._queue.append(command)
        return self._queue.popleft()
