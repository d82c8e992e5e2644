"""The plant: the true arm, its joint friction, an optional tip payload and the wall, integrated
over one control period at a time with the torque held constant (zero-order hold).

Integration: classical fourth-order Runge-Kutta with `substeps` equal internal steps per
control period. Coulomb friction is smoothed, c·tanh(q̇ / v_s), so that the right-hand side is
Lipschitz and the fixed-step integrator does not chatter around q̇ = 0 (*assumed*: the paper
does not say how it treats friction; v_s is the parameter `friction.smoothing_velocity`).
The fastest time constants with the defaults are the wall (√(Ke/m) ≈ 260 rad/s) and the
smoothed friction (c/(v_s·M22) ≈ 1.6e3 1/s); four substeps of 0.25 ms keep both well inside
RK4's stability region, and test_plant.py shows the error falling at fourth order as the step
shrinks.

The right-hand side is written with plain floats and compiled with numba: it runs 16 times
per control period, and an in-process run of the 20 s task must take well under a second.
The same functions run uncompiled through `.py_func`, and the tests cross-check them against
`ArmModel.mass_matrix` / `coriolis` / `Friction.torque` / `Wall.normal_force`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from imcic_ros.arm import ArmModel, Pair, Vec2, pair
from imcic_ros.errors import ParameterError
from imcic_ros.parameters import SIM_NODE, defaults, merge

from .wall import Wall

__all__ = [
    "Friction",
    "Measurement",
    "Plant",
    "PlantParams",
    "SensorNoise",
    "joint_acceleration",
    "plant_from_parameters",
    "rk4_period",
]


@dataclass(frozen=True)
class Friction:
    """Joint friction τ_f = c·tanh(q̇/v_s) + b·q̇.

    coulomb: c, N·m; viscous: b, N·m·s/rad; smoothing_velocity: v_s, rad/s (*assumed* 0.01).
    """

    coulomb: tuple[float, float] = (2.0, 3.08)
    viscous: tuple[float, float] = (0.614, 0.614)
    smoothing_velocity: float = 0.01

    def __post_init__(self) -> None:
        for name in ("coulomb", "viscous"):
            pair = tuple(float(v) for v in getattr(self, name))
            if len(pair) != 2 or not all(math.isfinite(v) and v >= 0.0 for v in pair):
                raise ParameterError(f"friction.{name} must be two finite values >= 0, got {list(pair)}")
            object.__setattr__(self, name, pair)
        if not (math.isfinite(self.smoothing_velocity) and self.smoothing_velocity > 0.0):
            raise ParameterError(f"friction.smoothing_velocity must be > 0 rad/s, got {self.smoothing_velocity}")

    def torque(self, dq: Vec2) -> Vec2:
        """τ_f(q̇), N·m, opposing the motion."""
        c, b, vs = self.coulomb, self.viscous, self.smoothing_velocity
        return np.array([c[i] * math.tanh(dq[i] / vs) + b[i] * dq[i] for i in range(2)])


@dataclass(frozen=True)
class SensorNoise:
    """Zero-mean Gaussian noise added to what the sensors report (not to the truth).

    position: std of joint angles, rad; velocity: std of joint velocities, rad/s;
    force: std of each F_e component, N; seed: of the generator, for repeatable runs.
    """

    position: float = 0.0
    velocity: float = 0.0
    force: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("position", "velocity", "force"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ParameterError(f"noise.{name} must be a finite std >= 0, got {value}")

    @property
    def enabled(self) -> bool:
        return self.position > 0.0 or self.velocity > 0.0 or self.force > 0.0


@dataclass(frozen=True)
class PlantParams:
    """Everything that defines the simulated world. period: control period L, s."""

    arm: ArmModel = field(default_factory=ArmModel)
    wall: Wall = field(default_factory=Wall)
    friction: Friction = field(default_factory=Friction)
    noise: SensorNoise = field(default_factory=SensorNoise)
    period: float = 0.001
    substeps: int = 4

    def __post_init__(self) -> None:
        if not (math.isfinite(self.period) and 0.0 < self.period <= 0.1):
            raise ParameterError(f"the control period must be in (0, 0.1] s, got {self.period}")
        if not (1 <= int(self.substeps) <= 1000):
            raise ParameterError(f"integrator.substeps must be in [1, 1000], got {self.substeps}")


class Measurement(NamedTuple):
    """What the sensors report at time t (s): joint angles q (rad), velocities dq (rad/s),
    the torque applied over the last period tau (N·m) and F_e (N), the force of the tip on the wall."""

    t: float
    q: Vec2
    dq: Vec2
    tau: Vec2
    f_ext: Vec2


Coefficients = tuple[
    float, float, float, float, float, float, float, float, float, float, float, float, float, float, float
]


@njit(cache=True)
def joint_acceleration(
    c: Coefficients, q1: float, q2: float, w1: float, w2: float, t1: float, t2: float
) -> tuple[float, float]:
    """q̈ from M q̈ = τ − c(q, q̇) − g(q) − τ_f(q̇) − Jᵀ F_e, in floats.

    c = (a1, a2, a3, g1, g2, l1, l2, c1, c2, b1, b2, 1/v_s, y_wall, Ke, Be), see `Plant._load`.
    """
    a1, a2, a3, g1, g2, l1, l2, c1, c2, b1, b2, ivs, yw, ke, be = c
    cos2, sin2 = math.cos(q2), math.sin(q2)
    m11 = a1 + a2 + 2.0 * a3 * cos2
    m12 = a2 + a3 * cos2
    h = a3 * sin2
    q12 = q1 + q2
    cq1, sq1, cq12, sq12 = math.cos(q1), math.sin(q1), math.cos(q12), math.sin(q12)
    r1 = t1 + h * w2 * (2.0 * w1 + w2) - g1 * cq1 - g2 * cq12 - c1 * math.tanh(w1 * ivs) - b1 * w1
    r2 = t2 - h * w1 * w1 - g2 * cq12 - c2 * math.tanh(w2 * ivs) - b2 * w2
    depth = l1 * sq1 + l2 * sq12 - yw
    if depth > 0.0:
        # Only the y row of J enters Jᵀ F_e; ẏ = J[1] q̇.
        jy1, jy2 = l1 * cq1 + l2 * cq12, l2 * cq12
        fy = ke * depth + be * (jy1 * w1 + jy2 * w2)
        if fy > 0.0:
            r1 -= jy1 * fy
            r2 -= jy2 * fy
    det = m11 * a2 - m12 * m12
    return (a2 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det


@njit(cache=True)
def rk4_period(
    c: Coefficients, q1: float, q2: float, w1: float, w2: float, t1: float, t2: float, h: float, n: int
) -> tuple[float, float, float, float]:
    """n classical RK4 steps of size h (s) of the state (q1, q2, q̇1, q̇2) with τ = (t1, t2) held."""
    for _ in range(n):
        hh = 0.5 * h
        k1a, k1b = joint_acceleration(c, q1, q2, w1, w2, t1, t2)
        v2a, v2b = w1 + hh * k1a, w2 + hh * k1b
        k2a, k2b = joint_acceleration(c, q1 + hh * w1, q2 + hh * w2, v2a, v2b, t1, t2)
        v3a, v3b = w1 + hh * k2a, w2 + hh * k2b
        k3a, k3b = joint_acceleration(c, q1 + hh * v2a, q2 + hh * v2b, v3a, v3b, t1, t2)
        v4a, v4b = w1 + h * k3a, w2 + h * k3b
        k4a, k4b = joint_acceleration(c, q1 + h * v3a, q2 + h * v3b, v4a, v4b, t1, t2)
        q1 += h / 6.0 * (w1 + 2.0 * v2a + 2.0 * v3a + v4a)
        q2 += h / 6.0 * (w2 + 2.0 * v2b + 2.0 * v3b + v4b)
        w1 += h / 6.0 * (k1a + 2.0 * k2a + 2.0 * k3a + k4a)
        w2 += h / 6.0 * (k1b + 2.0 * k2b + 2.0 * k3b + k4b)
    return q1, q2, w1, w2


@njit(cache=True)
def tip_state(c: Coefficients, q1: float, q2: float, w1: float, w2: float) -> tuple[float, float]:
    """(y, ẏ) of the tip, m and m/s."""
    l1, l2 = c[5], c[6]
    q12 = q1 + q2
    return l1 * math.sin(q1) + l2 * math.sin(q12), (l1 * math.cos(q1) + l2 * math.cos(q12)) * w1 + l2 * math.cos(
        q12
    ) * w2


class Plant:
    """The simulated arm and wall, advanced one control period per `step`."""

    def __init__(self, params: PlantParams, q0: Vec2, dq0: Vec2 | None = None) -> None:
        self.params = params
        self.steps = 0
        self.q = np.array(q0, dtype=float)
        self.dq = np.zeros(2) if dq0 is None else np.array(dq0, dtype=float)
        self.tau = np.zeros(2)
        self._rng = np.random.default_rng(params.noise.seed)
        self._load(params)
        # Load (or compile) the kernels now: their first call costs ~0.25 s, which must not
        # fall on the first step of a 1 kHz loop.
        rk4_period(self._c, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, params.period, 0)
        tip_state(self._c, 0.0, 0.0, 0.0, 0.0)

    def _load(self, params: PlantParams) -> None:
        self.params = params
        a1, a2, a3, g1, g2 = params.arm.coefficients
        fr = params.friction
        wall = params.wall
        # All floats, so that the compiled rk4_period sees one tuple type.
        self._c: Coefficients = tuple(
            float(v)
            for v in (  # type: ignore[assignment]
                a1,
                a2,
                a3,
                g1,
                g2,
                params.arm.link_lengths[0],
                params.arm.link_lengths[1],
                fr.coulomb[0],
                fr.coulomb[1],
                fr.viscous[0],
                fr.viscous[1],
                1.0 / fr.smoothing_velocity,
                wall.y,
                wall.stiffness,
                wall.damping,
            )
        )

    def set_payload(self, payload_mass: float) -> None:
        """Change the tip payload (kg) from now on: the paper's "unknown payload"."""
        self._load(replace(self.params, arm=self.params.arm.with_payload(payload_mass)))

    def set_params(self, params: PlantParams) -> None:
        """Swap the world's parameters, keeping the state."""
        self._load(params)

    def step(self, tau: Vec2 | Pair) -> None:
        """Advance one control period L with τ (N·m) held constant."""
        t1, t2 = pair(tau)
        if not (math.isfinite(t1) and math.isfinite(t2)):
            raise ParameterError(f"the plant was given a non-finite torque {tau!r}")
        n = int(self.params.substeps)
        q1, q2 = self.q.tolist()
        w1, w2 = self.dq.tolist()
        state = np.array([*rk4_period(self._c, q1, q2, w1, w2, t1, t2, self.params.period / n, n), t1, t2])
        self.q, self.dq, self.tau = state[0:2], state[2:4], state[4:6]
        self.steps += 1

    @property
    def t(self) -> float:
        """Sim time t_k = k·L, s (counted in steps: no accumulated rounding)."""
        return self.steps * self.params.period

    def contact_force(self) -> Vec2:
        """True F_e, N, at the current state."""
        q1, q2 = self.q.tolist()
        w1, w2 = self.dq.tolist()
        y, dy = tip_state(self._c, q1, q2, w1, w2)
        return np.array([0.0, self.params.wall.normal_force(y, dy)])

    def measure(self) -> Measurement:
        """What the sensors report now, with the configured noise added. The arrays are the
        plant's own (it replaces, never mutates, them) unless noise is added to copies."""
        q, dq, f = self.q, self.dq, self.contact_force()
        noise = self.params.noise
        if noise.enabled:
            q, dq = q.copy(), dq.copy()
            q += self._rng.normal(0.0, noise.position, 2) if noise.position else 0.0
            dq += self._rng.normal(0.0, noise.velocity, 2) if noise.velocity else 0.0
            f += self._rng.normal(0.0, noise.force, 2) if noise.force else 0.0
        return Measurement(self.t, q, dq, self.tau, f)

    def energy(self) -> float:
        """Kinetic + gravitational + wall-spring energy of the true system, J."""
        arm = self.params.arm
        y = float(arm.forward_kinematics(self.q)[1])
        return arm.kinetic_energy(self.q, self.dq) + arm.potential_energy(self.q) + self.params.wall.potential_energy(y)


def plant_from_parameters(values: dict[str, Any]) -> Plant:
    """The plant described by the simulator's parameters (see imcic_ros.parameters.SIM_PARAMS),
    at rest at the inverse kinematics (q2 > 0) of `initial_position`."""
    v = merge(SIM_NODE, defaults(SIM_NODE), values)
    arm = ArmModel(tuple(v["arm.link_lengths"]), tuple(v["arm.link_masses"]), v["payload_mass"], v["gravity"])
    params = PlantParams(
        arm=arm,
        wall=Wall(v["wall.y"], v["wall.stiffness"], v["wall.damping"]),
        friction=Friction(tuple(v["friction.coulomb"]), tuple(v["friction.viscous"]), v["friction.smoothing_velocity"]),
        noise=SensorNoise(v["noise.position"], v["noise.velocity"], v["noise.force"], v["noise.seed"]),
        period=1.0 / v["rate_hz"],
        substeps=v["integrator.substeps"],
    )
    return Plant(params, arm.inverse_kinematics(np.asarray(v["initial_position"])))
