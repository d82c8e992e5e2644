"""The QoS profiles of the nodes' topics, from `interface.TopicQos`."""

from __future__ import annotations

from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from imcic_ros import interface
from imcic_ros.interface import TopicQos

__all__ = ["LATEST_QOS", "QOS", "qos_profile"]


def qos_profile(qos: TopicQos) -> QoSProfile:
    """The rclpy QoSProfile of an `interface.TopicQos`: keep last `depth`, reliable or best
    effort, volatile."""
    reliability = ReliabilityPolicy.RELIABLE if qos.reliable else ReliabilityPolicy.BEST_EFFORT
    return QoSProfile(depth=qos.depth, reliability=reliability, history=HistoryPolicy.KEEP_LAST)


#: One QoS for both ends of every topic (interface.SENSOR_QOS): reliable, keep last 10,000.
#: Lockstep needs every state and command; the depth lets a reader that falls behind (a
#: recorder, a test probe) by up to ten seconds at 1 kHz catch up without a loss, as a reliable
#: writer overwrites unacknowledged samples once its history is full (a shallower history loses
#: samples to a reader on a busy machine). Its cost, a periodic stall, is taken away by the
#: heartbeat of `dds.DDS_PROFILE`, which also makes the depth the history in force (Fast DDS
#: caps a history at 5,000 samples by default). A loss that still happens is not silent: the
#: runners compare the bag with what the simulator published.
QOS = qos_profile(interface.SENSOR_QOS)

#: What the controller reads with (interface.LATEST_QOS): the newest state only. In lockstep
#: there is never more than one outstanding; in realtime a controller that fell behind skips
#: to the newest state instead of working through a backlog of stale ones.
LATEST_QOS = qos_profile(interface.LATEST_QOS)
