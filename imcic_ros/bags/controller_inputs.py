"""What the controller read, rebuilt from a recorded run's parameters, so that σ is computed
from the measurements the controller used when it ran beside an arm's driver. The rules are
core's, the controller node's own (core/measurements.py, core/force_sensor.py):

- joints: /joint_states is read by the names of the controller's `joints` parameter
  (`JointMap`); /imcic/ground_truth by the simulator's `joints` (JOINT_NAMES when it records
  none).
- wrench pairing: `paired_stamps`, by stamp or, with `wrench.pairing` latest, the nearest
  wrench within `wrench.max_age` (a bag does not keep which wrench had arrived when a state
  came). A run with some part paired by latest is paired throughout by the nearest within its
  largest max_age (in a part paired by stamp, the nearest wrench of a state the controller
  answered is the one of its stamp).
- force: `sensor_to_base`, F_e = R(q1 + q2)^{wrench.frame} · (F − ft.offset), with the values
  in force at each sample (a ~/tare changes ft.offset through a parameter event). The low-pass
  (`ft.filter_cutoff`) is not modelled: the force is the unfiltered one, and a note says so.
- task time: the reference's time_from_start is the controller's task time (0 in bags recorded
  before it was written, the stamp itself in the simulator's own runs). `TaskClock` finds the
  stamp of task time 0 (the task origin) from the references: the samples' time is then the
  stamp minus it, so that the task windows line up with the task; a segment in which a task
  started again is reported on the time of that task.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from imcic_ros.bags.timeline import controller_changes, controller_values, sim_values
from imcic_ros.core.force_sensor import sensor_to_base
from imcic_ros.core.measurements import JointMap, max_age_ns, paired_stamps
from imcic_ros.interface import JOINT_NAMES

__all__ = ["ControllerInputs", "TaskClock", "base_forces", "input_notes"]

Change = tuple[float, str, dict[str, Any]]


@dataclass(frozen=True)
class ControllerInputs:
    """How the run's controller read its measurements: the joints' names (of the states and of
    the ground truth) and the wrench pairing window (None: the same stamp)."""

    joints: tuple[str, str]
    truth_joints: tuple[str, str]
    window_ns: int | None

    @classmethod
    def of(cls, parameters: dict[str, dict[str, Any]], changes: Sequence[Change]) -> ControllerInputs:
        """The inputs of a run with these parameters at the start and changes since."""
        ctl = controller_values(parameters)
        settings = [ctl, *(c for _, c in controller_changes(changes))]
        ages = [float(s.get("wrench.max_age", ctl["wrench.max_age"])) for s in settings]
        latest = any(s.get("wrench.pairing") == "latest" for s in settings)
        joints = _pair(ctl["joints"])
        truth = _pair(sim_values(parameters).get("joints", JOINT_NAMES))
        return cls(joints, truth, max_age_ns(max(ages)) if latest else None)

    def paired(
        self, states: np.ndarray, wrenches: np.ndarray, references: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, int]:
        """`core.measurements.paired_stamps` of the sorted unique stamps of the states, the
        wrenches and the references (the states the controller answered), in this run's window."""
        return paired_stamps(states, wrenches, references, self.window_ns)

    def joint_maps(self) -> tuple[JointMap, JointMap]:
        """The maps of the states' joints and of the ground truth's."""
        return JointMap(self.joints), JointMap(self.truth_joints)


def _pair(names: Sequence[str]) -> tuple[str, str]:
    return (str(names[0]), str(names[1]))


