"""A ROS_DOMAIN_ID of a run's own, so that parallel runs and tests on one machine never mix.

The reservation is upstream's: `domain_coordinator` (ros-jazzy-domain-coordinator, the one
ROS 2's own launch tests use) holds TCP port 32768 + id open for as long as the id is in use,
at the machine-wide scope where DDS ports would collide, and the port closes with the process,
so a crash leaves nothing stale. An id the user gives (the `domain_id` argument, or
ROS_DOMAIN_ID in the environment of `imcic run`) is used as it is.
"""

from __future__ import annotations

import contextlib
import os
import random
from collections.abc import Iterator

import domain_coordinator

from imcic_ros.errors import ParameterError, RunError

__all__ = ["DOMAIN_IDS", "environ", "reserved_domain", "user_domain_id"]

#: The ids domain_coordinator hands out (1-100; valid ROS_DOMAIN_IDs on Linux are 0-101).
DOMAIN_IDS = range(1, 101)


class _RandomStart:
    """domain_coordinator's selector, from a random id: parallel runs then rarely try the
    same ids one after the other."""

    def __init__(self) -> None:
        self._value = random.randrange(len(DOMAIN_IDS))

    def __call__(self) -> int:
        self._value += 1
        return DOMAIN_IDS[self._value % len(DOMAIN_IDS)]


def _check(domain_id: object) -> int:
    if isinstance(domain_id, bool) or not isinstance(domain_id, int) or not 0 <= domain_id <= 232:
        raise ParameterError(f"domain_id must be an integer in [0, 232] (0-101 on Linux), got {domain_id!r}")
    return domain_id


def user_domain_id(environ: os._Environ[str] | dict[str, str] = os.environ) -> int | None:
    """The ROS_DOMAIN_ID the user set in `environ`, or None; ParameterError if it is not an id."""
    text = environ.get("ROS_DOMAIN_ID", "").strip()
    if not text:
        return None
    try:
        return _check(int(text))
    except ValueError:
        raise ParameterError(f"ROS_DOMAIN_ID = {text!r} is not an integer in [0, 232]") from None


@contextlib.contextmanager
def reserved_domain(domain_id: int | None) -> Iterator[int]:
    """`domain_id` as it is, or a free id reserved (by domain_coordinator) for the block."""
    if domain_id is not None:
        yield _check(domain_id)
        return
    # Entered and left by hand: domain_coordinator.domain_id() yields inside a try that
    # catches OSError, so an OSError raised in the block would make it yield again.
    reservation = domain_coordinator.domain_id(_RandomStart())
    try:
        domain = int(reservation.__enter__())
    except RuntimeError as err:
        raise RunError(f"no free ROS_DOMAIN_ID: {err}") from err
    try:
        yield domain
    finally:
        reservation.__exit__(None, None, None)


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
