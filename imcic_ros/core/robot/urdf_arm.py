"""A serial arm's kinematics and rigid-body dynamics from its URDF, through pinocchio.

`UrdfArm` is the chain of movable joints from `base_frame` down to `tool_frame` (the
controlled point and the F/T sensor's frame), with the URDF's joint names, in chain order.
Every other movable joint is locked (`locked_joints`, e.g. a gripper's fingers). The arm's
equation of motion is the paper's eq. (3) for n joints:

    M(q) q̈ + C(q, q̇) q̇ + g(q) = τ − Jᵀ F_e

Frames and units: q in rad (revolute, continuous) or m (prismatic), q̇ per second, τ in N·m or
N. Every Cartesian quantity is in the base frame's orientation with its origin at the base
frame's: the tool's position (m) and rotation, its 6 × n Jacobian (pinocchio's
LOCAL_WORLD_ALIGNED seen from the base: rows 0:3 the tool origin's linear velocity, rows 3:6
the angular velocity) and its classical acceleration J̇q̇ (m/s², rad/s²). Gravity is a vector
in the base frame, m/s².

M, h, g, the inverse and forward dynamics are rigid-body terms only; the URDF's `<dynamics
damping friction>` are read, with the joint limits, into `limits` for a friction model and a
safety check to use.

One pinocchio Data serves every call of an instance (no allocation but the results): an
instance is not for two threads at once.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import NamedTuple

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from imcic_ros.core.robot.chain import Chain, build_chain
from imcic_ros.errors import ParameterError

__all__ = ["JointLimits", "ToolState", "UrdfArm"]

Vec = NDArray[np.float64]
Mat = NDArray[np.float64]
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class ToolState(NamedTuple):
    """The tool in one pass (`UrdfArm.tool_state`): position (3,) m, rotation (3, 3), twist
    J q̇ (6,) [m/s, rad/s], Jacobian (6, n) and J̇q̇ (6,), all in the base frame."""

    position: Vec
    rotation: Mat
    velocity: Vec
    jacobian: Mat
    jacobian_dot_qdot: Vec


@dataclass(frozen=True)
class JointLimits:
    """A URDF's per-joint data, each (n,) in chain order, read-only: position_lower and
    position_upper (rad or m; ∓inf for a continuous joint), velocity (rad/s or m/s) and effort
    (N·m or N) from <limit>; damping (viscous, N·m·s/rad or N·s/m) and friction (Coulomb, N·m
    or N) from <dynamics>."""

    position_lower: Vec
    position_upper: Vec
    velocity: Vec
    effort: Vec
    damping: Vec
    friction: Vec


def _read_only(values: Vec) -> Vec:
    out = np.array(values, dtype=np.float64)
    out.flags.writeable = False
    return out


def _finite_vector(value: Sequence[float], length: int, name: str, unit: str) -> Vec:
    v = np.array(value, dtype=np.float64).reshape(-1)
    if v.shape != (length,) or not np.all(np.isfinite(v)):
        raise ParameterError(f"{name} must be {length} finite values in {unit}, got {list(value)}")
    return v


def _urdf_text(urdf: str | os.PathLike[str]) -> tuple[str, str]:
    """(URDF text, what to call it in an error) of URDF text or a file's path."""
    if isinstance(urdf, str) and urdf.lstrip().startswith("<"):
        return urdf, "the URDF text"
    try:
        with open(urdf, encoding="utf-8") as f:
            return f.read(), os.fspath(urdf)
    except (OSError, UnicodeDecodeError) as err:
        raise ParameterError(f"cannot read the URDF file {os.fspath(urdf)!r}: {err}") from err


