"""The equations of motion of a URDF arm against a wall plane, and their two integrators.

    M(q) q̈ + C(q, q̇) q̇ + g(q) = τ − τ_f(q̇) − J_pᵀ F_e

J_p (3, n) is the linear part of the tool's Jacobian, F_e the wall's `WallPlane.force` at the
tool's origin, τ_f the joint friction (`JointFriction`). The scheme is the planar simulator's
(imcic_ros/sim/plant.py and imcic_ros/sim/dynamics.py), joint by joint:

- `tanh`: classical RK4 on q̈ = ABA(q, q̇, τ − c·tanh(q̇/v_s) − b·q̇ − J_pᵀ F_e).
- `stick_slip`: RK4 within a mode (each joint stuck, sliding forwards or backwards, or free
  when c = 0); the instant where a sliding joint's velocity reaches zero, a stuck joint's
  holding torque exceeds c or the tool crosses the plane is located by bisection, the modes
  chosen anew there, and the rest of the step integrated. The modes of the joints at rest are
  the solution of the set-valued law (a box complementarity problem, unique for a positive
  definite M): found by an active-set search, checked, with the planar plant's enumeration
  as the fallback (`joint_modes.rest_modes`).

A mode with every joint sliding or free is integrated by pinocchio's ABA; one with a stuck
joint solves the free joints' block of M(q) (CRBA), the stuck ones' q̈ being zero. pinocchio
gives the terms (FK, J_p, M, h, ABA), each once per configuration met (`_Terms`); the algebra
around them is compiled with numba (`joint_modes.py`, `joint_vectors.py`): on 6- and 7-vectors
a numpy call costs more than its arithmetic.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from imcic_ros.core.robot.urdf_arm import UrdfArm
from imcic_ros.sim.urdf.contact import WallPlane
from imcic_ros.sim.urdf.friction import JointFriction
from imcic_ros.sim.urdf.joint_modes import (
    BWD,
    FREE,
    FWD,
    STUCK,
    initial_modes,
    rest_modes,
    sliding_stopped,
    slipping,
    stuck_mode_dynamics,
)
from imcic_ros.sim.urdf.joint_vectors import applied_torque, combine, residual, stage

__all__ = ["BWD", "FREE", "FWD", "STUCK", "PlantDynamics"]

Vec = NDArray[np.float64]
Modes = NDArray[np.int64]

_MAX_EVENTS = 16  # per RK4 step; beyond that the step is taken as it is
_BISECTIONS = 30  # locates an event to 2⁻³⁰ of a step
_KEPT = 64  # configurations whose terms are kept (`_Terms`): a period meets a few, a bisection ~120


class _Mode(NamedTuple):
    """Joint modes s (n,) and what the right-hand side needs of them, computed once per mode."""

    s: Modes
    key: bytes  # s.tobytes()
    stuck: NDArray[np.int64]  # the stuck joints' indices
    move: NDArray[np.int64]  # the others'
    sliding: NDArray[np.bool_]
    coulomb: Vec  # ±c of the sliding joints, 0 elsewhere, N·m
    any_stuck: bool
    any_move: bool
    any_sliding: bool


class _Terms:
    """What the right-hand side needs of pinocchio at one configuration q, each computed once:
    the tool's position and depth, J_p, M, and h at one q̇. The integrator meets each state
    several times (the mode search and RK4's first stage, the bisections' common start, the
    end of a period and the next one's start), always with the same values: kept, the
    results are those of computing anew, bit for bit."""

    __slots__ = ("depth", "h", "h_key", "jacobian", "mass", "position")

    def __init__(self, position: Vec, depth: float) -> None:
        self.position, self.depth = position, depth
        self.jacobian: Vec | None = None
        self.mass: Vec | None = None
        self.h: Vec | None = None
        self.h_key = b""


class PlantDynamics:
    """The right-hand side of one arm, wall and friction, and the RK4 steps over a period."""

    def __init__(self, arm: UrdfArm, wall: WallPlane | None, friction: JointFriction) -> None:
        self.arm, self.wall, self.friction = arm, wall, friction
        self._c = np.array(friction.coulomb)
        self._b = np.array(friction.viscous)
        self._inv_vs = 1.0 / friction.smoothing_velocity
        self._sticky = self._c > 0.0
        self._any_sticky = bool(self._sticky.any())
        self._all_free = np.full(arm.dof, FREE, dtype=np.int64)
        self._modes: dict[bytes, _Mode] = {}
        self.stick_slip = friction.model == "stick_slip"
        self._terms: dict[bytes, _Terms] = {}
        self._no_jacobian, self._no_force = np.zeros((3, arm.dof)), np.zeros(3)  # off the wall
        # RK4's first stage as the mode search left it: (mode key, q, q̇, τ, q̈), the arrays
        # held, compared by identity (`_first_stage`); emptied at each period's start.
        self._k1: tuple[bytes, Vec, Vec, Vec, Vec] | None = None

    # ---- pinocchio's terms, each once per configuration ------------------------------------
    def _at(self, q: Vec) -> _Terms:
        key = q.tobytes()
        terms = self._terms.get(key)
        if terms is None:
            if len(self._terms) >= _KEPT:
                self._terms.clear()
            p = self.arm.tool_position(q)
            terms = _Terms(p, self.wall.depth(p) if self.wall is not None else -np.inf)
            self._terms[key] = terms
        return terms

    def _jacobian(self, q: Vec, terms: _Terms) -> Vec:
        """J_p (3, n) at q."""
        if terms.jacobian is None:
            terms.jacobian = self.arm.jacobian(q)[:3]
        return terms.jacobian

    def _mass(self, q: Vec, terms: _Terms) -> Vec:
        """M (n, n) at q."""
        if terms.mass is None:
            terms.mass = self.arm.mass_matrix(q)
        return terms.mass

    def _nonlinear(self, q: Vec, w: Vec, terms: _Terms) -> Vec:
        """h (n,) at (q, q̇)."""
        key = w.tobytes()
        if terms.h is None or terms.h_key != key:
            terms.h, terms.h_key = self.arm.nonlinear_torque(q, w), key
        return terms.h

    # ---- the forces ----------------------------------------------------------------------
    def tool(self, q: Vec, w: Vec) -> tuple[Vec, Vec, Vec]:
        """(p (3,) m, v (3,) m/s, F_e (3,) N) of the tool at the state (q, q̇)."""
        terms = self._at(q)
        p = terms.position.copy()
        v = self._jacobian(q, terms) @ w
        f = self.wall.force(p, v) if self.wall is not None else np.zeros(3)
        return p, v, f

    def beyond(self, q: Vec) -> bool:
        """Is the tool's origin beyond the wall's surface?"""
        return self.wall is not None and self._at(q).depth > 0.0

    def applied(self, q: Vec, w: Vec, tau: Vec) -> Vec:
        """u = τ − b·q̇ − J_pᵀ F_e (n,): every generalised force but h and the Coulomb torque."""
        wall = self.wall
        if wall is not None:
            terms = self._at(q)
            if terms.depth > 0.0:
                j = self._jacobian(q, terms)  # (3, n)
                return applied_torque(tau, self._b, w, j, wall.force_at_depth(terms.depth, j @ w))
        return applied_torque(tau, self._b, w, self._no_jacobian, self._no_force)

    # ---- smoothed friction ---------------------------------------------------------------
    def acceleration_tanh(self, q: Vec, w: Vec, tau: Vec) -> Vec:
        """q̈ with the Coulomb torque c·tanh(q̇/v_s)."""
        u = self.applied(q, w, tau) - self._c * np.tanh(w * self._inv_vs)
        return np.asarray(self.arm.forward_dynamics(q, w, u))

    # ---- stick–slip ----------------------------------------------------------------------
    def _mode(self, s: Modes) -> _Mode:
        """The `_Mode` of s, kept: a run meets few combinations."""
        key = s.tobytes()
        mode = self._modes.get(key)
        if mode is None:
            s = s.copy()
            sliding = (s == FWD) | (s == BWD)
            stuck = s == STUCK
            stuck_i, move_i = np.flatnonzero(stuck), np.flatnonzero(~stuck)
            mode = _Mode(s, key, stuck_i, move_i, sliding, np.where(sliding, self._c * s, 0.0), bool(stuck.any()),
                         not stuck.all(), bool(sliding.any()))
            if len(self._modes) < 4096:
                self._modes[key] = mode
        return mode

    def _residual(self, q: Vec, w: Vec, tau: Vec) -> Vec:
        """r = τ − b·q̇ − J_pᵀ F_e − h(q, q̇) (n,): every generalised force but the Coulomb torque."""
        terms = self._at(q)
        h = self._nonlinear(q, w, terms)
        if self.wall is not None and terms.depth > 0.0:
            j = self._jacobian(q, terms)  # (3, n)
            return residual(tau, self._b, w, j, self.wall.force_at_depth(terms.depth, j @ w), h)
        return residual(tau, self._b, w, self._no_jacobian, self._no_force, h)

    def _mode_dynamics(self, mode: _Mode, q: Vec, w: Vec, tau: Vec) -> tuple[Vec, Vec]:
        """(q̈, holding torque) in a mode: a stuck joint has q̈ = 0 and needs the holding
        friction torque (N·m, 0 for the others); a sliding one feels ±c; a free one none."""
        f, stuck, move = mode.coulomb, mode.stuck, mode.move
        n = len(f)
        if not mode.any_stuck:
            return self._mode_acceleration(mode, q, w, tau), np.zeros(n)
        r = self._residual(q, w, tau)
        if mode.any_move:
            return stuck_mode_dynamics(self._mass(q, self._at(q)), r, f, move, stuck)
        acc, hold = np.zeros(n), np.zeros(n)
        hold[stuck] = r[stuck]
        return acc, hold

    def _mode_acceleration(self, mode: _Mode, q: Vec, w: Vec, tau: Vec) -> Vec:
        """q̈ in a mode: pinocchio's ABA without a stuck joint, else `stuck_mode_dynamics`."""
        if not mode.any_move:
            return np.zeros(len(mode.s))
        if not mode.any_stuck:
            u = self.applied(q, w, tau)
            return self.arm.forward_dynamics(q, w, u - mode.coulomb if mode.any_sliding else u)
        return self._mode_dynamics(mode, q, w, tau)[0]

    def select_mode(self, q: Vec, w: Vec, tau: Vec) -> Modes:
        """The joint modes at this state: sliding joints keep their direction; for the joints at
        rest the consistent combination of stuck / sliding forwards / backwards
        (`joint_modes.rest_modes`)."""
        if not self._any_sticky:
            return self._all_free
        s, rest, any_rest = initial_modes(w, self._sticky)
        if not any_rest:
            return s
        r = self._residual(q, w, tau)
        modes, acc, found = rest_modes(self._mass(q, self._at(q)), r, self._c, s, rest)
        if found:
            mode = self._mode(modes)
            if mode.any_stuck:  # q̈ as `_mode_dynamics` gives it: RK4's first stage in this mode
                self._k1 = (mode.key, q, w, tau, acc)
        return modes

    def _rk4_mode(self, s: _Mode, q: Vec, w: Vec, tau: Vec, h: float) -> tuple[Vec, Vec]:
        """One RK4 step of size h (s) in fixed joint modes (a stuck joint does not move)."""
        acc = self._mode_acceleration
        hh = 0.5 * h
        k1 = self._first_stage(s, q, w, tau)
        q2, v2 = stage(q, w, w, k1, hh)
        k2 = acc(s, q2, v2, tau)
        q3, v3 = stage(q, w, v2, k2, hh)
        k3 = acc(s, q3, v3, tau)
        q4, v4 = stage(q, w, v3, k3, h)
        k4 = acc(s, q4, v4, tau)
        return combine(q, w, v2, v3, v4, k1, k2, k3, k4, h)

    def _first_stage(self, mode: _Mode, q: Vec, w: Vec, tau: Vec) -> Vec:
        """q̈ at the start of an RK4 step: the mode search's, or that of the last step from the
        same state (a bisection's every trial starts there), or computed."""
        kept = self._k1
        if kept is not None and kept[0] == mode.key and kept[1] is q and kept[2] is w and kept[3] is tau:
            return kept[4]
        acc = self._mode_acceleration(mode, q, w, tau)
        self._k1 = (mode.key, q, w, tau, acc)
        return acc

    def _mode_ends(self, mode: _Mode, inside: bool, q: Vec, w: Vec, tau: Vec) -> bool:
        """Has the mode ended by this state? A sliding joint reached or passed zero velocity, a
        stuck joint needs more than c to stay stuck, or the tool crossed the plane (`inside`:
        it was beyond it when the mode began; the kink of the wall force is located too, or it
        would cost RK4 its order at every contact)."""
        if self.beyond(q) != inside:
            return True
        if mode.any_sliding and sliding_stopped(mode.s, w):
            return True
        if not mode.any_stuck:
            return False
        return slipping(mode.s, self._mode_dynamics(mode, q, w, tau)[1], self._c)

    # ---- one period ----------------------------------------------------------------------
    def period(self, q: Vec, w: Vec, tau: Vec, h: float, steps: int) -> tuple[Vec, Vec]:
        """`steps` RK4 steps of size h (s) from (q, q̇) with τ (n,) held; returns (q, q̇)."""
        if not self.stick_slip:
            return self._rk4_tanh(q, w, tau, h, steps)
        self._k1 = None
        for _ in range(steps):
            left = h
            for event in range(_MAX_EVENTS + 1):
                s = self._mode(self.select_mode(q, w, tau))
                inside = self.beyond(q)
                e_q, e_w = self._rk4_mode(s, q, w, tau, left)
                if event == _MAX_EVENTS or not self._mode_ends(s, inside, e_q, e_w, tau):
                    q, w = e_q, e_w
                    break
                lo, hi = 0.0, 1.0
                for _b in range(_BISECTIONS):
                    mid = 0.5 * (lo + hi)
                    f_q, f_w = self._rk4_mode(s, q, w, tau, mid * left)
                    if self._mode_ends(s, inside, f_q, f_w, tau):
                        hi = mid
                    else:
                        lo = mid
                q, w = self._rk4_mode(s, q, w, tau, hi * left)
                if s.any_sliding:
                    w = np.where(s.sliding & (s.s * w <= 0.0), 0.0, w)
                left -= hi * left
                if left <= 0.0:
                    break
        return q, w

    def _rk4_tanh(self, q: Vec, w: Vec, tau: Vec, h: float, steps: int) -> tuple[Vec, Vec]:
        acc = self.acceleration_tanh
        hh = 0.5 * h
        for _ in range(steps):
            k1 = acc(q, w, tau)
            q2, v2 = stage(q, w, w, k1, hh)
            k2 = acc(q2, v2, tau)
            q3, v3 = stage(q, w, v2, k2, hh)
            k3 = acc(q3, v3, tau)
            q4, v4 = stage(q, w, v3, k3, h)
            k4 = acc(q4, v4, tau)
            q, w = combine(q, w, v2, v3, v4, k1, k2, k3, k4, h)
        return q, w

