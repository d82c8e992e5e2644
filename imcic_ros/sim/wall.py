"""The wall: the line y = y_wall, unilateral and frictionless (docs/scenario.md)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from imcic_ros.errors import ParameterError

__all__ = ["Wall"]


@dataclass(frozen=True)
class Wall:
    """A spring (and optional damper) that pushes back only while the tip is beyond y_wall.

    y: wall position, m (*assumed* 0.45); stiffness: Ke, N/m; damping: Be, N·s/m (0 in the
    paper). The returned force is F_e, the force that the tip exerts on the wall (the paper's
    sign convention): [0, Ke·(y − y_wall) + Be·ẏ] while y > y_wall, clipped at 0 so that a
    damped wall never pulls the tip.
    """

    y: float = 0.45
    stiffness: float = 1.5e5
    damping: float = 0.0

    def __post_init__(self) -> None:
        for name in ("y", "stiffness", "damping"):
            if not math.isfinite(getattr(self, name)):
                raise ParameterError(f"wall.{name} must be finite, got {getattr(self, name)}")
        if self.stiffness < 0.0 or self.damping < 0.0:
            raise ParameterError(f"wall.stiffness and wall.damping must be >= 0, got {self.stiffness}, {self.damping}")

    def normal_force(self, y: float, dy: float) -> float:
        """F_e,y, N, for tip height y (m) and vertical velocity dy (m/s)."""
        depth = y - self.y
        if depth <= 0.0:
            return 0.0
        return max(0.0, self.stiffness * depth + self.damping * dy)

    def potential_energy(self, y: float) -> float:
        """Energy stored in the wall spring, J."""
        depth = y - self.y
        return 0.5 * self.stiffness * depth * depth if depth > 0.0 else 0.0
