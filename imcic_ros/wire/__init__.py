"""The few messages of the 1 kHz loop read from and written as their serialized (CDR) bytes.

Why: rclpy turns every received message into objects of the generated Python message classes,
nested ones included: on these machines 43 µs for a WrenchStamped, 30 µs for a JointState and
17 µs for a Float64MultiArray, more than the impedance law itself. Read from the raw bytes of a
`raw=True` subscription with `struct` the same fields take 1–6 µs (`readers`); written with
`struct` for `Publisher.publish(bytes)`, 1-3 µs instead of rclpy's 20-30 µs (`writers`). What
is read comes as the NamedTuples of `samples`. Raw bytes only: nothing here imports rclpy.
"""

from __future__ import annotations

from imcic_ros.wire.readers import (
    read_float64_array,
    read_joint_state,
    read_labelled_float64_array,
    read_reference,
    read_stamp_ns,
    read_wrench_stamped,
)
from imcic_ros.wire.samples import JointStateSample, ReferenceSample, UnsupportedEncoding, WireError, WrenchSample
from imcic_ros.wire.writers import (
    ClockWriter,
    JointStateWriter,
    MarkerArrayWriter,
    ReferenceWriter,
    Vector3StampedWriter,
    WrenchStampedWriter,
    write_labelled_float64_array,
)

__all__ = [
    "ClockWriter",
    "JointStateSample",
    "JointStateWriter",
    "MarkerArrayWriter",
    "ReferenceSample",
    "ReferenceWriter",
    "UnsupportedEncoding",
    "Vector3StampedWriter",
    "WireError",
    "WrenchSample",
    "WrenchStampedWriter",
    "read_float64_array",
    "read_joint_state",
    "read_labelled_float64_array",
    "read_reference",
    "read_stamp_ns",
    "read_wrench_stamped",
    "write_labelled_float64_array",
]
