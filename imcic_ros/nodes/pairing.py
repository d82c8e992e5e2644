"""The controller's measurements: a joint state and the wrench of the same stamp, paired
whichever of the two comes first."""

from __future__ import annotations

from collections import OrderedDict

from imcic_ros.core.arm import Pair

__all__ = ["PENDING", "Joints", "MeasurementPairing", "Stamp"]

#: Measurements waiting for their other half (joint state or wrench), at most.
PENDING = 64

#: A message's stamp: (sec, nanosec).
Stamp = tuple[int, int]
#: What a joint state gives: q, q̇ and the torque applied (None if the state has no efforts).
Joints = tuple[Pair, Pair, Pair | None]


class MeasurementPairing:
    """Joint states and wrenches by stamp until both halves of a measurement are in: at most
    PENDING of each wait (the oldest go first), and a complete measurement takes everything
    older with it, which can no longer be completed usefully."""

    def __init__(self) -> None:
        self._joints: OrderedDict[Stamp, Joints] = OrderedDict()
        self._wrenches: OrderedDict[Stamp, Pair] = OrderedDict()

    def add_joints(self, key: Stamp, joints: Joints) -> None:
        self._joints[key] = joints

    def add_wrench(self, key: Stamp, fe: Pair) -> None:
        self._wrenches[key] = fe

    def take(self, key: Stamp) -> tuple[Joints, Pair] | None:
        """The joint state and the wrench stamped `key`, if both are in (and forgotten then)."""
        for buf in (self._joints, self._wrenches):
            while len(buf) > PENDING:
                buf.popitem(last=False)
        if key not in self._joints or key not in self._wrenches:
            return None
        joints, fe = self._joints.pop(key), self._wrenches.pop(key)
        for buf in (self._joints, self._wrenches):
            for k in [k for k in buf if k < key]:
                del buf[k]
        return joints, fe
