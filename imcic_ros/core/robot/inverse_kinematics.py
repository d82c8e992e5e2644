"""Inverse kinematics of a serial arm: the joint positions that put its tool at a task point.

`solve_ik` finds q with x(q) = x_d for one task point, `solve_ik_path` for every point of a
path, each warm-started from the last so that the solutions stay on one branch. The task is a
`TaskSpace` (`planar`, `position`, `pose`) and its error is `TaskSpace.error`: the position
difference (m), and for `pose` the rotation vector e_R = log(R R_dᵀ) (rad, base frame).

Damped least squares (Levenberg–Marquardt) on the task's rows, per iteration:

    Δq = J_eᵀ (J_e J_eᵀ + λ² I)⁻¹ (−e) + N_e k (q_n − q),   λ² = λ₀² + ‖e‖²

J_e (m, n) is the error's Jacobian: the task's rows of the tool's Jacobian, the orientation
rows taken through J_l⁻¹(e_R), the inverse of SO(3)'s left Jacobian (ė_R = J_l⁻¹(e_R) ω).
λ grows with the error, which bounds a step far from the solution (‖Δq‖ ≤ ‖e‖/(2λ) ≤ 1/2
rad), and vanishes at it, so that the last iterations converge quadratically (after Sugihara,
"Solvability-unconcerned inverse kinematics by the Levenberg–Marquardt method", IEEE T-RO
27(5)); λ₀ keeps the step finite at a singular J_e. The second term pulls a redundant arm toward
the posture q_n by a fraction k of the way, inside the exact null space N_e of J_e (from its
SVD), so that it moves no task coordinate to first order; it is cut to no longer than the first
term, so that it fades with the error and leaves the convergence to the task. Along a path
the pulls add up: the arm settles where the null space leaves no pull toward q_n.

Joint limits: each iterate is clamped into [lower + margin, upper − margin] (continuous
joints have none), and a joint on a bound that the step pushes further out is taken out of
J_e for that step, so that the other joints make up for it. The errors in the task units
weigh a rotation by a length of 1 m, as `TaskSpace` does. The maths is numpy on the arm's
kinematics: the arm is any object with `forward_kinematics`, `jacobian`, `limits` and
`joint_names` (`UrdfArm`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import NamedTuple, Protocol

import numpy as np
from numpy.typing import NDArray

from imcic_ros.core.robot.urdf_arm import JointLimits
from imcic_ros.core.task_space import Pose, TaskSpace, rotation_log
from imcic_ros.errors import ParameterError, WorkspaceError

__all__ = [
    "DEFAULT_MAX_ITERATIONS",
    "DEFAULT_TOLERANCE",
    "IkSolution",
    "KinematicModel",
    "left_jacobian_inverse",
    "solve_ik",
    "solve_ik_path",
]

Vec = NDArray[np.float64]
Mat = NDArray[np.float64]

#: A task point is reached when ‖Δp‖ ≤ this (m) and, for `pose`, ‖e_R‖ ≤ this (rad).
DEFAULT_TOLERANCE = 1e-9
#: Iterations before a point counts as out of reach (from the last point of a path of 400 the
#: solver needs 0–3, from 0.3 rad away 5–25).
DEFAULT_MAX_ITERATIONS = 200
#: λ₀², m² (rad²): the damping left at the solution, where ‖e‖² vanishes.
_DAMPING = 1e-8
#: Singular values of J_e below this times the largest span no null-space direction.
_RANK_RTOL = 1e-9


class KinematicModel(Protocol):
    """What the solver needs of an arm (`UrdfArm`): base-frame kinematics and the limits."""

    @property
    def joint_names(self) -> tuple[str, ...]: ...
    @property
    def limits(self) -> JointLimits: ...
    def forward_kinematics(self, q: Vec) -> tuple[Vec, Mat]: ...  # (3,) m, (3, 3)
    def jacobian(self, q: Vec) -> Mat: ...  # (6, n)


class IkSolution(NamedTuple):
    """One solved point: q (n,) rad (m for a prismatic joint); error x(q) − x_d (m,) in the
    task's units; iterations taken; at_limit: the joints that end on a bound (after the margin),
    which the solver held there."""

    q: Vec
    error: Vec
    iterations: int
    at_limit: tuple[str, ...]


def left_jacobian_inverse(e: Vec) -> Mat:
    """J_l⁻¹(e), (3, 3), of the rotation vector e (3,) rad: ė = J_l⁻¹(e) ω for e = log(R R_dᵀ)
    while R turns at ω (base frame) and R_d stands still:

        J_l⁻¹(e) = I − ½ [e]× + (1 − (θ/2) cot(θ/2)) / θ² · [e]×²,   θ = ‖e‖ ∈ [0, π]

    with the coefficient's series 1/12 + θ²/720 below θ = 1e-4 rad; at θ = π it is 1/π²."""
    wx, wy, wz = (float(v) for v in e)
    t2 = wx * wx + wy * wy + wz * wz
    if t2 < 1e-8:
        c = 1.0 / 12.0 + t2 / 720.0
    else:
        half = 0.5 * math.sqrt(t2)
        c = (1.0 - half * math.cos(half) / math.sin(half)) / t2
    skew = np.array([[0.0, -wz, wy], [wz, 0.0, -wx], [-wy, wx, 0.0]])  # (3, 3)
    return np.eye(3) - 0.5 * skew + c * (skew @ skew)


