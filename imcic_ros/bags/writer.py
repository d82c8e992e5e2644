"""Writing runs as rosbag2 bags (metadata.yaml + one MCAP file), and what a run holds.

The bag is written with rosbags (`version=9`, MCAP storage, the ROS 2 Jazzy typestore) from the
raw CDR bytes the recorder receives: nothing is deserialised on the way in. A writer that
is never closed (SIGKILL) leaves an MCAP file without summary and no metadata.yaml; so that
such a bag loses at most its last moments, `flush` closes the pending chunk and hands it to
the operating system, and the recorder calls it every `flush_period`. `imcic_ros.bags.recovery`
recovers such a bag on reading.
"""

from __future__ import annotations

import zlib
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from types import MappingProxyType
from typing import Any

from rosbags.interfaces import Connection, Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from imcic_ros.errors import ImcicError
from imcic_ros.interface import GROUND_TRUTH, JOINT_STATES, RECORDED_TOPICS, REFERENCE, WRENCH, namespace_of, qualified

__all__ = [
    "CHECKSUM_KEY",
    "GROUND_TRUTH_TOPIC",
    "RUN_NAMES",
    "RUN_TOPICS",
    "TOPICS",
    "BagWriter",
    "RecordingError",
    "file_checksum",
    "ground_truth_topic",
    "qos_of",
    "run_namespaces",
    "run_topics",
    "topic_type",
    "typestore",
]

#: The topics a run cannot be analysed without, relative: a run under the namespace /arm2 has
#: them as /arm2/joint_states ... (`run_topics`). The others are recorded when published and
#: used when present (the ground truth gives sigma_true); a bag without them still analyses.
RUN_NAMES = (JOINT_STATES, WRENCH, REFERENCE)


def run_topics(namespace: str = "") -> tuple[str, ...]:
    """RUN_NAMES as the absolute topics of a run in `namespace` ("" for the root)."""
    return tuple(qualified(namespace, name) for name in RUN_NAMES)


def ground_truth_topic(namespace: str = "") -> str:
    """The simulator's truth before the sensor chain (position = q, velocity = q̇,
    effort = F_e [x, y]) of a run in `namespace`."""
    return qualified(namespace, GROUND_TRUTH)


#: A run in the root namespace: its ground truth and the topics it cannot be analysed without.
GROUND_TRUTH_TOPIC = ground_truth_topic()
RUN_TOPICS = run_topics()

#: topic → type of a run in the root namespace: every topic of docs/interface.md, plus the
#: parameter events and the log (`topic_type` answers for any namespace).
TOPICS: Mapping[str, str] = MappingProxyType({qualified("", name): t for name, t in RECORDED_TOPICS.items()})


def topic_type(topic: str) -> str | None:
    """The message type of a recordable `topic`, relative or absolute, in any namespace
    ("/arm2/joint_states" is a JointState; /parameter_events and /rosout only at the root),
    or None if it is none of RECORDED_TOPICS."""
    for name, msgtype in RECORDED_TOPICS.items():
        if name.startswith("/"):
            if topic == name:
                return msgtype
        elif topic == name or namespace_of(topic, name) is not None:
            return msgtype
    return None


def run_namespaces(topics: Iterable[str]) -> list[str]:
    """The namespaces ("" for the root) in which any of `topics` is one of RUN_NAMES, sorted."""
    found = {namespace_of(topic, name) for topic in topics for name in RUN_NAMES}
    return sorted(ns for ns in found if ns is not None)


#: metadata.yaml custom_data key: "CRC-32 (hex) size" of the bag's MCAP file as it was closed.
#: rosbags writes its chunks without CRCs, so without it a flipped bit on the disk or in a copy
#: reads back as another number and changes a figure without a word (checked by
#: test/faults/test_fuzz_bags.py); the reader checks it (bags.recovery.open_bag).
CHECKSUM_KEY = "imcic.mcap_crc32"