class UrdfArm:
    """A serial arm from its URDF: `urdf` is the URDF text (it begins with "<") or the path of
    a URDF file.

    base_frame, tool_frame: frame names (a link's, or a joint's); locked_joints: joint name →
    position (rad or m) of every movable joint off the chain; gravity: (3,) m/s² in the base
    frame, default pinocchio's −9.81 along z (the planar paper arm: 0, or −g along y);
    payload_mass (kg) and mass_scale as `with_payload` and `with_mass_scale`. Raises
    ParameterError, naming the culprit, for a URDF that cannot be read, a missing frame, a tool
    not below the base, a closed chain, a movable link without inertia or with one that is not
    physical, an unknown or out-of-range locked joint and a movable joint left unlocked off the
    chain.

    The attributes `base_frame`, `tool_frame`, `locked_joints`, `gravity`, `payload_mass` and
    `mass_scale` hold what the arm was built with; they are not to be changed (`with_payload`
    and `with_mass_scale` make another arm).
    """

    base_frame: str
    tool_frame: str
    payload_mass: float
    mass_scale: float

    def __init__(
        self,
        urdf: str | os.PathLike[str],
        *,
        base_frame: str,
        tool_frame: str,
        locked_joints: Mapping[str, float] | None = None,
        gravity: Sequence[float] = (0.0, 0.0, -9.81),
        payload_mass: float = 0.0,
        mass_scale: float = 1.0,
    ) -> None:
        text, source = _urdf_text(urdf)
        locked = dict(locked_joints or {})
        chain = build_chain(text, source, base_frame, tool_frame, locked)
        self._set(chain, base_frame, tool_frame, locked, _finite_vector(gravity, 3, "gravity", "m/s²"),
                  payload_mass, mass_scale)

    def _set(self, chain: Chain, base_frame: str, tool_frame: str, locked: dict[str, float], gravity: Vec,
             payload_mass: float, mass_scale: float) -> None:
        mp, s = float(payload_mass), float(mass_scale)
        if not (math.isfinite(mp) and mp >= 0.0):
            raise ParameterError(f"payload_mass must be finite and >= 0 kg, got {payload_mass}")
        if not (math.isfinite(s) and s > 0.0):
            raise ParameterError(f"mass_scale must be finite and > 0, got {mass_scale}")
        self._chain, self.base_frame, self.tool_frame = chain, base_frame, tool_frame
        self.locked_joints: Mapping[str, float] = MappingProxyType(dict(locked))
        self.gravity: tuple[float, float, float] = (float(gravity[0]), float(gravity[1]), float(gravity[2]))
        self.payload_mass, self.mass_scale = mp, s
        model = pin.Model(chain.model)
        for j in range(1, model.njoints):
            i = chain.model.inertias[j]
            model.inertias[j] = pin.Inertia(s * i.mass, i.lever, s * i.inertia)
        tool = model.frames[chain.tool_frame_id]
        if mp > 0.0:
            model.inertias[tool.parentJoint] += pin.Inertia(mp, tool.placement.translation, np.zeros((3, 3)))
        rb = chain.base_rotation  # (3, 3): base frame in pinocchio's world
        model.gravity = pin.Motion(rb @ gravity, np.zeros(3))
        self._model, self._data = model, model.createData()
        self._fid = chain.tool_frame_id
        self._n = model.nv
        self._zero = np.zeros(self._n)
        # The base is the world (the URDF's root link) for most arms: no rotation per call then.
        self._base_is_world = bool(np.array_equal(rb, np.eye(3)) and not np.any(chain.base_position))
        self._rbt = np.ascontiguousarray(rb.T)  # (3, 3): world → base
        # A continuous joint's angle is (cos, sin) in pinocchio's q.
        idx_q = np.array([model.joints[j].idx_q for j in range(1, model.njoints)])
        cont = np.array(chain.continuous, dtype=bool)
        self._q_plain = (np.flatnonzero(~cont), idx_q[~cont])
        self._q_cont = (np.flatnonzero(cont), idx_q[cont]) if cont.any() else None
        self._q_buffer = pin.neutral(model)
        lo, hi = np.full(self._n, -np.inf), np.full(self._n, np.inf)
        lo[self._q_plain[0]] = model.lowerPositionLimit[self._q_plain[1]]
        hi[self._q_plain[0]] = model.upperPositionLimit[self._q_plain[1]]
        arrays = (lo, hi, model.velocityLimit, model.effortLimit, model.damping, model.friction)
        self._limits = JointLimits(*(_read_only(a) for a in arrays))

    def _derived(self, payload_mass: float, mass_scale: float) -> UrdfArm:
        arm = object.__new__(UrdfArm)
        arm._set(self._chain, self.base_frame, self.tool_frame, dict(self.locked_joints), np.array(self.gravity),
                 payload_mass, mass_scale)
        return arm

    def with_payload(self, payload_mass: float) -> UrdfArm:
        """The same arm carrying `payload_mass` kg as a point mass at the tool frame's origin
        (added to the body the tool frame is fixed to; replaces any payload of this one)."""
        return self._derived(payload_mass, self.mass_scale)

    def with_mass_scale(self, mass_scale: float) -> UrdfArm:
        """The same arm with every link's mass and inertia times `mass_scale` (a model error;
        the payload is not scaled)."""
        return self._derived(self.payload_mass, mass_scale)

    # ---- what the arm is ----------------------------------------------------------------
    @property
    def joint_names(self) -> tuple[str, ...]:
        """The chain's joints, base to tool, with the URDF's names."""
        return self._chain.joint_names

    @property
    def dof(self) -> int:
        """n, the number of joints of the chain."""
        return self._n

    @property
    def limits(self) -> JointLimits:
        """The URDF's joint limits and friction, per chain joint."""
        return self._limits

    def joint_indices(self, names: Sequence[str]) -> tuple[int, ...]:
        """The index in `names` (e.g. a JointState's) of each chain joint, in chain order.
        Raises ParameterError naming every chain joint that `names` lacks."""
        where = {name: i for i, name in enumerate(names)}
        missing = [name for name in self.joint_names if name not in where]
        if missing:
            raise ParameterError(
                f"the joint names {list(names)} lack {', '.join(map(repr, missing))} of the arm's joints "
                f"{list(self.joint_names)}"
            )
        return tuple(where[name] for name in self.joint_names)

    def __repr__(self) -> str:
        return (f"UrdfArm(joints={list(self.joint_names)}, base_frame={self.base_frame!r}, "
                f"tool_frame={self.tool_frame!r}, payload_mass={self.payload_mass}, mass_scale={self.mass_scale})")

    # ---- per step -----------------------------------------------------------------------
    def _q(self, q: Vec) -> Vec:
        """pinocchio's configuration (nq,) of the joint positions q (n,)."""
        if self._q_cont is None:
            return np.asarray(q, dtype=np.float64)
        q = np.asarray(q, dtype=np.float64)
        buf = self._q_buffer
        buf[self._q_plain[1]] = q[self._q_plain[0]]
        k, iq = self._q_cont
        buf[iq] = np.cos(q[k])
        buf[iq + 1] = np.sin(q[k])
        return buf

    def _to_base(self, v: Vec) -> Vec:
        """A (6,) or (6, n) world-oriented quantity in the base frame's orientation."""
        if self._base_is_world:
            return v
        out = np.empty_like(v)
        out[:3] = self._rbt @ v[:3]
        out[3:] = self._rbt @ v[3:]
        return out

    def _pose(self) -> tuple[Vec, Mat]:
        placement = pin.updateFramePlacement(self._model, self._data, self._fid)
        p, r = placement.translation, placement.rotation
        if self._base_is_world:
            return p, r
        return self._rbt @ (p - self._chain.base_position), self._rbt @ r

    def forward_kinematics(self, q: Vec) -> tuple[Vec, Mat]:
        """The tool's position (3,) m and rotation (3, 3) in the base frame."""
        pin.forwardKinematics(self._model, self._data, self._q(q))
        return self._pose()

    def tool_position(self, q: Vec) -> Vec:
        """The tool's position (3,) m in the base frame: `forward_kinematics` without the rotation."""
        pin.forwardKinematics(self._model, self._data, self._q(q))
        p = pin.updateFramePlacement(self._model, self._data, self._fid).translation
        return p if self._base_is_world else self._rbt @ (p - self._chain.base_position)

    def joint_origins(self, q: Vec) -> Mat:
        """The arm's polyline at q, (n + 2, 3) m in the base frame: the base frame's origin, the
        origin of each chain joint (base to tool) and the tool frame's origin; what a drawing of
        the links joins."""
        pin.forwardKinematics(self._model, self._data, self._q(q))
        tool, _ = self._pose()
        points = np.empty((self._n + 2, 3))
        points[0] = 0.0
        for j in range(1, self._n + 1):
            p = self._data.oMi[j].translation
            points[j] = p if self._base_is_world else self._rbt @ (p - self._chain.base_position)
        points[-1] = tool
        return points

    def jacobian(self, q: Vec) -> Mat:
        """J(q), (6, n): [linear; angular] velocity of the tool frame = J q̇, base orientation."""
        return self._to_base(pin.computeFrameJacobian(self._model, self._data, self._q(q), self._fid, _LWA))

    def jacobian_dot_qdot(self, q: Vec, dq: Vec) -> Vec:
        """J̇(q, q̇) q̇, (6,): the tool origin's classical acceleration at q̈ = 0 (spatial
        acceleration plus ω × v), m/s² and rad/s², base orientation."""
        pin.forwardKinematics(self._model, self._data, self._q(q), dq, self._zero)
        return self._to_base(pin.getFrameClassicalAcceleration(self._model, self._data, self._fid, _LWA).vector)

    def tool_state(self, q: Vec, dq: Vec) -> ToolState:
        """Pose, twist, J and J̇q̇ of the tool from one kinematics pass: what a law needs per step."""
        model, data, fid = self._model, self._data, self._fid
        pin.forwardKinematics(model, data, self._q(q), dq, self._zero)
        pin.computeJointJacobians(model, data)
        position, rotation = self._pose()
        return ToolState(
            position,
            rotation,
            self._to_base(pin.getFrameVelocity(model, data, fid, _LWA).vector),
            self._to_base(pin.getFrameJacobian(model, data, fid, _LWA)),
            self._to_base(pin.getFrameClassicalAcceleration(model, data, fid, _LWA).vector),
        )

    def mass_matrix(self, q: Vec) -> Mat:
        """M(q), (n, n), symmetric positive definite, kg·m² (kg for a prismatic joint)."""
        return pin.crba(self._model, self._data, self._q(q))

    def mass_matrix_inverse(self, q: Vec) -> Mat:
        """M(q)⁻¹, (n, n), symmetric, from ABA's recursion (no factorisation of M)."""
        return pin.computeMinverse(self._model, self._data, self._q(q))

    def nonlinear_torque(self, q: Vec, dq: Vec) -> Vec:
        """h(q, q̇) = C(q, q̇) q̇ + g(q), (n,): the paper's N_θ without friction."""
        return pin.nonLinearEffects(self._model, self._data, self._q(q), dq)

    def coriolis(self, q: Vec, dq: Vec) -> Vec:
        """C(q, q̇) q̇, (n,): centrifugal and Coriolis torques."""
        return self.nonlinear_torque(q, dq) - self.gravity_torque(q)

    def gravity_torque(self, q: Vec) -> Vec:
        """g(q), (n,)."""
        return pin.computeGeneralizedGravity(self._model, self._data, self._q(q))

    def inverse_dynamics(self, q: Vec, dq: Vec, qdd: Vec) -> Vec:
        """τ = M(q) q̈ + C(q, q̇) q̇ + g(q), (n,) (RNEA)."""
        return pin.rnea(self._model, self._data, self._q(q), dq, qdd)

    def forward_dynamics(self, q: Vec, dq: Vec, tau: Vec) -> Vec:
        """q̈ = M⁻¹ (τ − C q̇ − g), (n,) (ABA)."""
        return pin.aba(self._model, self._data, self._q(q), dq, tau)

    def operational_inertia(self, q: Vec, rows: slice | Sequence[int] = slice(0, 3)) -> Mat:
        """M_x = (J_r M⁻¹ J_rᵀ)⁻¹, (m, m), for the task of the Jacobian's `rows` (default the
        tool's position, rows 0:3, in kg; a planar task: rows 0:2). numpy's LinAlgError where
        the task is singular."""
        j_r = self.jacobian(q)[rows]  # (m, n)
        m_inv_jt = np.linalg.solve(self.mass_matrix(q), j_r.T)  # (n, m)
        return np.linalg.inv(j_r @ m_inv_jt)
