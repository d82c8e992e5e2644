"""What the controller measures, from a driver's messages: the two joints by name, and a joint
state paired with a wrench (`wrench.pairing`); the F/T chain that follows is
core/force_sensor.py's. The controller node reads its inputs with these, and the bag reader
rebuilds them from a recording with the same rules (bags/controller_inputs.py). ROS-free: the
caller hands over the decoded fields; stamps are (sec, nanosec) keys, or ns in arrays.

- joints: the model's joints (the `joints` parameter, in the model's order) are found in a
  JointState's names, in any order; the first of a repeated name counts. A state without
  them, or with fewer positions or velocities than their places, is not a measurement.
- `stamp`: a state and the wrench of the very same stamp make one measurement, whichever
  comes first (the simulator publishes both at each step: lockstep).
- `latest`: each state is paired with the newest wrench (by stamp) received so far whose stamp
  is within `max_age` (s) of the state's, either side (a stand-alone F/T driver samples on its
  own clock).
A state that finds no wrench is counted as unpaired; `unpaired_reason` says why in words.

`Pairing` pairs messages as they arrive (the node). `paired_stamps` pairs the sorted stamps of
a record (a bag), in which the order of arrival is not kept: by stamp it is the same rule (of
the states the controller answered, each had the wrench of its stamp); for `latest` it takes
the nearest wrench within `max_age` (the older of two equally near), the controller's own when
the F/T driver publishes at least as often as the states come and its stamps are off theirs by
less than half its period.
"""

from __future__ import annotations

import operator
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from imcic_ros.core.arm import Pair

__all__ = [
    "JointMap",
    "Measurement",
    "Pairing",
    "StampKey",
    "joint_indices",
    "max_age_ns",
    "nearest_within",
    "paired_stamps",
]

StampKey = tuple[int, int]  # (sec, nanosec)
#: Halves waiting for their other half (stamp pairing), at most, per kind.
PENDING = 64
NS = 1_000_000_000


def key_ns(key: StampKey) -> int:
    return key[0] * NS + key[1]


def max_age_ns(max_age_s: float) -> int:
    """`wrench.max_age` (s) as the ns that a state's and its wrench's stamps may differ by."""
    return round(max_age_s * NS)


def _none(values: Sequence[float]) -> tuple[float, ...]:
    raise ValueError("no joint names indexed yet")


def _getter(index: tuple[int, ...]) -> Callable[[Sequence[float]], tuple[float, ...]]:
    get = operator.itemgetter(*index)  # C: a tuple for two or more indices
    return get if len(index) > 1 else lambda values: (get(values),)


def joint_indices(names: Sequence[str], joints: Sequence[str]) -> tuple[int, ...] | None:
    """The index of each of `joints` in a message's `names` ((i, j) for the planar arm's two),
    None when one is missing."""
    try:
        return tuple(names.index(joint) for joint in joints)
    except ValueError:
        return None


class JointMap:
    """Where the model's joints (`joints`, in the model's order: the planar arm's two, or a URDF
    chain's n) are in a JointState's names; cached for the last list of names seen (a driver
    sends the same list every time)."""

    def __init__(self, joints: Sequence[str]) -> None:
        self.joints = tuple(joints)
        self._names: Sequence[str] | None = None
        self._index: tuple[int, ...] | None = None
        self._pick: Callable[[Sequence[float]], tuple[float, ...]] = _none

    def index(self, names: Sequence[str]) -> tuple[int, ...] | None:
        """The index of each joint in `names`, or None when one is missing."""
        if names != self._names:
            self._names = tuple(names)  # as the wire's samples hold them: the next tuple compares equal
            self._index = joint_indices(self._names, self.joints)
            self._pick = _none if self._index is None else _getter(self._index)
        return self._index

    @property
    def pick(self) -> Callable[[Sequence[float]], tuple[float, ...]]:
        """The joints' values, in the model's order, of a sequence (positions, velocities,
        efforts) in the order of the names last indexed."""
        return self._pick

    def measured(self, names: Sequence[str], positions: int, velocities: int) -> tuple[int, ...] | None:
        """The joints' indices in a state with these names and as many positions and
        velocities, None when it is no measurement of every joint."""
        index = self.index(names)
        if index is None or max(index) >= min(positions, velocities):
            return None
        return index


@dataclass(frozen=True)
class Measurement:
    """One state with its wrench: q (rad), q̇ (rad/s), the effort in the JointState (N·m, None
    when absent or not taken as applied), the raw force (N, sensor frame)."""

    key: StampKey
    q: Pair
    dq: Pair
    applied: Pair | None
    force: Pair