def _vector(value: Sequence[float] | Vec, n: int, name: str, unit: str) -> Vec:
    v = np.array(value, dtype=np.float64).reshape(-1)
    if v.shape != (n,) or not np.all(np.isfinite(v)):
        got = np.ravel(value).tolist()
        raise ParameterError(f"{name} must be {n} finite values in {unit} (one per joint), got {got}")
    return v


def _bounds(arm: KinematicModel, margin: float) -> tuple[Vec, Vec]:
    """The limits of `arm` moved inwards by `margin` (rad or m); continuous joints stay unbounded."""
    if not (math.isfinite(margin) and margin >= 0.0):
        raise ParameterError(f"the joint-limit margin must be finite and >= 0 rad, got {margin}")
    lo = arm.limits.position_lower + margin  # (n,)
    hi = arm.limits.position_upper - margin  # (n,)
    narrow = np.flatnonzero(lo > hi)
    if narrow.size:
        k = int(narrow[0])
        raise ParameterError(
            f"a joint-limit margin of {margin:g} leaves {arm.joint_names[k]} no range "
            f"([{arm.limits.position_lower[k]:g}, {arm.limits.position_upper[k]:g}]): choose a smaller margin"
        )
    return lo, hi


def _numbers(values: Vec) -> str:
    """"a, b, c" to 4 decimals, without a "-0.0000"."""
    return ", ".join(f"{round(float(v), 4) + 0.0:.4f}" for v in values)


def _describe(task: TaskSpace, target: Pose) -> str:
    """The target point in words, for an error."""
    width = 2 if task.kind == "planar" else 3
    text = f"point ({_numbers(target.position[:width])}) m"
    if task.orientation:
        text += f" with the tool's rotation vector ({_numbers(rotation_log(target.rotation))}) rad"
    return text


def _residuals(task: TaskSpace, e: Vec) -> tuple[float, float]:
    """(position error m, orientation error rad) of a task error (m,)."""
    if task.orientation:
        return float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:]))
    return float(np.linalg.norm(e)), 0.0


def _step(jac_e: Mat, e: Vec, free: Vec, pull: Vec | None) -> Vec:
    """Δq (n,) of the damped least-squares step with the columns of the joints not `free` zeroed,
    plus `pull` (n,) projected into the null space of the free columns."""
    j = jac_e * free  # (m, n)
    m = j.shape[0]
    lam2 = _DAMPING + float(e @ e)
    dq = j.T @ np.linalg.solve(j @ j.T + lam2 * np.eye(m), -e)  # (n,)
    if pull is None:
        return dq
    _, s, vt = np.linalg.svd(j, full_matrices=True)  # vt (n, n)
    rank = int(np.count_nonzero(s > _RANK_RTOL * max(float(s[0]), 1e-300))) if s.size else 0
    v = vt[:rank]  # (r, n): the row space of the free columns
    p = pull * free
    p -= v.T @ (v @ p)
    # No longer than the task's step: the pull fades with the error and leaves the last
    # iterations' quadratic convergence to the task.
    size, room = float(np.linalg.norm(p)), float(np.linalg.norm(dq))
    return dq + (p if size <= room else p * (room / size))


def _iterate(
    arm: KinematicModel,
    task: TaskSpace,
    target: Pose,
    q0: Vec,
    lo: Vec,
    hi: Vec,
    posture: Vec | None,
    posture_gain: float,
    tolerance: float,
    max_iterations: int,
) -> tuple[Vec, Vec, int, bool, NDArray[np.bool_]]:
    """(q, error, iterations, converged, joints on a bound (n,)) of the iteration from q0."""
    m, orientation = task.dimension, task.orientation
    q = np.clip(q0, lo, hi)
    n = q.shape[0]
    for it in range(max_iterations + 1):
        position, rotation = arm.forward_kinematics(q)
        e = task.error(Pose(position, rotation), target)  # (m,)
        at_lo, at_hi = q <= lo, q >= hi
        dp, dr = _residuals(task, e)
        if dp <= tolerance and dr <= tolerance:
            return q, e, it, True, at_lo | at_hi
        if it == max_iterations:
            break
        jac_e = np.array(arm.jacobian(q)[:m])  # (m, n)
        if orientation:
            jac_e[3:] = left_jacobian_inverse(e[3:]) @ jac_e[3:]
        pull = None if posture is None else posture_gain * (posture - q)
        free = np.ones(n)
        for _ in range(n):
            dq = _step(jac_e, e, free, pull)
            out = ((at_lo & (dq < 0.0)) | (at_hi & (dq > 0.0))) & (free > 0.0)
            if not out.any():
                break
            free[out] = 0.0
        q = np.clip(q + dq * free, lo, hi)
    return q, e, max_iterations, False, at_lo | at_hi


