"""Runs as rosbag2 bags, on the file side only (no node, no rclpy): the bag writer
(`writer`), opening and recovery (`recovery`), decoding a run (`reader`), its parameter
timeline and segments (`timeline`), their reports (`analyze`, block by block in `streaming`)
and the plan of a replay (`replay_plan`). The nodes that record and replay bags are in
imcic_ros.nodes.

Reading and analysing a recorded run takes the names exported here:
`from imcic_ros.bags import analyze_bag, read_recording`. Each is imported from its module on
first use: the recorder, which imports `writer`, does not load the analysis (about half a
second of its start-up).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from imcic_ros.bags.analyze import analyze_bag, analyze_segments
    from imcic_ros.bags.reader import Recording, read_recording, segments
    from imcic_ros.bags.recovery import BagError, open_bag, recover

__all__ = [
    "BagError",
    "Recording",
    "analyze_bag",
    "analyze_segments",
    "open_bag",
    "read_recording",
    "recover",
    "segments",
]

#: The module of each name exported here.
_HOMES = {
    "BagError": "recovery",
    "Recording": "reader",
    "analyze_bag": "analyze",
    "analyze_segments": "analyze",
    "open_bag": "recovery",
    "read_recording": "reader",
    "recover": "recovery",
    "segments": "reader",
}


def __getattr__(name: str) -> Any:
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{home}"), name)
