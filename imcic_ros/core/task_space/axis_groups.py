"""The operational inertia along a task whose axes have units of their own: the `pose` task's
translation (kg) and rotation (kg·m²), against which the proposed law's per-axis M̄ is checked.

Along the task (k samples of q) the model gives Λ⁻¹ = J M⁻¹ Jᵀ (m, m). Each axis group (rows
0:3 translation, 3:6 rotation) has its own range: the smallest and the largest eigenvalue of
its diagonal block of Λ over the path (kg; kg·m²). On the Panda's task the rotational block
spans 0.006–0.09 kg·m² and the translational 3.5–9.6 kg, so one M̄ for every axis cannot be
stable: each group takes its own.

The blocks are coupled: the tool's offset from the wrist makes a force turn the tool and a
moment move it. For the TDE loop of `imc_tde` on a point mass the ratio g·M̄/m decides
stability (`imc_tde_stability.stable_mass_ratios`); with the arm's coupled Λ and a diagonal
M̄ the loop splits into the modes of Λ⁻¹ g·M̄, whose eigenvalues are those of the symmetric
D Λ⁻¹ D, D = diag(√(g·M̄)) (`TaskInertia.ratios`). That split is exact where every axis
has the same Md⁻¹Bd and Md⁻¹Kd; with different ones the check takes the narrowest axis's
window (*assumed*: a conservative reading, the modes then mix the axes' windows). The
per-group check alone is not enough: on the Panda's task M̄ at 0.95 of each group's upper end
gives ratios up to 2.0, above the window's 1.32.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

__all__ = ["AxisGroup", "TaskInertia", "pose_task_inertia"]

Mat = NDArray[np.float64]


class AxisGroup(NamedTuple):
    """Task axes start:stop of one unit: its name ("translational", "rotational"), the axes'
    names, the unit of its inertia, and the (smallest, largest) eigenvalue of its block of Λ
    along the task."""

    name: str
    start: int
    stop: int
    axes: tuple[str, ...]
    unit: str
    inertia: tuple[float, float]


@dataclass(frozen=True, eq=False)
class TaskInertia:
    """Λ⁻¹ (k, m, m) of the controller's model along the task (read-only) and its axis groups."""

    inverse: Mat
    groups: tuple[AxisGroup, ...]
    _ratios: dict[tuple[float, ...], tuple[float, float]] = field(default_factory=dict, init=False, repr=False)

    def ratios(self, effective_mbar: Sequence[float]) -> tuple[float, float]:
        """(smallest, largest) eigenvalue of Λ⁻¹ g·M̄ along the task for the effective g·M̄
        (m,), one per axis (kg, kg·m²): the modes' ratios of the module docstring (kept per
        g·M̄: a parameter set that leaves it checks it without the k eigenproblems)."""
        key = tuple(float(v) for v in effective_mbar)
        kept = self._ratios.get(key)
        if kept is None:
            d = np.sqrt(np.asarray(key, dtype=np.float64))
            eig = np.linalg.eigvalsh(d[:, None] * self.inverse * d[None, :])  # (k, m), ascending
            kept = self._ratios[key] = (float(eig[:, 0].min()), float(eig[:, -1].max()))
            while len(self._ratios) > 64:
                del self._ratios[next(iter(self._ratios))]
        return kept


def pose_task_inertia(inverse: Mat) -> TaskInertia:
    """The `pose` task's TaskInertia from Λ⁻¹ (k, 6, 6) along it: its translational (x, y, z;
    kg) and rotational (rx, ry, rz; kg·m²) groups, each the eigenvalue range of its block of Λ."""
    inverse = np.array(inverse, dtype=np.float64)
    inertia = np.linalg.inv(inverse)
    groups = []
    for name, start, axes, unit in (("translational", 0, ("x", "y", "z"), "kg"),
                                    ("rotational", 3, ("rx", "ry", "rz"), "kg*m^2")):
        eig = np.linalg.eigvalsh(inertia[:, start:start + 3, start:start + 3])
        groups.append(AxisGroup(name, start, start + 3, axes, unit, (float(eig[:, 0].min()), float(eig[:, -1].max()))))
    inverse.flags.writeable = False
    return TaskInertia(inverse, tuple(groups))
