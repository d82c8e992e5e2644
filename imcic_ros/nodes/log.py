"""A node's logging: rclpy's logger without its per-call lookup of the caller (`FastLog`), and
warnings throttled per kind (`ThrottledWarnings`)."""

from __future__ import annotations

import math
import sys
import time
from typing import Any

from rclpy.logging import LoggingSeverity

__all__ = ["FastLog", "ThrottledWarnings"]


class FastLog:
    """A node's logger (`node.get_logger()`) without rclpy's lookup of the caller at every call.

    rclpy's `RcutilsLogger.log` finds its caller with `inspect.getframeinfo`, which reads the
    source file and scans `sys.modules`: in the simulator's process (~850 modules) a first call
    takes tens of ms and each later one ~0.7 ms on a loaded machine, against 0.02 ms for the
    same message handed to rcutils directly. The simulator's lockstep loop says "no command
    ...: stepping with zero torque" in the middle of a controller's stall, where such a call
    holds the loop, which then steps fewer zero-torque steps than the stall lasts.
    The output is the same (rcutils's handler: console, /rosout, log file; the logger's name
    and severity threshold), with the caller's function, file and line from its frame. Falls
    back to the rclpy logger if this rclpy has no `rclpy_logging_rcutils_log`."""

    def __init__(self, logger: Any) -> None:
        from rclpy.impl.implementation_singleton import rclpy_implementation

        self._logger = logger
        self.name = logger.name
        self._emit = getattr(rclpy_implementation, "rclpy_logging_rcutils_log", None)

    def _log(self, severity: LoggingSeverity, message: str) -> None:
        if self._emit is None:
            self._logger.log(message, severity)
            return
        if not self._logger.is_enabled_for(severity):
            return
        frame = sys._getframe(2)  # the caller of debug/info/warning/error
        code = frame.f_code
        self._emit(severity, self.name, message, code.co_name, code.co_filename, frame.f_lineno)

    def debug(self, message: str) -> None:
        self._log(LoggingSeverity.DEBUG, message)

    def info(self, message: str) -> None:
        self._log(LoggingSeverity.INFO, message)

    def warning(self, message: str) -> None:
        self._log(LoggingSeverity.WARN, message)

    def error(self, message: str) -> None:
        self._log(LoggingSeverity.ERROR, message)


class ThrottledWarnings:
    """A node's warnings, each kind (`key`) at most once per `period` s of wall clock: a fault
    that repeats at 1 kHz is said once a second, not a thousand times."""

    def __init__(self, logger: Any, period: float = 1.0) -> None:
        self._logger = logger
        self._period = period
        self._last: dict[str, float] = {}

    def due(self, key: str) -> bool:
        """Would a warning of kind `key` be logged now?"""
        return time.monotonic() - self._last.get(key, -math.inf) >= self._period

    def __call__(self, key: str, text: str) -> None:
        if self.due(key):
            self._last[key] = time.monotonic()
            self._logger.warning(text)