def file_checksum(path: Path) -> str:
    """ "CRC-32 (8 hex digits) size (bytes)" of the file at `path` (~1 GB/s)."""
    crc, size = 0, 0
    with Path(path).open("rb") as f:
        while block := f.read(1 << 20):
            crc, size = zlib.crc32(block, crc), size + len(block)
    return f"{crc:08x} {size}"


def _seal(bag: Path) -> None:
    """Add CHECKSUM_KEY for the bag's MCAP file to its metadata.yaml."""
    import yaml

    meta_path = bag / "metadata.yaml"
    meta = yaml.safe_load(meta_path.read_text())
    info = meta["rosbag2_bagfile_information"]
    (name,) = info["relative_file_paths"]
    info["custom_data"] = {**(info.get("custom_data") or {}), CHECKSUM_KEY: file_checksum(bag / name)}
    tmp = meta_path.with_suffix(".yaml.tmp")
    tmp.write_text(yaml.safe_dump(meta, sort_keys=False))
    tmp.replace(meta_path)


class RecordingError(ImcicError):
    """A bag that cannot be written (its folder exists, an unknown topic, ...)."""


def typestore() -> Any:
    """The ROS 2 Jazzy message types (rosbags' `Stores.LATEST` is not Jazzy)."""
    return get_typestore(Stores.ROS2_JAZZY)


def _time(d: Any) -> QosTime:
    ns = int(getattr(d, "nanoseconds", 0))
    return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)


def qos_of(profile: Any) -> Qos:
    """rosbags' Qos of an rclpy QoSProfile (what a publisher offered)."""
    return Qos(
        history=QosHistory(int(profile.history)),
        depth=int(profile.depth),
        reliability=QosReliability(int(profile.reliability)),
        durability=QosDurability(int(profile.durability)),
        deadline=_time(profile.deadline),
        lifespan=_time(profile.lifespan),
        liveliness=QosLiveliness(int(profile.liveliness)),
        liveliness_lease_duration=_time(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


class BagWriter:
    """A rosbag2 MCAP bag being written: connections on first use, raw CDR messages."""

    def __init__(self, path: Path) -> None:
        path = Path(path)
        if path.exists():
            raise RecordingError(f"{path} exists already: a recording never overwrites a run")
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self.types = typestore()
        self._writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self._connections: dict[str, Connection] = {}
        self.counts: dict[str, int] = {}

    def has(self, topic: str) -> bool:
        return topic in self._connections

    def add(self, topic: str, msgtype: str, offered: Sequence[Qos] = ()) -> None:
        """Register `topic` with the QoS its publishers offered."""
        self._connections[topic] = self._writer.add_connection(
            topic, msgtype, typestore=self.types, offered_qos_profiles=list(offered)
        )
        self.counts[topic] = 0

    def write(self, topic: str, t_ns: int, data: bytes) -> None:
        """One message: its CDR bytes, logged at t_ns."""
        self._writer.write(self._connections[topic], t_ns, data)
        self.counts[topic] += 1

    def flush(self) -> None:
        """Close the pending MCAP chunk and push it to the operating system.

        rosbags closes a chunk only at 1 MiB (about 1.5 s of a 1 kHz run) and has no public
        flush; this reaches into its MCAP storage writer, and degrades to a plain file flush
        if that ever changes."""
        storage: Any = getattr(self._writer, "storage", None)
        chunk = getattr(storage, "chunk", None)
        if chunk is not None and hasattr(storage, "close_chunk") and chunk.bio.tell() > 0:
            storage.close_chunk()
        bio = getattr(storage, "bio", None)
        if bio is not None:
            bio.flush()

    def close(self, custom: Mapping[str, str] | None = None) -> None:
        """Write the summary, the footer and metadata.yaml, with the MCAP file's checksum."""
        for key, value in (custom or {}).items():
            self._writer.set_custom_data(key, value)
        self._writer.close()
        _seal(self.path)
