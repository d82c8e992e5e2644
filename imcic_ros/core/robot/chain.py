"""The serial chain from a base frame to a tool frame of a URDF, as a pinocchio model.

The movable joints from the base to the tool are the chain; every other movable joint (a
gripper's fingers, a joint above the base) is locked at a position the caller gives, and
pinocchio.buildReducedModel folds it, with its links, into the bodies it hangs from.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from imcic_ros.core.robot.description import read_description
from imcic_ros.errors import ParameterError

__all__ = ["Chain", "build_chain"]

#: The URDF joint types a chain may hold: one coordinate each (continuous as an angle).
MOVABLE_TYPES = ("revolute", "continuous", "prismatic")


@dataclass(frozen=True)
class Chain:
    """A reduced pinocchio model whose joints are exactly the chain's, in chain order.

    model: the reduced model, never changed (copies carry payload and mass scale);
    joint_names: the chain's joints (URDF names), base to tool; child_links: the link each
    of them moves; tool_frame_id / base_frame_id: frame indices in `model`; base_rotation
    (3, 3) and base_position (3,) m: the base frame's pose in pinocchio's world (the URDF's
    root link), constant since nothing above the base moves; continuous: per joint, True for a
    continuous joint (an angle stored as cos, sin).
    """

    model: pin.Model
    joint_names: tuple[str, ...]
    child_links: tuple[str, ...]
    tool_frame_id: int
    base_frame_id: int
    base_rotation: NDArray[np.float64]
    base_position: NDArray[np.float64]
    continuous: tuple[bool, ...]


def _frame_id(model: pin.Model, name: str, what: str, source: str) -> int:
    """The index of frame `name`, a link's (BODY) before a joint's of the same name."""
    found = [i for i, f in enumerate(model.frames) if f.name == name and i > 0]
    if not found:
        links = sorted({f.name for f in model.frames if f.type == pin.FrameType.BODY})
        raise ParameterError(f"{what} {name!r} is not a frame of {source}; its links are {', '.join(links)}")
    bodies = [i for i in found if model.frames[i].type == pin.FrameType.BODY]
    return (bodies or found)[0]


def _configuration(model: pin.Model, positions: Mapping[str, float]) -> NDArray[np.float64]:
    """pinocchio's q (nq,) with the named joints at `positions` (rad or m), the others neutral."""
    q: NDArray[np.float64] = pin.neutral(model)
    for name, value in positions.items():
        joint = model.joints[model.getJointId(name)]
        if joint.nq == 2:  # continuous: (cos, sin)
            q[joint.idx_q : joint.idx_q + 2] = (math.cos(value), math.sin(value))
        else:
            q[joint.idx_q] = value
    return q


def _check_locked(model: pin.Model, locked: Mapping[str, float], movable: list[str], source: str) -> None:
    unknown = sorted(set(locked) - set(movable))
    if unknown:
        raise ParameterError(
            f"locked_joints names {', '.join(map(repr, unknown))}, not a movable joint of {source}; "
            f"its movable joints are {', '.join(movable)}"
        )
    for name, value in locked.items():
        joint = model.joints[model.getJointId(name)]
        if not math.isfinite(value):
            raise ParameterError(f"locked_joints[{name!r}] must be finite, got {value}")
        if joint.nq == 1:
            lo, hi = float(model.lowerPositionLimit[joint.idx_q]), float(model.upperPositionLimit[joint.idx_q])
            if not lo <= value <= hi:
                raise ParameterError(f"locked_joints[{name!r}] = {value} lies outside the joint's limits [{lo}, {hi}]")


