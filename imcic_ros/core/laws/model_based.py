"""What the model-based laws (DB-IC, PB-IC, IM-IC) share: the task acceleration u that each
law's kernel computes on m task axes, mapped to joint torques by eq. (5) through the
controller's model, which is the one thing that differs between arms:

- the planar arm's closed form (`LawConfig.model` an `ArmModel`, 2 task axes):
  `planar_model_based_torque`, the kernel the compiled runner compiles as well;
- a model object of any arm (`JointDynamics`, e.g. `UrdfArm` through pinocchio, `PlanarArm`):
  `operational_model_torque`, eq. (5) in n-D, τ = Jᵀ [Λ̂ (u − J̇q̇) + F_e] + ĥ (numpy; the
  compiled runner carries the planar path only).

The laws' own maths (the impedance acceleration (6), the impedance model (8), the inner loop
(10)) is written once, per task axis, in their `*_acceleration` kernels, and both paths call it.
"""

from __future__ import annotations

from abc import abstractmethod
from typing import Any, ClassVar, cast

import numpy as np

from imcic_ros.core.arm import solve2
from imcic_ros.core.laws.base import (
    G_COEF,
    ArmState,
    Axes,
    ControlLaw,
    JointDynamics,
    LawConfig,
    axes,
    planar_model_based_torque,
)
from imcic_ros.core.task_space.operational import DEFAULT_INERTIA_LIMIT, compensated_torque, operational_space

__all__ = ["ModelBasedLaw", "applied_acceleration", "operational_model_torque"]


def operational_model_torque(
    model: JointDynamics, state: ArmState, u: Any, inertia_limit: float = DEFAULT_INERTIA_LIMIT
) -> Axes:
    """Eq. (5) in any dimension through a model object: τ = Jᵀ [Λ̂ (u − J̇q̇) + F_e] + ĥ, (n,) N·m,
    for the task acceleration u (m,), m/s², with M̂(q) and ĥ(q, q̇) from `model` and J, J̇q̇, F_e
    the task's rows in `state` (`task_space.compensated_torque`; Λ̂ = (J M̂⁻¹ Jᵀ)⁻¹, capped at
    `inertia_limit` kg near a singularity). With n = m it is the planar form M̂ J⁻¹(u − J̇q̇) +
    N̂ + Jᵀ F_e; a redundant arm's null space is left to a posture torque added to it."""
    q, dq = np.asarray(state.q, dtype=np.float64), np.asarray(state.dq, dtype=np.float64)
    space = operational_space(model.mass_matrix(q), np.asarray(state.jac, dtype=np.float64), inertia_limit)
    tau = compensated_torque(
        space,
        np.asarray(u, dtype=np.float64),
        np.asarray(state.jdot_qdot, dtype=np.float64),
        np.asarray(model.nonlinear_torque(q, dq), dtype=np.float64),
        np.asarray(state.f_ext, dtype=np.float64),
    )
    return axes(tau)


def applied_acceleration(config: LawConfig, state: ArmState, tau: Axes) -> Axes:
    """The task acceleration u (m,), m/s², that eq. (5) maps to the torque `tau` at `state`:
    u = J M̂⁻¹(τ − N̂ − Jᵀ F_e) + J̇q̇ (exact where Λ̂ is not capped; a null-space posture
    torque in τ adds nothing, J M̂⁻¹ N = 0). The closed form solves M̂ in closed form (`solve2`)."""
    model = cast(JointDynamics, config.model)
    q, dq, jac, fe = np.asarray(state.q), np.asarray(state.dq), np.asarray(state.jac), np.asarray(state.f_ext)
    rhs = np.asarray(tau, dtype=float) - model.nonlinear_torque(q, dq) - jac.T @ fe
    solve = solve2 if config.closed_form else np.linalg.solve
    return axes(jac @ solve(model.mass_matrix(q), rhs) + np.asarray(state.jdot_qdot))


class ModelBasedLaw(ControlLaw):
    """A law whose torque is eq. (5) for a task acceleration u of its own: `acceleration` is
    the law's kernel (u into a buffer of m floats, the law's state rows advanced), `torque`
    maps u through the controller's model (module docstring)."""

    model_based: ClassVar[bool] = True

    def configure(self, config: LawConfig) -> None:
        super().configure(config)
        #: u of the current step, m/s², one float per task axis (the kernels write it).
        self.u = [0.0] * config.impedance.axes
        self._closed_form = config.closed_form

    @abstractmethod
    def acceleration(self, state: ArmState, ref: Any, u: list[float]) -> None:
        """u_k into `u`, m/s² per task axis: the law's kernel."""

    def torque(self, state: ArmState, u: list[float]) -> Axes:
        """τ_k of eq. (5) for u: the closed form's kernel on the planar arm, else n-D through the
        model object."""
        if self._closed_form:
            return planar_model_based_torque(self.gain_rows[G_COEF], state, u[0], u[1])
        return operational_model_torque(cast(JointDynamics, self.config.model), state, u)

    def update(self, state: ArmState, ref: Any) -> Axes:
        u = self.u
        self.acceleration(state, ref, u)
        return self.torque(state, u)
