"""The plant: the true arm, its joint friction, an optional tip payload and the wall, integrated
over one control period at a time with the torque held constant (zero-order hold).

Friction (`friction.model`):
- `stick_slip` (default): Coulomb friction with stiction, τ_f ∈ c·Sign(q̇) + b·q̇. A joint at
  rest stays exactly at rest while the friction torque that holds it, found from the dynamics
  with that joint locked, is within ±c (docs/scenario.md: "a joint at rest stays at rest until
  the torque on it exceeds c"); a sliding joint feels c·sign(q̇) + b·q̇. Integrated event by
  event: RK4 within a mode (each joint stuck, or sliding one way), the instants where a
  sliding joint's velocity reaches zero or a stuck joint's holding torque reaches c located
  by bisection, the mode chosen anew there (of the 9 combinations, the one consistent with
  the set-valued law). Why this model: it is the paper's friction (Coulomb + viscous) taken
  literally, with no parameter it does not give; a smoothing c·tanh(q̇/v_s) turns stiction
  into a damper of c/v_s N·m·s/rad (200–300 at v_s = 0.01 rad/s) that TDE cancels almost
  perfectly, and converges only at v_s ≲ 1e-3 rad/s with 50+ RK4 steps per millisecond;
  LuGre would add bristle parameters that the paper does not give and a stiff state; a
  Karnopp velocity band lets a "stuck" joint creep and is a one-joint model.
- `tanh`: c·tanh(q̇/v_s) + b·q̇, v_s = `friction.smoothing_velocity`; kept for comparison.

Integration: classical fourth-order Runge–Kutta with `substeps` equal steps per control period.
`integrator.substeps` = 0 chooses them from the stiffest time constant of the current
parameters (`auto_substeps`): the eigenvalues λ of the dynamics linearised about rest in
contact with the wall, over every configuration of the arm without payload (a payload only
adds inertia), must satisfy |λ|·h ≤ 0.5. An explicit number whose step lies outside RK4's
stability region (|R(λh)| > 1 for some λ) is refused with the reason (`check_substeps`).
With the defaults the stiffest mode is the wall (√(Ke/m) ≈ 2.6e2 rad/s) and two steps of
0.5 ms are used; `tanh` at v_s = 1e-3 rad/s has a real mode near −2.7e4 1/s and needs 55.

The right-hand side and both integrators are in `imcic_ros/sim/dynamics.py`, in plain floats
compiled with numba.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace
from typing import Any, NamedTuple

import numpy as np

from imcic_ros.core.arm import ArmModel, Pair, Vec2, pair
from imcic_ros.core.parameters import SIM_NODE, defaults, merge
from imcic_ros.errors import ParameterError, SimulationError
from imcic_ros.sim.dynamics import Coefficients, rk4_period, stick_slip_period, tip_state
from imcic_ros.sim.wall import Wall

__all__ = [
    "FRICTION_MODELS",
    "Friction",
    "Measurement",
    "Plant",
    "PlantParams",
    "auto_substeps",
    "check_friction_model",
    "check_substeps",
    "plant_from_parameters",
    "plant_params",
    "rk4_instability",
    "stiffest_eigenvalues",
]

#: `friction.model` values: event-located stiction, or Coulomb friction smoothed by tanh.
FRICTION_MODELS = ("stick_slip", "tanh")
#: |λ|·h of the stiffest mode that `integrator.substeps` = 0 aims for (RK4's stability
#: boundary is at 2.6–2.8): results change by < 1 % when the step is halved (test_plant.py).
AUTO_STEP_TARGET = 0.5


def check_friction_model(smoothing_velocity: float, model: str, unit: str) -> None:
    """ParameterError unless `model` is one of FRICTION_MODELS and v_s = `smoothing_velocity`
    (in `unit`) is > 0: the checks of this plant's friction and of the URDF plant's
    (sim/urdf/friction.py), which share the model."""
    if not (math.isfinite(smoothing_velocity) and smoothing_velocity > 0.0):
        raise ParameterError(f"friction.smoothing_velocity must be > 0{unit}, got {smoothing_velocity}")
    if model not in FRICTION_MODELS:
        raise ParameterError(f"friction.model = {model!r} is not allowed: one of {', '.join(FRICTION_MODELS)}")


@dataclass(frozen=True)
class Friction:
    """Joint friction: Coulomb c (N·m) with stiction, or smoothed as c·tanh(q̇/v_s), plus
    viscous b·q̇ (b in N·m·s/rad). model: `stick_slip` | `tanh`; smoothing_velocity: v_s, rad/s,
    used by `tanh` only."""

    coulomb: tuple[float, float] = (2.0, 3.08)
    viscous: tuple[float, float] = (0.614, 0.614)
    smoothing_velocity: float = 1e-3
    model: str = "stick_slip"

    def __post_init__(self) -> None:
        for name in ("coulomb", "viscous"):
            pair = tuple(float(v) for v in getattr(self, name))
            if len(pair) != 2 or not all(math.isfinite(v) and v >= 0.0 for v in pair):
                raise ParameterError(f"friction.{name} must be two finite values >= 0, got {list(pair)}")
            object.__setattr__(self, name, pair)
        check_friction_model(self.smoothing_velocity, self.model, " rad/s")

    def torque(self, dq: Vec2) -> Vec2:
        """τ_f(q̇), N·m, opposing the motion, for a joint that moves (the sliding branch;
        0 for the Coulomb part of a joint at rest, whose friction the dynamics decide)."""
        c, b, vs = self.coulomb, self.viscous, self.smoothing_velocity
        if self.model == "tanh":
            return np.array([c[i] * math.tanh(dq[i] / vs) + b[i] * dq[i] for i in range(2)])
        return np.array([c[i] * float(np.sign(dq[i])) + b[i] * dq[i] for i in range(2)])


@dataclass(frozen=True)
class PlantParams:
    """Everything that defines the simulated world. period: control period L, s; substeps:
    RK4 steps per period, 0 = chosen from the stiffest time constant (`auto_substeps`)."""

    arm: ArmModel = field(default_factory=ArmModel)
    wall: Wall = field(default_factory=Wall)
    friction: Friction = field(default_factory=Friction)
    period: float = 0.001
    substeps: int = 0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.period) and 0.0 < self.period <= 0.1):
            raise ParameterError(f"the control period must be in (0, 0.1] s, got {self.period}")
        if not (0 <= int(self.substeps) <= 100_000):
            raise ParameterError(f"integrator.substeps must be in [0, 100000] (0 = automatic), got {self.substeps}")

    @property
    def steps_per_period(self) -> int:
        """The RK4 steps per control period in use: `substeps`, or the automatic choice."""
        return int(self.substeps) if self.substeps else auto_substeps(self)


class Measurement(NamedTuple):
    """A state of the arm at time t (s): joint angles q (rad), velocities dq (rad/s), the
    torque applied over the last period tau (N·m) and F_e (N), the force of the tip on the wall,
    each as a float pair (`arm.Pair`: a 1 kHz loop pays ~1 µs per numpy operation on a 2-vector).
    The plant gives the truth; `imcic_ros.sim.sensors` turns it into what the sensors report."""

    t: float
    q: Pair
    dq: Pair
    tau: Pair
    f_ext: Pair


# ---- step size ----------------------------------------------------------------------------
def stiffest_eigenvalues(params: PlantParams) -> np.ndarray:
    """The eigenvalues λ (1/s, complex) of the dynamics linearised about rest, in contact with
    the wall, for configurations over the whole joint space of the arm without payload, shape (K,).

    Linearised: d/dt [δq, δq̇] = [[0, I], [−M⁻¹K, −M⁻¹D]] with K = Ke·j jᵀ (j the y row of J)
    and D = diag(b) + Be·j jᵀ, plus diag(c/v_s) for `tanh` (its slope at q̇ = 0; stiction
    contributes no slope: its events are located, not integrated through).
    """
    arm = params.arm.with_payload(0.0)
    fr, wall = params.friction, params.wall
    q1 = np.linspace(-math.pi, math.pi, 24, endpoint=False)
    q2 = np.linspace(0.02, math.pi - 0.02, 24)
    g1, g2 = np.meshgrid(q1, q2, indexing="ij")
    qs = np.column_stack([g1.ravel(), g2.ravel()])
    slope = np.array(fr.viscous, dtype=float)
    if fr.model == "tanh":
        slope = slope + np.array(fr.coulomb) / fr.smoothing_velocity
    systems = np.zeros((len(qs), 4, 4))
    for i, q in enumerate(qs):
        j = arm.jacobian(q)[1]
        jj = np.outer(j, j)
        m_inv = np.linalg.inv(arm.mass_matrix(q))
        systems[i, 0:2, 2:4] = np.eye(2)
        systems[i, 2:4, 0:2] = -m_inv @ (wall.stiffness * jj)
        systems[i, 2:4, 2:4] = -m_inv @ (np.diag(slope) + wall.damping * jj)
    return np.linalg.eigvals(systems).ravel()


def _rk4_gain(z: np.ndarray) -> np.ndarray:
    """|R(z)| of classical RK4, R(z) = 1 + z + z²/2 + z³/6 + z⁴/24."""
    return np.abs(1.0 + z + z**2 / 2.0 + z**3 / 6.0 + z**4 / 24.0)


def auto_substeps(params: PlantParams) -> int:
    """The RK4 steps per control period for which |λ|·h ≤ AUTO_STEP_TARGET for every λ of
    `stiffest_eigenvalues` (at least 1). They do not depend on the payload (the eigenvalues are
    those of the arm without it), so the ~40 ms of eigenvalues are computed once per arm, wall,
    friction and period (a sweep builds hundreds of plants that differ in payload or sensors)."""
    return _auto_substeps(replace(params, arm=params.arm.with_payload(0.0), substeps=0))


@functools.lru_cache(maxsize=64)
def _auto_substeps(params: PlantParams) -> int:
    rate = float(np.max(np.abs(stiffest_eigenvalues(params))))
    return max(1, math.ceil(rate * params.period / AUTO_STEP_TARGET - 1e-9))


def check_substeps(params: PlantParams) -> None:
    """Raise ParameterError if an explicit `substeps` puts a mode outside RK4's stability region."""
    if not params.substeps:
        return
    unstable = rk4_instability(stiffest_eigenvalues(params), params.period / int(params.substeps))
    if unstable:
        raise ParameterError(
            f"integrator.substeps = {params.substeps} is unstable: {unstable} (friction.model = "
            f"{params.friction.model}). Use at least {auto_substeps(params)} substeps, or 0 to choose them "
            "from the parameters."
        )


