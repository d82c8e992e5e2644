"""From a driver's messages to the controller's measurements: the two joints by name, and a
joint state paired with a wrench (`wrench.pairing`). ROS-free: the node hands over the decoded
fields; stamps are (sec, nanosec) keys.

- `stamp`: a state and the wrench of the very same stamp make one measurement, whichever
  comes first (the simulator publishes both at each step: lockstep).
- `latest`: each state is paired with the newest wrench whose stamp is within `max_age` (s)
  of the state's, either side (a stand-alone F/T driver samples on its own clock).
A state that finds no wrench is counted as unpaired; `unpaired_reason` says why in words.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass

from imcic_ros.core.arm import Pair

__all__ = ["JointMap", "Measurement", "Pairing", "StampKey"]

StampKey = tuple[int, int]  # (sec, nanosec)
#: Halves waiting for their other half (stamp pairing), at most, per kind.
PENDING = 64
NS = 1_000_000_000


def key_ns(key: StampKey) -> int:
    return key[0] * NS + key[1]


class JointMap:
    """Where the model's two joints (`joints`, in the model's order) are in a JointState's
    names; cached for the last list of names seen (a driver sends the same list every time)."""

    def __init__(self, joints: Sequence[str]) -> None:
        self.joints = tuple(joints)
        self._names: Sequence[str] | None = None
        self._index: tuple[int, int] | None = None

    def index(self, names: Sequence[str]) -> tuple[int, int] | None:
        """(i, j) of the two joints in `names`, or None when one is missing."""
        if names != self._names:
            self._names = list(names)
            try:
                self._index = (self._names.index(self.joints[0]), self._names.index(self.joints[1]))
            except ValueError:
                self._index = None
        return self._index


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
        self.max_age_ns = round(max_age_s * NS)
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
        self.max_age_ns = round(max_age_s * NS)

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
