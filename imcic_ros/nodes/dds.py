"""The middleware side of the nodes: the Fast DDS XML profile they run with, and waiting for
the readers' acknowledgements before a writer goes away."""

from __future__ import annotations

import os
import time
from collections.abc import Callable, MutableMapping, Sequence
from pathlib import Path
from typing import Any

__all__ = ["DDS_PROFILE", "unacknowledged", "use_dds_profile"]

#: The Fast DDS XML profile of the nodes: see the comment in the file.
DDS_PROFILE = Path(__file__).with_name("fastdds_profile.xml")
_PROFILE_VARIABLES = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")


def use_dds_profile(environ: MutableMapping[str, str] = os.environ) -> bool:
    """Point Fast DDS at `DDS_PROFILE` before rclpy.init, unless the user has chosen a profile
    file (either variable): theirs wins. Other middlewares ignore the variable. True if set."""
    if any(environ.get(v) for v in _PROFILE_VARIABLES):
        return False
    environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(DDS_PROFILE)
    return True


def unacknowledged(publishers: Sequence[Any], timeout_s: float, ok: Callable[[], bool]) -> list[Any]:
    """Wait until every reader of each of `publishers` has acknowledged what it was sent, or
    `timeout_s` in all (while `ok()`); return the publishers still waiting. A reader that is
    behind (a recorder on a busy machine, or one whose UDP datagram was dropped and is sent
    again at the writer's next heartbeat) would otherwise lose the tail of the run when the
    writer's process goes away. One deadline for all, in short slices; a publisher whose
    readers have all gone (a killed reader leaves when discovery drops it) is not waited for."""
    from rclpy.duration import Duration

    pending = list(publishers)
    deadline = time.monotonic() + timeout_s
    slice_ = Duration(seconds=0.05)
    while pending and ok() and time.monotonic() < deadline:
        pending = [p for p in pending if p.get_subscription_count() > 0 and not p.wait_for_all_acked(slice_)]
    return pending
