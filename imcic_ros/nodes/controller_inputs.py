"""The controller node's intake: a /joint_states or /ft_sensor/wrench message, read from its
bytes, checked, and handed to the pairing (nodes/controller_node.py).

A state must carry the position and velocity of every joint of the model (the planar arm's
`joints`, or a URDF chain's joints by their URDF names, in any order); a wrench finite values.
Anything else is dropped with a throttled warning and counted, on a URDF arm also a wrench whose
frame is not the one `wrench.frame` names (its `tool_frame` or its `base_frame`). On a URDF arm a first state
that names other joints ends the node: its JointState and its URDF do not describe one arm,
and no command has gone out yet.
"""

from __future__ import annotations

import time
from typing import Any

from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState

from imcic_ros.errors import ParameterError
from imcic_ros.nodes.intake import finite, read_message
from imcic_ros.wire import JointStateSample, WireError, WrenchSample, read_joint_state, read_wrench_stamped

__all__ = ["on_joint_state", "on_wrench"]


def _names_refused(node: Any, msg: JointStateSample) -> None:
    joints = node.joints.joints
    missing = [name for name in joints if name not in msg.name]
    if node.urdf and node.counters["states"] == 0 and missing:
        text = (f"the joint states name {list(msg.name)}, without {', '.join(missing)} of the URDF's chain "
                f"{list(joints)}: publish the URDF's joint names, or give the URDF of this arm")
        node.log.error(text)
        raise ParameterError(text)
    node.health.drop(
        "dropped_states", "names",
        f"dropped a joint state with names {list(msg.name[:6])}, {len(msg.position)} positions, "
        f"{len(msg.velocity)} velocities: need position and velocity of "
        f"{', '.join(joints)} ({'the URDF' if node.urdf else 'joints'})",
    )


def on_joint_state(node: Any, raw: bytes) -> None:
    """A /joint_states message of the controller `node`."""
    arrived_ns = time.monotonic_ns() if node.trace.enabled else 0
    node.last_state_wall = time.monotonic()
    node.arrived = time.perf_counter()
    try:
        msg = read_message(raw, read_joint_state, JointState, JointStateSample.of)
    except WireError as err:
        return node.health.drop("dropped_states", "malformed state", f"dropped a malformed joint state: {err}")
    index = node.joints.measured(msg.name, len(msg.position), len(msg.velocity))
    if index is None:
        return _names_refused(node, msg)
    pick = node.joints.pick
    q, dq = pick(msg.position), pick(msg.velocity)
    if not (finite(q) and finite(dq)):
        text = f"dropped a joint state with non-finite values q={q} dq={dq}"
        return node.health.drop("dropped_states", "nan", text)
    if node.silent:
        node.silent = False
        node.log.info("states again")
    node.counters["states"] += 1
    key = (msg.sec, msg.nanosec)
    feedback = node.core.values["effort_feedback"] == "applied" and len(msg.effort) > max(index)
    applied = pick(msg.effort) if feedback else None
    if node.trace.enabled:
        node.trace.mark("state_in", msg.sec * 1_000_000_000 + msg.nanosec, arrived_ns)
    node.take(node.pairing.add_state(key, q, dq, applied))


def on_wrench(node: Any, raw: bytes) -> None:
    """A /ft_sensor/wrench message of the controller `node`: the force [x, y] on the planar
    arm, force and torque (six values) on a URDF arm."""
    arrived_ns = time.monotonic_ns() if node.trace.enabled else 0
    try:
        msg = read_message(raw, read_wrench_stamped, WrenchStamped, WrenchSample.of)
    except WireError as err:
        return node.health.drop("dropped_wrenches", "malformed wrench", f"dropped a malformed wrench: {err}")
    if node.urdf and msg.frame_id != node.core.wrench_frame:
        frame = node.core.values["wrench.frame"]
        text = (f"dropped a wrench in frame {msg.frame_id!r}: wrench.frame {frame} reads it in "
                f"{node.core.wrench_frame!r} (set wrench.frame {'base' if frame == 'tool' else 'tool'} for a wrench "
                "in the other end of the chain, or publish it in that frame)")
        return node.health.drop("dropped_wrenches", "frame", text)
    fe = (*msg.force, *msg.torque) if node.urdf else msg.force[:2]
    if not finite(fe):
        text = f"dropped a wrench with non-finite force {list(msg.force)}" + (
            f" or torque {list(msg.torque)}" if node.urdf else "")
        return node.health.drop("dropped_wrenches", "wrench", text)
    node.counters["wrenches"] += 1
    if node.trace.enabled:
        node.trace.mark("wrench_in", msg.sec * 1_000_000_000 + msg.nanosec, arrived_ns)
    node.take(node.pairing.add_wrench((msg.sec, msg.nanosec), tuple(fe)))
