"""What a node takes in as raw (CDR) bytes: readers of several topics emptied in batches
(`RawIntake`), one payload read by an `imcic_ros.wire` reader with rclpy as the fallback
(`read_message`), and the check that its numbers are finite."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from typing import Any, TypeVar

from rclpy.qos import QoSProfile

from imcic_ros.wire import UnsupportedEncoding, WireError

T = TypeVar("T")

__all__ = ["RawIntake", "finite", "read_message"]


def read_message(raw: bytes, read: Callable[[bytes], T], msg_type: type, convert: Callable[[Any], T]) -> T:
    """The fields of a raw subscription's payload, read by an `imcic_ros.wire` reader; a payload
    in an encoding that the reader does not handle goes through rclpy's own deserialization
    into `msg_type` and `convert` (slower, every encoding). Raises WireError if malformed."""
    try:
        return read(raw)
    except UnsupportedEncoding:
        from rclpy.serialization import deserialize_message

        try:
            return convert(deserialize_message(raw, msg_type))
        except Exception as err:  # rclpy raises plain RuntimeError/TypeError on bad payloads
            raise WireError(f"rclpy could not deserialize it either: {err}") from err


def finite(values: Iterable[float]) -> bool:
    """True if every value is a finite number."""
    return all(math.isfinite(v) for v in values)


class RawIntake:
    """Raw (CDR) readers of several topics on one node, emptied in batches by `take_all`
    instead of one executor callback per message.

    rclpy's executors hand each message to Python separately: in the recorder, which reads 7
    messages a step at 1 kHz, that dispatch costs ~45 µs a message, more than the MCAP
    write. These readers are rcl subscriptions of the node (in the graph, matched and
    acknowledged like any other, `ros2 topic info` counts them) that no executor sees; the
    owner calls `take_all` from a timer, and each call takes every message that has arrived
    since, in the order the middleware received them. Messages wait in the reader's history
    meanwhile (its `qos` depth)."""

    def __init__(self, node: Any, topics: Sequence[tuple[str, type]], qos: QoSProfile) -> None:
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
        from rclpy.type_support import check_is_valid_msg_type

        self._readers: list[tuple[str, Any, type]] = []
        try:
            for topic, msg_type in topics:
                check_is_valid_msg_type(msg_type)  # loads the type support the reader needs
                with node.handle:
                    handle = _rclpy.Subscription(node.handle, msg_type, topic, qos.get_c_qos_profile())
                self._readers.append((topic, handle, msg_type))
        except BaseException:
            self.destroy()
            raise

    def take_all(self) -> list[tuple[int, str, bytes]]:
        """Every message waiting, as (received time in ns of the system clock, topic, CDR bytes),
        sorted by the time the middleware received it (a stable sort: messages of one topic
        keep their order)."""
        batch: list[tuple[int, str, bytes]] = []
        for topic, handle, msg_type in self._readers:
            take = handle.take_message
            while (got := take(msg_type, True)) is not None:
                data, info = got
                batch.append((info["received_timestamp"], topic, data))
        batch.sort(key=_received)
        return batch

    def destroy(self) -> None:
        for _topic, handle, _msg_type in self._readers:
            handle.destroy_when_not_in_use()
        self._readers = []


def _received(item: tuple[int, str, bytes]) -> int:
    return item[0]