def rk4_instability(lam: np.ndarray, h: float) -> str:
    """Why RK4 steps of h (s) are unstable for the modes `lam` (1/s), or "" when they are not (a
    growing mode, Re λ > 0, is the physics, e.g. gravity, not the integrator)."""
    lam = lam[lam.real <= 0.0]
    gain = _rk4_gain(lam * h)
    if np.all(gain <= 1.0 + 1e-12):
        return ""
    worst = lam[int(np.argmax(gain))]
    return (
        f"a step of {h * 1e3:.4g} ms puts the stiffest mode (λ = {worst.real:.4g}{worst.imag:+.4g}j 1/s) outside "
        f"the RK4 stability region (|R(λh)| = {float(np.max(gain)):.3g} > 1)"
    )


class Plant:
    """The simulated arm and wall, advanced one control period per `step`."""

    def __init__(self, params: PlantParams, q0: Vec2, dq0: Vec2 | None = None) -> None:
        check_substeps(params)
        self.substeps = params.steps_per_period  # a payload only slows the arm: kept when it changes
        self.params = params
        self.steps = 0
        # The state as floats (q1, q2, q̇1, q̇2) and the torque held over the last period.
        self._x: tuple[float, float, float, float] = (*pair(q0), *((0.0, 0.0) if dq0 is None else pair(dq0)))
        self._tau: Pair = (0.0, 0.0)
        self._load(params)
        # Load (or compile) the kernels now: their first call costs ~0.25 s, which must not
        # fall on the first step of a 1 kHz loop.
        self._kernel(self._c, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, params.period, 0)
        tip_state(self._c, 0.0, 0.0, 0.0, 0.0)

    def _load(self, params: PlantParams) -> None:
        self.params = params
        self._kernel = stick_slip_period if params.friction.model == "stick_slip" else rk4_period
        a1, a2, a3, g1, g2 = params.arm.coefficients
        fr = params.friction
        wall = params.wall
        # All floats, so that the compiled kernels see one tuple type.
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
        check_substeps(params)
        self.substeps = params.steps_per_period
        self._load(params)

    def step(self, tau: Vec2 | Pair) -> None:
        """Advance one control period L with τ (N·m) held constant. A step whose integration
        leaves the finite numbers raises SimulationError and keeps the state."""
        t1, t2 = float(tau[0]), float(tau[1])
        if not (math.isfinite(t1) and math.isfinite(t2)):
            raise ParameterError(f"the plant was given a non-finite torque {tau!r}")
        n = self.substeps
        x = self._kernel(self._c, *self._x, t1, t2, self.params.period / n, n)
        if not (math.isfinite(x[0]) and math.isfinite(x[1]) and math.isfinite(x[2]) and math.isfinite(x[3])):
            raise SimulationError(
                f"the arm's integration of step {self.steps + 1} diverged with τ = ({t1:.6g}, {t2:.6g}) N·m from "
                f"q̇ = ({self._x[2]:.6g}, {self._x[3]:.6g}) rad/s; the state stays as it was. A torque this far beyond "
                f"the arm's outruns {n} RK4 step(s): hold the controller's effort_limit to the arm's, or raise "
                "integrator.substeps"
            )
        self._x = x
        self._tau = (t1, t2)
        self.steps += 1

    def reset(self, q0: Vec2) -> None:
        """Back to rest at q0, at t = 0, with no torque applied."""
        self.steps = 0
        self._x, self._tau = (*pair(q0), 0.0, 0.0), (0.0, 0.0)

    @property
    def q(self) -> Vec2:
        """Joint angles now, rad (a new array)."""
        return np.array(self._x[0:2])

    @property
    def dq(self) -> Vec2:
        """Joint velocities now, rad/s (a new array)."""
        return np.array(self._x[2:4])

    @property
    def tau(self) -> Vec2:
        """The torque held over the last period, N·m (a new array)."""
        return np.array(self._tau)

    @property
    def t(self) -> float:
        """Sim time t_k = k·L, s (counted in steps: no accumulated rounding)."""
        return self.steps * self.params.period

    def contact_force(self) -> Pair:
        """True F_e, N, at the current state."""
        y, dy = tip_state(self._c, *self._x)
        return (0.0, self.params.wall.normal_force(y, dy))

    def truth(self) -> Measurement:
        """The true state now."""
        q1, q2, w1, w2 = self._x
        return Measurement(self.steps * self.params.period, (q1, q2), (w1, w2), self._tau, self.contact_force())

    def energy(self) -> float:
        """Kinetic + gravitational + wall-spring energy of the true system, J."""
        arm = self.params.arm
        y = float(arm.forward_kinematics(self.q)[1])
        return arm.kinetic_energy(self.q, self.dq) + arm.potential_energy(self.q) + self.params.wall.potential_energy(y)


def plant_params(values: dict[str, Any]) -> PlantParams:
    """The world described by the simulator's validated parameters (imcic_ros.core.parameters)."""
    arm = ArmModel(
        tuple(values["arm.link_lengths"]), tuple(values["arm.link_masses"]), values["payload_mass"], values["gravity"]
    )
    friction = Friction(
        tuple(values["friction.coulomb"]),
        tuple(values["friction.viscous"]),
        values["friction.smoothing_velocity"],
        values["friction.model"],
    )
    return PlantParams(
        arm=arm,
        wall=Wall(values["wall.y"], values["wall.stiffness"], values["wall.damping"]),
        friction=friction,
        period=1.0 / values["rate_hz"],
        substeps=values["integrator.substeps"],
    )


def plant_from_parameters(values: dict[str, Any]) -> Plant:
    """The plant described by the simulator's parameters (defaults for those not given), at
    rest at the inverse kinematics (q2 > 0) of `initial_position`."""
    v = merge(SIM_NODE, defaults(SIM_NODE), values)
    params = plant_params(v)
    return Plant(params, params.arm.inverse_kinematics(np.asarray(v["initial_position"])))