class Pairing:
    """States and wrenches in, complete measurements out (see the module docstring)."""

    def __init__(self, mode: str, max_age_s: float) -> None:
        self.mode = mode
        self.max_age_ns = max_age_ns(max_age_s)
        self._states: OrderedDict[StampKey, tuple[Pair, Pair, Pair | None]] = OrderedDict()
        self._wrenches: OrderedDict[StampKey, Pair] = OrderedDict()
        self._newest_wrench: tuple[StampKey, Pair] | None = None
        self.paired = 0
        self.unpaired = 0
        self._last_unpaired_state: StampKey | None = None
        self._last_unpaired_gap_ns: int | None = None  # its stamp minus the newest wrench's then

    def configure(self, mode: str, max_age_s: float) -> None:
        """New settings from the next state on; what waits for its other half is kept."""
        self.mode = mode
        self.max_age_ns = max_age_ns(max_age_s)

    def clear(self) -> None:
        """Forget every waiting half (the states' time went back)."""
        self._states.clear()
        self._wrenches.clear()
        self._newest_wrench = None

    def add_state(self, key: StampKey, q: Pair, dq: Pair, applied: Pair | None) -> Measurement | None:
        if self.mode == "latest":
            w = self._newest_wrench
            if w is not None and abs(key_ns(key) - key_ns(w[0])) <= self.max_age_ns:
                self.paired += 1
                return Measurement(key, q, dq, applied, w[1])
            self._unpaired(key)
            return None
        self._states[key] = (q, dq, applied)
        return self._match(key)

    def add_wrench(self, key: StampKey, force: Pair) -> Measurement | None:
        if self._newest_wrench is None or key >= self._newest_wrench[0]:
            self._newest_wrench = (key, force)
        if self.mode == "latest":
            return None
        self._wrenches[key] = force
        return self._match(key)

    def _match(self, key: StampKey) -> Measurement | None:
        while len(self._states) > PENDING:
            self._unpaired(self._states.popitem(last=False)[0])
        while len(self._wrenches) > PENDING:
            self._wrenches.popitem(last=False)
        if key not in self._states or key not in self._wrenches:
            return None
        (q, dq, applied), force = self._states.pop(key), self._wrenches.pop(key)
        # What is older than this measurement can no longer be completed usefully: a state
        # dropped so is one the controller never commands (counted as unpaired).
        for k in [k for k in self._states if k < key]:
            del self._states[k]
            self._unpaired(k)
        for k in [k for k in self._wrenches if k < key]:
            del self._wrenches[k]
        self.paired += 1
        return Measurement(key, q, dq, applied, force)

    def _unpaired(self, key: StampKey) -> None:
        self.unpaired += 1
        self._last_unpaired_state = key
        w = self._newest_wrench
        self._last_unpaired_gap_ns = None if w is None else key_ns(key) - key_ns(w[0])

    def waiting_states(self) -> int:
        """States (stamp pairing) still waiting for their wrench."""
        return len(self._states)

    def unpaired_reason(self) -> str:
        """Why states go unpaired, in words that say what to change."""
        gap = self._last_unpaired_gap_ns
        if self._newest_wrench is None or gap is None:
            return "no wrench has come: is the F/T sensor's topic (remapped onto ft_sensor/wrench) published?"
        off_ms = gap / 1e6
        if self.mode == "stamp":
            return (
                f"no wrench has the stamp of a state (wrench.pairing stamp): the state is {off_ms:+.3f} ms from "
                "the newest wrench; a stand-alone F/T driver stamps on its own clock: set wrench.pairing:=latest "
                "(with wrench.max_age)"
            )
        return (
            f"the state is {off_ms:+.3f} ms from the newest wrench, more than wrench.max_age "
            f"{self.max_age_ns / 1e6:g} ms: the F/T sensor is slower than that or has stopped"
        )


def nearest_within(stamps: np.ndarray, keys: np.ndarray, window_ns: int) -> tuple[np.ndarray, np.ndarray]:
    """(index into the sorted `stamps` of the nearest to each key, whether it is within
    `window_ns` of it); of two equally near, the older."""
    if not len(stamps):
        return np.zeros(len(keys), dtype=np.int64), np.zeros(len(keys), dtype=bool)
    after = np.minimum(np.searchsorted(stamps, keys), len(stamps) - 1)
    before = np.maximum(after - 1, 0)
    take_before = np.abs(keys - stamps[before]) <= np.abs(stamps[after] - keys)
    at = np.where(take_before, before, after)
    return at, np.abs(stamps[at] - keys) <= window_ns


def paired_stamps(
    states: np.ndarray, wrenches: np.ndarray, answered: np.ndarray, window_ns: int | None
) -> tuple[np.ndarray, np.ndarray, int]:
    """The pairing of a record (see the module docstring): (the stamps of the measurements, the
    index of each one's wrench in `wrenches`, the answered states left without a wrench) of the
    sorted unique stamps (ns) of the states, the wrenches and the states the controller
    `answered`; by stamp (`window_ns` None), or the nearest wrench within `window_ns`."""
    if window_ns is None:
        keys = np.intersect1d(np.intersect1d(states, wrenches, assume_unique=True), answered, assume_unique=True)
        return keys, np.searchsorted(wrenches, keys), 0
    states = np.intersect1d(states, answered, assume_unique=True)
    at, found = nearest_within(wrenches, states, window_ns)
    return states[found], at[found], int(np.count_nonzero(~found))
