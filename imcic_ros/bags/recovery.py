"""Opening a bag, and recovering one whose recorder was killed.

A bag whose recorder was killed has no metadata.yaml and an MCAP file without summary:
`open_bag` reads its records up to the break with the mcap stream reader and writes a complete
bag in its place with rosbags (the broken file is kept beside it as `*.mcap.truncated`), and
says so; a SIGKILLed recorder thus loses at most its last `flush_period`.
"""

from __future__ import annotations

import shutil
import struct
import tempfile
from pathlib import Path
from typing import Any

from imcic_ros.bags.writer import CHECKSUM_KEY, file_checksum, typestore
from imcic_ros.errors import AnalysisError

__all__ = ["BagError", "open_bag", "recover"]


class BagError(AnalysisError):
    """A path that is not a readable run: missing, empty, foreign, broken beyond recovery."""


def recover(path: Path) -> int:
    """Rebuild the bag folder `path` from its truncated MCAP file; returns the messages kept."""
    from mcap.exceptions import McapError
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader
    from rosbags.rosbag2 import StoragePlugin, Writer

    mcaps = sorted(path.glob("*.mcap"))
    if not mcaps:
        raise BagError(f"no rosbag2 bag at {path}: neither metadata.yaml nor an .mcap file")
    source = mcaps[0]
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str]] = {}
    messages: list[tuple[int, int, bytes]] = []
    with source.open("rb") as f:
        try:
            for record in StreamReader(f, skip_magic=False, emit_chunks=False).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record.name
                elif isinstance(record, Channel):
                    channels[record.id] = (record.topic, schemas.get(record.schema_id, ""))
                elif isinstance(record, Message) and record.channel_id in channels:
                    messages.append((record.channel_id, record.log_time, bytes(record.data)))
        except (McapError, EOFError, ValueError, OSError, struct.error):
            # The break where the writer was killed or its disk filled up (a record cut short
            # anywhere, also inside its length fields): keep what came before it.
            pass
    if not channels:
        raise BagError(f"{source} holds no readable channel: it cannot be recovered")
    with tempfile.TemporaryDirectory(dir=path.parent) as tmp:
        rebuilt = Path(tmp) / path.name
        writer = Writer(rebuilt, version=9, storage_plugin=StoragePlugin.MCAP)
        writer.open()
        store = typestore()
        conns = {
            cid: writer.add_connection(topic, msgtype, typestore=store) for cid, (topic, msgtype) in channels.items()
        }
        for cid, t, data in sorted(messages, key=lambda m: m[1]):
            writer.write(conns[cid], t, data)
        writer.set_custom_data("imcic.recovered", f"{len(messages)} messages from {source.name}")
        writer.close()
        source.rename(source.with_name(source.name + ".truncated"))
        for item in rebuilt.iterdir():
            shutil.move(str(item), path / item.name)
    return len(messages)


def open_bag(path: Path | str) -> tuple[Path, str | None]:
    """(bag folder, note): the note says when the bag had to be recovered."""
    path = Path(path)
    if path.is_file() and path.suffix == ".mcap":
        path = path.parent
    if not path.is_dir():
        raise BagError(f"no rosbag2 bag at {path}: no such folder")
    if (path / "metadata.yaml").is_file():
        _verify(path)
        return path, None
    kept = recover(path)
    return path, f"recovered {path}: its recorder did not close it (killed?); kept {kept} messages"


def _verify(path: Path) -> None:
    """The bag's MCAP file against the checksum recorded when it was closed (writer.CHECKSUM_KEY;
    bags written without one are taken as they are); BagError if it was changed since."""
    import yaml

    try:
        info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        recorded = (info.get("custom_data") or {}).get(CHECKSUM_KEY)
        names = list(info["relative_file_paths"])
    except (yaml.YAMLError, TypeError, KeyError, AttributeError, UnicodeDecodeError) as err:
        raise BagError(f"{path / 'metadata.yaml'} is not a rosbag2 metadata file: {err!r}") from err
    _same_topics(path, info, names)
    if recorded is None:
        return
    if len(names) != 1 or not (path / str(names[0])).is_file():
        raise BagError(f"{path}: metadata.yaml names {names}, not the one MCAP file of a run")
    actual = file_checksum(path / str(names[0]))
    if actual != recorded:
        raise BagError(
            f"{path / str(names[0])} has changed since it was recorded (CRC-32 and size {actual}, recorded "
            f"{recorded}): the file is damaged (a disk, a copy) and its figures cannot be trusted"
        )


def _same_topics(path: Path, info: dict[str, Any], names: list[Any]) -> None:
    """BagError unless metadata.yaml lists the topics (name and type) that the MCAP files' own
    channels have: a reader takes the topics from metadata.yaml, so a damaged name there would
    hide that topic's messages (the ground truth, say) without a word. An MCAP without its
    summary section is not compared (rosbags reads such a file as it can)."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    try:
        listed = {
            (str(t["topic_metadata"]["name"]), str(t["topic_metadata"]["type"]))
            for t in info.get("topics_with_message_count") or []
        }
    except (TypeError, KeyError) as err:
        raise BagError(f"{path / 'metadata.yaml'} lists its topics in no form rosbag2 writes: {err!r}") from err
    held: set[tuple[str, str]] = set()
    for name in names:
        try:
            with (path / str(name)).open("rb") as f:
                summary = make_reader(f).get_summary()
        except (OSError, McapError, ValueError, struct.error):
            return  # the checksum, or the reader, says what is wrong with the file itself
        if summary is None:
            return
        schemas = {sid: schema.name for sid, schema in summary.schemas.items()}
        held |= {(ch.topic, schemas.get(ch.schema_id, "")) for ch in summary.channels.values()}
    if listed != held:
        only_meta = ", ".join(f"{t} ({m})" for t, m in sorted(listed - held)) or "none"
        only_mcap = ", ".join(f"{t} ({m})" for t, m in sorted(held - listed)) or "none"
        raise BagError(
            f"{path / 'metadata.yaml'} does not list the topics of the bag's MCAP file: listed there only "
            f"{only_meta}; in the MCAP only {only_mcap}. metadata.yaml is damaged (move it away and the "
            "bag is rebuilt from the MCAP file at the next read)"
        )
