"""`UrdfPlant`: the simulated truth of any URDF arm (docs/robot-model.md, "A plant for any arm").

The plant integrates the arm's rigid-body dynamics (`UrdfArm.forward_dynamics`, pinocchio's
ABA), the payload a point mass at the tool (`UrdfArm.with_payload`), driven by

    τ = τ_command − τ_f(q̇) − J_pᵀ F_e

with the joint friction τ_f of `JointFriction` and the wall plane's force F_e at the tool's
origin (`WallPlane`), over one control period at a time with the torque held (zero-order hold).
The scheme is the planar simulator's (`imcic_ros/sim/urdf/integration.py`): RK4, `substeps`
equal steps per period, stick and slip events and the wall's surface located by bisection.

`substeps` = 0 chooses the steps from the stiffest time constant as the planar plant does: the
eigenvalues λ of the dynamics linearised about rest in contact with the wall (the plane's normal
row of the Jacobian), over a fixed sample of configurations within the joint limits, of the arm
without payload, must satisfy |λ|·h ≤ 0.5. An explicit number whose step puts one of those
modes outside RK4's stability region is refused with the reason.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from imcic_ros.core.robot.urdf_arm import UrdfArm
from imcic_ros.errors import ParameterError, SimulationError
from imcic_ros.sim.plant import rk4_instability
from imcic_ros.sim.urdf.contact import WallPlane
from imcic_ros.sim.urdf.friction import JointFriction
from imcic_ros.sim.urdf.integration import PlantDynamics
from imcic_ros.sim.urdf.sensors import ArmSensors, SensorParams, SensorReading

__all__ = ["PlantState", "UrdfPlant", "auto_substeps", "check_substeps", "stiffest_eigenvalues"]

Vec = NDArray[np.float64]
#: |λ|·h of the stiffest mode that `substeps` = 0 aims for (the planar plant's).
AUTO_STEP_TARGET = 0.5
#: Configurations sampled for the stiffest mode.
_SAMPLES = 64


class PlantState(NamedTuple):
    """The true state at time t (s): joint positions q (n,) and velocities dq (n,), the torque
    command held over the last period tau (n,), the tool origin's position (3,) m and velocity
    (3,) m/s, and F_e (3,) N, the force of the tool on the wall; Cartesian values in the base
    frame."""

    t: float
    q: Vec
    dq: Vec
    tau: Vec
    tool_position: Vec
    tool_velocity: Vec
    contact_force: Vec


def _configurations(arm: UrdfArm) -> Vec:
    """A fixed sample (K, n) of configurations within the joint limits (clipped to ±π)."""
    lo = np.maximum(arm.limits.position_lower, -math.pi)
    hi = np.minimum(arm.limits.position_upper, math.pi)
    return np.random.default_rng(0).uniform(lo, hi, (_SAMPLES, arm.dof))


def stiffest_eigenvalues(arm: UrdfArm, wall: WallPlane | None, friction: JointFriction) -> NDArray[np.complex128]:
    """The eigenvalues λ (1/s, complex) of the dynamics linearised about rest in contact with the
    wall at `_configurations` of `arm` without payload, (K·2n,).

    d/dt [δq, δq̇] = [[0, I], [−M⁻¹K, −M⁻¹D]], K = Ke·j jᵀ (j = −nᵀ J_p, the normal row),
    D = diag(b) + Be·j jᵀ, plus diag(c/v_s) for `tanh` (its slope at q̇ = 0).
    """
    arm = arm.with_payload(0.0)
    n = arm.dof
    slope = np.array(friction.viscous)
    if friction.model == "tanh":
        slope = slope + np.array(friction.coulomb) / friction.smoothing_velocity
    normal = np.zeros(3) if wall is None else np.array(wall.normal)
    ke, be = (0.0, 0.0) if wall is None else (wall.stiffness, wall.damping)
    qs = _configurations(arm)
    systems = np.zeros((len(qs), 2 * n, 2 * n))
    for i, q in enumerate(qs):
        j = normal @ arm.jacobian(q)[:3]  # (n,)
        jj = np.outer(j, j)
        m_inv = np.linalg.inv(arm.mass_matrix(q))
        systems[i, :n, n:] = np.eye(n)
        systems[i, n:, :n] = -m_inv @ (ke * jj)
        systems[i, n:, n:] = -m_inv @ (np.diag(slope) + be * jj)
    return np.asarray(np.linalg.eigvals(systems), dtype=np.complex128).ravel()


def auto_substeps(arm: UrdfArm, wall: WallPlane | None, friction: JointFriction, period: float) -> int:
    """The RK4 steps per period for which |λ|·h ≤ AUTO_STEP_TARGET for every λ of
    `stiffest_eigenvalues` (at least 1)."""
    rate = float(np.max(np.abs(stiffest_eigenvalues(arm, wall, friction))))
    return max(1, math.ceil(rate * period / AUTO_STEP_TARGET - 1e-9))


def check_substeps(arm: UrdfArm, wall: WallPlane | None, friction: JointFriction, period: float,
                   substeps: int) -> None:
    """Raise ParameterError if `substeps` RK4 steps per period put a mode outside RK4's
    stability region."""
    unstable = rk4_instability(stiffest_eigenvalues(arm, wall, friction), period / substeps)
    if unstable:
        raise ParameterError(
            f"substeps = {substeps} is unstable: {unstable}. Use at least "
            f"{auto_substeps(arm, wall, friction, period)} substeps, or 0 to choose them from the parameters."
        )


def _vector(value: Sequence[float] | Vec, n: int, what: str) -> Vec:
    v = np.array(value, dtype=np.float64).reshape(-1)
    if v.shape != (n,) or not np.all(np.isfinite(v)):
        raise ParameterError(f"{what} must be {n} finite values (one per joint), got {value!r}")
    return v


class UrdfPlant:
    """A URDF arm, its joint friction, a payload and a wall plane, advanced one period per
    `step`, and its sensors.

    arm: the true arm (its payload included, or see `set_payload`); wall: a `WallPlane` or None
    (free space); friction: `JointFriction` (default the URDF's `<dynamics>`, `JointFriction.of`);
    sensors: `SensorParams` (default ideal); period: the control period L, s; substeps: RK4 steps
    per period, 0 = chosen from the stiffest time constant. The plant starts at rest at q0
    (default zeros).
    """

    def __init__(
        self,
        arm: UrdfArm,
        *,
        wall: WallPlane | None = None,
        friction: JointFriction | None = None,
        sensors: SensorParams | None = None,
        period: float = 0.001,
        substeps: int = 0,
        q0: Sequence[float] | Vec | None = None,
    ) -> None:
        if not (math.isfinite(period) and 0.0 < period <= 0.1):
            raise ParameterError(f"the control period must be in (0, 0.1] s, got {period}")
        if not 0 <= int(substeps) <= 100_000:
            raise ParameterError(f"substeps must be in [0, 100000] (0 = automatic), got {substeps}")
        friction = JointFriction.of(arm) if friction is None else friction
        if friction.dof != arm.dof:
            raise ParameterError(f"the friction has {friction.dof} joints, the arm {arm.dof}: give one value per joint")
        if substeps:
            check_substeps(arm, wall, friction, period, int(substeps))
        self.period = float(period)
        #: RK4 steps per period (a payload only slows the arm: kept when it changes).
        self.substeps = int(substeps) or auto_substeps(arm, wall, friction, period)
        self.wall, self.friction = wall, friction
        self._dynamics = PlantDynamics(arm, wall, friction)
        self._sensors = ArmSensors(sensors or SensorParams(), period, arm.joint_names)
        self._cache: PlantState | None = None
        self._reading: tuple[int, SensorReading] | None = None
        self.reset(np.zeros(arm.dof) if q0 is None else q0)

    @property
    def arm(self) -> UrdfArm:
        """The true arm, its payload included."""
        return self._dynamics.arm

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.arm.joint_names

    def set_payload(self, payload_mass: float) -> None:
        """Carry `payload_mass` kg at the tool from the next step on (the paper's unknown payload)."""
        self._dynamics = PlantDynamics(self.arm.with_payload(payload_mass), self.wall, self.friction)
        self._cache = None

    def set_wrench_bias(self, bias: Sequence[float]) -> None:
        """The F/T sensor's bias (six values, N and N·m, tool frame) from the next step's reading on."""
        self._sensors.set_wrench_bias(bias)

    def reset(self, q0: Sequence[float] | Vec, dq0: Sequence[float] | Vec | None = None) -> PlantState:
        """To (q0, dq0) (rad, rad/s; dq0 default zero) at t = 0 with no torque applied, the
        sensors emptied; returns the state."""
        n = self.arm.dof
        self._q = _vector(q0, n, "q0")
        self._dq = np.zeros(n) if dq0 is None else _vector(dq0, n, "dq0")
        self._tau = np.zeros(n)
        self.steps = 0
        self._periods, self._other = 0, 0.0  # steps of one period, and the time of the others, s
        self._sensors.reset()
        self._cache = None
        self._reading = None
        return self.state()

    def step(self, tau_command: Sequence[float] | Vec, dt: float | None = None) -> PlantState:
        """Advance dt s (default one period) with τ (n,) N·m held; returns the new state. A dt
        other than the period is cut into steps no longer than period / substeps. A step whose
        integration leaves the finite numbers raises SimulationError and keeps the state."""
        tau = _vector(tau_command, self.arm.dof, "the torque command")
        dt = self.period if dt is None else float(dt)
        if not (math.isfinite(dt) and dt > 0.0):
            raise ParameterError(f"a step needs a finite dt > 0 s, got {dt}")
        n = self.substeps if dt == self.period else max(1, math.ceil(dt * self.substeps / self.period - 1e-9))
        q, dq = self._dynamics.period(self._q, self._dq, tau, dt / n, n)
        if not (np.isfinite(q).all() and np.isfinite(dq).all()):
            raise SimulationError(
                f"the arm's integration over [{self.t:.4f}, {self.t + dt:.4f}] s diverged with τ = "
                f"{np.round(tau, 3).tolist()} N·m from q̇ = {np.round(self._dq, 3).tolist()} rad/s; the state stays at "
                f"{self.t:.4f} s. A torque this far beyond the joints' (the URDF's <limit effort>) outruns "
                f"{n} RK4 step(s): hold the controller's effort_limit to the arm's, or raise integrator.substeps"
            )
        self._q, self._dq = q, dq
        self._tau = tau
        if dt == self.period:
            self._periods += 1
        else:
            self._other += dt
        self.steps += 1
        self._cache = None
        return self.state()

    # ---- the truth -----------------------------------------------------------------------
    @property
    def t(self) -> float:
        """Sim time, s: k·L over the steps of one period (no accumulated rounding), plus the others."""
        return self._periods * self.period + self._other

    def state(self) -> PlantState:
        """The true state now."""
        if self._cache is None:
            p, v, f = self._dynamics.tool(self._q, self._dq)
            self._cache = PlantState(self.t, self._q.copy(), self._dq.copy(), self._tau.copy(), p, v, f)
        return self._cache

    @property
    def q(self) -> Vec:
        """Joint positions now (n,), a copy."""
        return self._q.copy()

    @property
    def dq(self) -> Vec:
        """Joint velocities now (n,), a copy."""
        return self._dq.copy()

    @property
    def tool_position(self) -> Vec:
        """The tool origin's true position (3,), m, base frame."""
        return self.state().tool_position

    @property
    def tool_velocity(self) -> Vec:
        """The tool origin's true velocity (3,), m/s, base frame."""
        return self.state().tool_velocity

    def contact_force(self) -> Vec:
        """F_e (3,), N, base frame: the force of the tool on the wall now."""
        return self.state().contact_force

    def contact_wrench(self) -> Vec:
        """The contact wrench (6,) [F_e, N; moment about the tool origin, N·m] in the tool frame;
        the plane touches the tool at its origin, so the moment is zero."""
        rotation = self.arm.forward_kinematics(self._q)[1]  # (3, 3) tool in base
        return np.concatenate([rotation.T @ self.contact_force(), np.zeros(3)])

    def kinetic_energy(self) -> float:
        """½ q̇ᵀ M(q) q̇, J."""
        return 0.5 * float(self._dq @ self.arm.mass_matrix(self._q) @ self._dq)

    # ---- the sensors ---------------------------------------------------------------------
    def read(self) -> SensorReading:
        """What the sensors give now: joint positions, velocities and efforts with the URDF's
        names in chain order, the wrench in the tool frame. Sensed once per step, however often
        it is asked for (noise is drawn once); to sample every period, read every period."""
        if self._reading is None or self._reading[0] != self.steps:
            s = self.state()
            self._reading = (self.steps, self._sensors.sense(s.t, s.q, s.dq, s.tau, self.contact_wrench()))
        return self._reading[1]