def solve_ik(
    arm: KinematicModel,
    target: Pose,
    q0: Sequence[float] | Vec,
    *,
    task: TaskSpace | None = None,
    posture: Sequence[float] | Vec | None = None,
    posture_gain: float = 0.5,
    margin: float = 0.0,
    tolerance: float = DEFAULT_TOLERANCE,
    max_iterations: int = DEFAULT_MAX_ITERATIONS,
) -> IkSolution:
    """The joint positions q (n,) that put the tool of `arm` at `target` (a `Pose` in the base
    frame; `task` reads its position's first 2 or 3 coordinates and, for `pose`, its rotation),
    starting from q0 (n,) (clamped into the limits first).

    task: the task space, default `position`; posture: q_n (n,), rad, the posture a redundant
    arm is pulled toward in the task's null space (None: no pull), by `posture_gain` (0–1) of
    the way per iteration; margin: how far inside each URDF joint limit q must stay, rad (m);
    tolerance: m and rad; max_iterations: at most this many steps.

    Raises WorkspaceError naming the point when it is not reached within `tolerance`: with the
    joints (and their limits) that reaching it would need beyond their limits, when a solve
    without limits reaches it, else with the distance the solver ends at. ParameterError for a
    q0 or posture that is not one finite value per joint, a task the arm cannot hold, and a
    tolerance, gain, margin or iteration count out of range.
    """
    task = TaskSpace("position") if task is None else task
    n = len(arm.joint_names)
    task.check_arm(n)
    start = _vector(q0, n, "q0", "rad")
    pull_to = None if posture is None else _vector(posture, n, "posture", "rad")
    if not (math.isfinite(tolerance) and tolerance > 0.0):
        raise ParameterError(f"the tolerance must be finite and > 0 (m, rad), got {tolerance}")
    if not 0.0 <= posture_gain <= 1.0:
        raise ParameterError(f"posture_gain must lie in [0, 1], got {posture_gain}")
    if max_iterations < 1:
        raise ParameterError(f"max_iterations must be at least 1, got {max_iterations}")
    lo, hi = _bounds(arm, margin)
    q, e, iterations, converged, on_bound = _iterate(
        arm, task, target, start, lo, hi, pull_to, posture_gain, tolerance, max_iterations
    )
    names = arm.joint_names
    if converged:
        return IkSolution(q, e, iterations, tuple(names[k] for k in np.flatnonzero(on_bound)))
    where = _describe(task, target)
    dp, dr = _residuals(task, e)
    if on_bound.any():
        inf = np.full(n, np.inf)
        q_free, _, _, reached, _ = _iterate(
            arm, task, target, start, -inf, inf, pull_to, posture_gain, tolerance, max_iterations
        )
        outside = np.flatnonzero((q_free < lo) | (q_free > hi))
        if reached and outside.size:
            needs = "; ".join(
                f"{names[k]} = {q_free[k]:.4f}, outside [{lo[k]:.4f}, {hi[k]:.4f}]" for k in outside
            )
            inside = f" (the URDF's limits less a margin of {margin:g})" if margin > 0.0 else " (the URDF's limits)"
            raise WorkspaceError(
                f"{where} is reachable only outside the joint limits: it needs {needs}{inside}; move the "
                "point, start from a q0 on another branch or lower the margin"
            )
    orient = f" and {dr:.3g} rad" if task.orientation else ""
    raise WorkspaceError(
        f"{where} is out of reach: after {iterations} iterations the tool is still {dp:.3g} m{orient} from it "
        f"(tolerance {tolerance:g}); move the point into the arm's workspace or start from a closer q0"
    )


def solve_ik_path(
    arm: KinematicModel,
    targets: Iterable[Pose],
    q0: Sequence[float] | Vec,
    *,
    task: TaskSpace | None = None,
    posture: Sequence[float] | Vec | None = None,
    posture_gain: float = 0.5,
    margin: float = 0.0,
    tolerance: float = DEFAULT_TOLERANCE,
    max_iterations: int = DEFAULT_MAX_ITERATIONS,
) -> Mat:
    """q (k, n) at each of the k `targets` in order, each solve warm-started from the last
    solution (the first from q0), so that the joints follow one branch along a path whose
    points lie close together. The keywords are `solve_ik`'s. Raises its errors, prefixed with
    the index of the first point that fails ("path point 12 of 400: ...")."""
    points = list(targets)
    q = np.asarray(q0, dtype=np.float64)
    out = np.empty((len(points), len(arm.joint_names)))  # (k, n)
    for i, target in enumerate(points):
        try:
            q = solve_ik(arm, target, q, task=task, posture=posture, posture_gain=posture_gain, margin=margin,
                         tolerance=tolerance, max_iterations=max_iterations).q
        except WorkspaceError as err:
            raise WorkspaceError(f"path point {i} of {len(points)}: {err}") from err
        out[i] = q
    return out
