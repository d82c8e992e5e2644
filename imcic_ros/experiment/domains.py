"""A ROS_DOMAIN_ID of a run's own, locked machine-wide, so that parallel runs never mix."""

from __future__ import annotations

import contextlib
import fcntl
import itertools
import os
import time
import zlib
from collections.abc import Iterator
from pathlib import Path

from imcic_ros.errors import ParameterError, RunError

__all__ = ["DOMAIN_IDS", "DOMAIN_LOCK_DIR", "acquire_domain_id", "environ", "reserved_domain"]

#: Valid ROS_DOMAIN_IDs on Linux are 0-101 (UDP port limits); 0 is everybody's default.
DOMAIN_IDS = range(1, 102)
#: Where the machine-wide domain locks live (the same folder as the tests' ros_env fixture).
DOMAIN_LOCK_DIR = Path(os.environ.get("IMCIC_DOMAIN_LOCK_DIR", "/tmp/ros-domain-id-locks"))


_counter = itertools.count()


def acquire_domain_id(timeout: float = 60.0) -> tuple[int, int]:
    """Lock a free ROS_DOMAIN_ID machine-wide; return (domain_id, lock_fd). Closing the fd
    frees it; flock() locks die with the process, so a crash leaves nothing stale."""
    DOMAIN_LOCK_DIR.mkdir(parents=True, exist_ok=True)
    with contextlib.suppress(OSError):
        DOMAIN_LOCK_DIR.chmod(0o1777)
    start = zlib.crc32(f"{os.getpid()}:{time.time_ns()}:{next(_counter)}".encode())
    deadline = time.monotonic() + timeout
    while True:
        for i in range(len(DOMAIN_IDS)):
            domain = DOMAIN_IDS[(start + i) % len(DOMAIN_IDS)]
            fd = os.open(DOMAIN_LOCK_DIR / f"domain-{domain}.lock", os.O_CREAT | os.O_RDWR, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                return domain, fd
            except BlockingIOError:
                os.close(fd)
        if time.monotonic() > deadline:
            raise RunError(f"no free ROS_DOMAIN_ID in {DOMAIN_LOCK_DIR} after {timeout:g} s")
        time.sleep(0.5)


@contextlib.contextmanager
def reserved_domain(domain_id: int | None) -> Iterator[int]:
    if domain_id is not None:
        if isinstance(domain_id, bool) or not isinstance(domain_id, int) or not 0 <= domain_id <= 232:
            raise ParameterError(f"domain_id must be an integer in [0, 232] (0-101 on Linux), got {domain_id!r}")
        yield domain_id
        return
    domain, fd = acquire_domain_id()
    try:
        yield domain
    finally:
        os.close(fd)


@contextlib.contextmanager
def environ(**values: str | None) -> Iterator[None]:
    """os.environ with `values` set (None: removed), restored afterwards."""
    saved = {k: os.environ.get(k) for k in values}
    try:
        for k, v in values.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