def base_forces(
    raw: np.ndarray, q: np.ndarray, t: np.ndarray, parameters: dict[str, dict[str, Any]], changes: Sequence[Change]
) -> np.ndarray:
    """The forces (n, 2) in base_link after the offset of the recorded forces `raw` (n, 2, the
    sensor's frame) at joints `q` (n, 2) and times `t` (n,), on the time of `changes`: each
    sample with the `ft.offset` and `wrench.frame` in force at its time. With the defaults
    (offset 0, frame base) `raw` itself, the floats as recorded."""
    ctl = controller_values(parameters)
    n = len(t)
    offset = np.tile(np.asarray(ctl["ft.offset"], dtype=float), (n, 1))
    tool = np.full(n, ctl["wrench.frame"] == "tool")
    for t_change, changed in controller_changes(changes):
        now = t >= t_change
        if "ft.offset" in changed:
            offset[now] = np.asarray(changed["ft.offset"], dtype=float)
        if "wrench.frame" in changed:
            tool[now] = changed["wrench.frame"] == "tool"
    if not np.any(offset) and not np.any(tool):
        return raw
    rows = zip(raw.tolist(), q.tolist(), offset.tolist(), tool.tolist())
    f = [
        sensor_to_base((fx, fy), (q1, q2), (ox, oy), "tool" if t else "base")
        for (fx, fy), (q1, q2), (ox, oy), t in rows
    ]
    return np.array(f, dtype=float).reshape(-1, 2)


def _filtered(parameters: dict[str, dict[str, Any]], changes: Sequence[Change]) -> bool:
    """Whether the controller low-passed its force (`ft.filter_cutoff` > 0) at some time."""
    settings = [controller_values(parameters), *(c for _, c in controller_changes(changes))]
    return any(float(s.get("ft.filter_cutoff", 0.0)) > 0.0 for s in settings)


def input_notes(
    inputs: ControllerInputs,
    parameters: dict[str, dict[str, Any]],
    changes: Sequence[Change],
    clock: TaskClock,
    unpaired: int,
    samples: int,
    filter_replayed: bool = False,
) -> list[str]:
    """What a report says of how the controller's inputs were rebuilt, where it is not plain
    (`filter_replayed`: the reading ran the controller's low-pass, as a URDF arm's does)."""
    notes = []
    if unpaired:
        notes.append(
            f"{unpaired} of {samples + unpaired} answered states have no recorded wrench within wrench.max_age "
            f"{(inputs.window_ns or 0) / 1e6:g} ms: left out"
        )
    if _filtered(parameters, changes) and not filter_replayed:
        notes.append("the controller low-passed its force (ft.filter_cutoff): sigma uses the unfiltered force")
    if (note := clock.note()) is not None:
        notes.append(note)
    return notes


class TaskClock:
    """The tasks of a run from its references seen in stamp order: the stamp of task time 0 of
    each (its origin), the stamp minus the task time (time_from_start) of its references whose
    task time is not 0 (a task time of exactly 0 is also what a bag recorded before it was
    written holds). `origin`, the first task's, is the run's: its samples' time is the stamp
    minus it. It is 0 when every task time is 0 (such a bag) or equals the stamp (the
    simulator's own runs): the samples' time is then the stamp. A task starts again at a
    re-activation, a reset or a new reference source of the controller (`restarts`)."""

    def __init__(self) -> None:
        self.tasks: list[tuple[int, int]] = []  # (stamp of its first reference, origin), ns

    def see(self, keys: np.ndarray, task_ns: np.ndarray) -> None:
        """References at stamps `keys` (ns) with task times `task_ns` (ns)."""
        timed = task_ns != 0
        if not np.any(timed):
            return
        stamps = keys[timed]
        origins = stamps - task_ns[timed].astype(np.int64)
        for i in [0, *(np.flatnonzero(np.diff(origins)) + 1).tolist()]:
            if not self.tasks or self.tasks[-1][1] != origins[i]:
                self.tasks.append((int(stamps[i]), int(origins[i])))

    @property
    def origin(self) -> int:
        """The run's origin, ns of stamp: the first task's (0: the samples keep the stamps' time)."""
        return self.tasks[0][1] if self.tasks else 0

    @property
    def restarts(self) -> int:
        return max(len(self.tasks) - 1, 0)

    def origin_at(self, stamp_ns: int) -> int:
        """The origin of the task in force at a stamp (the first task's before it)."""
        origin = self.origin
        for first, o in self.tasks:
            if first > stamp_ns:
                break
            origin = o
        return origin

    def note(self) -> str | None:
        """What a report says of the task time, if anything."""
        if not self.restarts:
            return None
        return (
            f"the task time restarted {self.restarts} time(s) (a re-activation, a reset or a new reference source "
            "of the controller): each segment is on the task time of the task in force at its last sample"
        )