def _check_inertia(chain: Chain, source: str) -> None:
    """Every body the chain moves has a mass, and M(q) is positive definite at mid-range."""
    model = chain.model
    for j, (joint, link) in enumerate(zip(chain.joint_names, chain.child_links), start=1):
        if not model.inertias[j].mass > 0.0:
            raise ParameterError(
                f"{source}: link {link!r}, moved by joint {joint!r}, has no inertia (no <inertial> or mass 0 on it "
                "and on the links fixed to it): give it its <inertial>"
            )
    q = pin.neutral(model)  # a continuous joint at angle 0, the others mid-range
    for j in range(1, model.njoints):
        k = model.joints[j].idx_q
        if model.joints[j].nq == 1:
            mid = 0.5 * (float(model.lowerPositionLimit[k]) + float(model.upperPositionLimit[k]))
            q[k] = mid if math.isfinite(mid) else 0.0
    mass_matrix = pin.crba(model, model.createData(), q)  # (n, n)
    for i, joint in enumerate(chain.joint_names):
        if not mass_matrix[i, i] > 1e-12 * max(1.0, float(np.abs(mass_matrix).max())):
            raise ParameterError(
                f"{source}: nothing below joint {joint!r} has inertia about its axis, so M(q) is singular: "
                "correct the <inertial> of the links it moves"
            )
    try:
        np.linalg.cholesky(mass_matrix)
    except np.linalg.LinAlgError as err:
        raise ParameterError(
            f"{source}: the mass matrix is not positive definite at q = {q}: check the <inertial>s"
        ) from err


def build_chain(
    urdf: str, source: str, base_frame: str, tool_frame: str, locked_joints: Mapping[str, float]
) -> Chain:
    """The chain of `urdf` from `base_frame` to `tool_frame` with `locked_joints` (name →
    position, rad or m) locked. Every error is a ParameterError that names the culprit."""
    description = read_description(urdf, source)
    for j in description.joints:
        if j.type in ("floating", "planar"):
            raise ParameterError(f"{source}: joint {j.name!r} is {j.type}; a serial arm's joints have one coordinate")
    try:
        full = pin.buildModelFromXML(urdf)
    except (ValueError, RuntimeError) as err:
        raise ParameterError(f"pinocchio cannot read {source}: {err}") from err
    base_id = _frame_id(full, base_frame, "base_frame", source)
    tool_id = _frame_id(full, tool_frame, "tool_frame", source)
    base_joint, tool_joint = full.frames[base_id].parentJoint, full.frames[tool_id].parentJoint
    supports = list(full.supports[tool_joint])
    if base_joint not in supports:
        raise ParameterError(
            f"tool_frame {tool_frame!r} is not below base_frame {base_frame!r} in {source}: no chain of joints "
            f"leads from {base_frame!r} down to {tool_frame!r}"
        )
    movable = list(full.names)[1:]
    locked = {k: float(v) for k, v in locked_joints.items()}
    _check_locked(full, locked, movable, source)
    chain_ids = [j for j in supports[supports.index(base_joint) + 1 :] if full.names[j] not in locked]
    chain_names = [full.names[j] for j in chain_ids]
    if not chain_names:
        raise ParameterError(f"no movable joint lies between base_frame {base_frame!r} and tool_frame {tool_frame!r}")
    loose = [name for name in movable if name not in locked and name not in chain_names]
    if loose:
        raise ParameterError(
            f"joints {', '.join(map(repr, loose))} of {source} move but are not on the chain from {base_frame!r} "
            f"to {tool_frame!r}: lock them with locked_joints={{name: position}}"
        )
    if locked:
        lock_ids = [full.getJointId(name) for name in locked]
        model = pin.buildReducedModel(full, lock_ids, _configuration(full, locked))
    else:
        model = pin.Model(full)
    base_id = _frame_id(model, base_frame, "base_frame", source)
    tool_id = _frame_id(model, tool_frame, "tool_frame", source)
    base = model.frames[base_id]
    if base.parentJoint != 0 or list(model.names)[1:] != chain_names:  # guaranteed by the checks above
        raise ParameterError(f"{source}: the reduced model's joints {list(model.names)[1:]} are not {chain_names}")
    chain = Chain(
        model=model,
        joint_names=tuple(chain_names),
        child_links=tuple(description.joint(name).child for name in chain_names),
        tool_frame_id=tool_id,
        base_frame_id=base_id,
        base_rotation=np.array(base.placement.rotation),
        base_position=np.array(base.placement.translation),
        continuous=tuple(model.joints[j].nq == 2 for j in range(1, model.njoints)),
    )
    _check_inertia(chain, source)
    return chain
