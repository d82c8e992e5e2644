"""Rotations as the orientation part of a task: the log and exp maps of SO(3), in floats.

An orientation error is a rotation vector e = θ a (rad): the axis a (unit, base frame) and
the angle θ ∈ [0, π] of the shortest rotation from one orientation to another. Both maps are
written on plain floats: numpy on a 3-vector costs ~1 µs per operation here, a float
operation ~0.02 µs, and a law calls them at every step of a 1 kHz loop.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

__all__ = ["rotation_exp", "rotation_log"]

Vec3 = NDArray[np.float64]  # (3,)
Mat3 = NDArray[np.float64]  # (3, 3)


def rotation_log(rotation: Mat3) -> Vec3:
    """The rotation vector θ a (3,), rad, of the rotation matrix `rotation` (3, 3): exp([θ a]×)
    = rotation, with θ ∈ [0, π].

    The angle is atan2(sin θ, cos θ) from the skew and the trace parts, accurate at every
    angle. Up to 90° the axis is the skew part over sin θ; beyond it, where sin θ → 0 loses the
    axis, the axis comes from the symmetric part ((R + Rᵀ)/2 = cos θ I + (1 − cos θ) a aᵀ) with
    the skew part's sign. At exactly θ = π, where ±π a are the same rotation, the sign makes
    the axis's largest component positive: the map is discontinuous there, and only there.
    """
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = rotation.tolist()
    vx, vy, vz = 0.5 * (r21 - r12), 0.5 * (r02 - r20), 0.5 * (r10 - r01)  # sin θ · a
    s = math.sqrt(vx * vx + vy * vy + vz * vz)
    c = 0.5 * (r00 + r11 + r22 - 1.0)
    theta = math.atan2(s, c)
    if c >= 0.0:
        k = theta / s if s > 0.0 else 1.0  # θ / sin θ, → 1 at θ = 0
        return np.array([k * vx, k * vy, k * vz])
    d = 1.0 - c  # in [1, 2]
    diag = (r00, r11, r22)
    i = max(range(3), key=diag.__getitem__)
    ai = math.sqrt(max((diag[i] - c) / d, 0.0))
    sym = ((0.0, r01 + r10, r02 + r20), (r01 + r10, 0.0, r12 + r21), (r02 + r20, r12 + r21, 0.0))
    a = [sym[i][j] / (2.0 * d * ai) for j in range(3)]
    a[i] = ai
    dot = a[0] * vx + a[1] * vy + a[2] * vz
    if dot < 0.0:
        a = [-a[0], -a[1], -a[2]]
    return np.array([theta * a[0], theta * a[1], theta * a[2]])


def rotation_exp(vector: Vec3) -> Mat3:
    """The rotation matrix (3, 3) of the rotation vector `vector` (3,), rad (Rodrigues):
    I + (sin θ/θ) [w]× + ((1 − cos θ)/θ²) [w]×², with their series below θ = 1e-4 rad."""
    wx, wy, wz = (float(v) for v in vector)
    t2 = wx * wx + wy * wy + wz * wz
    if t2 < 1e-8:
        a, b = 1.0 - t2 / 6.0, 0.5 - t2 / 24.0
    else:
        t = math.sqrt(t2)
        a, b = math.sin(t) / t, (1.0 - math.cos(t)) / t2
    xx, yy, zz, xy, xz, yz = wx * wx, wy * wy, wz * wz, wx * wy, wx * wz, wy * wz
    return np.array(
        [
            [1.0 - b * (yy + zz), b * xy - a * wz, b * xz + a * wy],
            [b * xy + a * wz, 1.0 - b * (xx + zz), b * yz - a * wx],
            [b * xz - a * wy, b * yz + a * wx, 1.0 - b * (xx + yy)],
        ]
    )
