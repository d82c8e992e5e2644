"""The wall as a plane in the base frame: unilateral spring and damper along its normal, and
optional Coulomb friction along it.

The planar simulator's wall (docs/scenario.md: the line y = y_wall, Ke = 1.5·10⁵ N/m, damping
Be, frictionless) is the plane through (0, y_wall, 0) whose normal is (0, −1, 0): for that plane
`force` gives, on every tip state, exactly the planar wall's force.

`normal` is the unit normal of the wall's surface, pointing out of the wall towards the arm.
The penetration of a point p is d = (a − p)·n (a the plane's `point`, n its normal); while
d > 0 the wall pushes back along n with F_n = max(0, Ke·d + Be·ḋ), ḋ = −v·n, clipped at 0 so
that a damped wall never pulls. Along the plane, friction (`friction` μ, 0 by default as in the
planar wall) opposes the tangential velocity v_t with magnitude μ·F_n·tanh(|v_t|/v_s),
v_s = `friction_velocity` (the joints' `tanh` regularisation): a damper of μ·F_n/v_s N·s/m at
low speed, so that the substeps must resolve it (`UrdfPlant`'s automatic choice leaves it out).

Forces are F_e, the force that the tool exerts on the wall (the paper's sign convention), in
the base frame, N; the wall's force on the tool is −F_e.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from imcic_ros.errors import ParameterError

__all__ = ["WallPlane"]

Vec = NDArray[np.float64]


def _xyz(v: Vec | Sequence[float]) -> list[float]:
    """A 3-vector as Python floats: the same IEEE arithmetic as numpy's, a tenth of the cost
    per operation on scalars."""
    return v.tolist() if isinstance(v, np.ndarray) else [float(x) for x in v]


def _vector3(value: Sequence[float], name: str) -> tuple[float, float, float]:
    v = tuple(float(x) for x in value)
    if len(v) != 3 or not all(math.isfinite(x) for x in v):
        raise ParameterError(f"wall.{name} must be three finite values, got {list(value)}")
    return v[0], v[1], v[2]


@dataclass(frozen=True)
class WallPlane:
    """A plane wall. point: a point of the plane (3,), m, base frame; normal: its surface normal
    (3,), pointing out of the wall towards the arm (normalised here; a zero normal is refused);
    stiffness Ke, N/m; damping Be, N·s/m; friction μ, dimensionless; friction_velocity v_s, m/s.
    The defaults are the planar simulator's wall, y = 0.45 m (*assumed*), Ke = 1.5·10⁵ N/m."""

    point: tuple[float, float, float] = (0.0, 0.45, 0.0)
    normal: tuple[float, float, float] = (0.0, -1.0, 0.0)
    stiffness: float = 1.5e5
    damping: float = 0.0
    friction: float = 0.0
    friction_velocity: float = 1e-3

    def __post_init__(self) -> None:
        object.__setattr__(self, "point", _vector3(self.point, "point"))
        n = _vector3(self.normal, "normal")
        norm = math.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
        if not norm > 1e-12:
            raise ParameterError(
                f"wall.normal {list(n)} has no direction: give the wall's surface normal, pointing out of the "
                "wall towards the arm (e.g. [0, -1, 0] for the planar arm's wall)"
            )
        object.__setattr__(self, "normal", (n[0] / norm, n[1] / norm, n[2] / norm))
        for name in ("stiffness", "damping", "friction"):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value >= 0.0):
                raise ParameterError(f"wall.{name} must be finite and >= 0, got {value}")
        if not (math.isfinite(self.friction_velocity) and self.friction_velocity > 0.0):
            raise ParameterError(f"wall.friction_velocity must be > 0 m/s, got {self.friction_velocity}")

    def depth(self, p: Vec) -> float:
        """The penetration d = (a − p)·n of the point p (3,), m: > 0 beyond the surface."""
        a, n, (x, y, z) = self.point, self.normal, _xyz(p)
        return (a[0] - x) * n[0] + (a[1] - y) * n[1] + (a[2] - z) * n[2]

    def force(self, p: Vec, v: Vec) -> Vec:
        """F_e (3,), N, base frame, for the tool at p (3,) m moving at v (3,) m/s: zero unless
        the tool is beyond the surface."""
        return self.force_at_depth(self.depth(p), v)

    def force_at_depth(self, d: float, v: Vec) -> Vec:
        """`force` of a tool at penetration d (`depth`, m) moving at v (3,) m/s."""
        if d <= 0.0:
            return np.zeros(3)
        n = self.normal
        vx, vy, vz = _xyz(v)
        vn = vx * n[0] + vy * n[1] + vz * n[2]
        fn = max(0.0, self.stiffness * d + self.damping * -vn)
        out = [-n[0] * fn, -n[1] * fn, -n[2] * fn]
        if self.friction and fn > 0.0:
            vt = (vx - vn * n[0], vy - vn * n[1], vz - vn * n[2])
            speed = math.sqrt(vt[0] * vt[0] + vt[1] * vt[1] + vt[2] * vt[2])
            if speed > 0.0:
                # The tool drags the wall along its sliding direction; the wall's friction on
                # the tool, −F_e, opposes it.
                k = self.friction * fn * math.tanh(speed / self.friction_velocity) / speed
                out = [out[i] + k * vt[i] for i in range(3)]
        return np.array(out)

    def potential_energy(self, p: Vec) -> float:
        """Energy stored in the wall's spring with the tool at p, J."""
        d = self.depth(p)
        return 0.5 * self.stiffness * d * d if d > 0.0 else 0.0
