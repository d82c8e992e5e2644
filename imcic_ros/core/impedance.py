"""The desired impedance (eq. (1)–(2)) and the impedance error σ (eq. (46)).

Md, Bd, Kd are diagonal (the paper uses multiples of I); each is given by its diagonal, one
value per task axis ([x, y] on the paper's planar arm; m values for a task of m coordinates):
mass in kg, damping in N·s/m, stiffness in N/m.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imcic_ros.errors import ParameterError

__all__ = ["Impedance", "impedance_error"]


def _diag(name: str, value: Sequence[float], strictly_positive: bool) -> NDArray[np.float64]:
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.size == 0 or not np.all(np.isfinite(arr)):
        raise ParameterError(f"impedance.{name} must be finite numbers, one per task axis, got {list(arr)}")
    if strictly_positive and not np.all(arr > 0.0):
        raise ParameterError(f"impedance.{name} must be > 0 on every axis, got {list(arr)}")
    if not strictly_positive and not np.all(arr >= 0.0):
        raise ParameterError(f"impedance.{name} must be >= 0 on every axis, got {list(arr)}")
    return arr


@dataclass(frozen=True, eq=False)
class Impedance:
    """Md (kg), Bd (N·s/m), Kd (N/m), each a diagonal, one value per task axis. Defaults:
    Section IV-B, on the planar arm's two axes [x, y]."""

    mass: NDArray[np.float64]
    damping: NDArray[np.float64]
    stiffness: NDArray[np.float64]

    def __init__(
        self,
        mass: Sequence[float] = (20.0, 20.0),
        damping: Sequence[float] = (900.0, 900.0),
        stiffness: Sequence[float] = (400.0, 400.0),
    ) -> None:
        object.__setattr__(self, "mass", _diag("mass", mass, True))
        object.__setattr__(self, "damping", _diag("damping", damping, False))
        object.__setattr__(self, "stiffness", _diag("stiffness", stiffness, False))
        sizes = {len(self.mass), len(self.damping), len(self.stiffness)}
        if len(sizes) != 1:
            raise ParameterError(
                f"impedance.mass, damping and stiffness must have one value per task axis each, got "
                f"{len(self.mass)}, {len(self.damping)} and {len(self.stiffness)} values"
            )

    @property
    def axes(self) -> int:
        """m, the number of task axes."""
        return len(self.mass)

    def as_dict(self) -> dict[str, list[float]]:
        """The report form of docs/interface.md, {"mass": [..], "damping": [..], "stiffness": [..]}."""
        return {k: [float(v) for v in getattr(self, k)] for k in ("mass", "damping", "stiffness")}

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Impedance) and self.as_dict() == other.as_dict()

    def __hash__(self) -> int:
        return hash(str(self.as_dict()))

    def natural_frequency(self) -> NDArray[np.float64]:
        """√(Kd/Md), rad/s, per axis (free space)."""
        return np.sqrt(self.stiffness / self.mass)

    def contact_frequency(self, env_stiffness: float) -> NDArray[np.float64]:
        """√((Kd + Ke)/Md), rad/s, per axis against an environment of stiffness Ke (N/m)."""
        if not math.isfinite(env_stiffness) or env_stiffness < 0.0:
            raise ParameterError(f"environment stiffness must be >= 0 N/m, got {env_stiffness}")
        return np.sqrt((self.stiffness + env_stiffness) / self.mass)


def impedance_error(
    imp: Impedance,
    xd: ArrayLike,
    dxd: ArrayLike,
    ddxd: ArrayLike,
    x: ArrayLike,
    dx: ArrayLike,
    ddx: ArrayLike,
    f_ext: ArrayLike,
) -> NDArray[np.float64]:
    """σ = Md(ẍd − ẍ) + Bd(ẋd − ẋ) + Kd(xd − x) − F_e, eq. (46), N.

    Every argument is (m,) or (N, m) for the impedance's m axes; σ has the broadcast shape. σ = 0 is the desired
    impedance (1) realised exactly.
    """
    xd, dxd, ddxd = np.asarray(xd, float), np.asarray(dxd, float), np.asarray(ddxd, float)
    x, dx, ddx = np.asarray(x, float), np.asarray(dx, float), np.asarray(ddx, float)
    out: NDArray[np.float64] = (
        imp.mass * (ddxd - ddx) + imp.damping * (dxd - dx) + imp.stiffness * (xd - x) - np.asarray(f_ext, float)
    )
    return out
