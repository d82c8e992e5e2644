"""Where each node's console script starts (setup.py CONSOLE_SCRIPTS; `ros2 run imcic_ros NAME`
runs the same scripts).

A node spends its first 1-2 s importing rclpy, numpy and numba; a Ctrl-C there would be a
KeyboardInterrupt traceback and exit code -2, and a SIGTERM would kill it outright, where the
same signal a moment later is a quiet stop with exit code 0 (run_node). Raising KeyboardInterrupt in the middle of those
imports is no way out: numpy turns one that lands in its C extensions' import into an
ImportError and a page of advice. So this module imports nothing heavy, and until run_node
takes the signals over (just before rclpy.init, when there is first something to shut down)
SIGINT and SIGTERM end the process at once, quietly, with exit code 0: there is nothing to
clean up yet, no context, no node, no file.
"""

from __future__ import annotations

import importlib
import os
import signal
from types import FrameType


def _quit(signum: int, frame: FrameType | None) -> None:
    os._exit(0)


def _start(module: str) -> int:
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _quit)
    try:
        return int(importlib.import_module(module).main())
    except KeyboardInterrupt:  # a signal in the node's last moments, after its own handling
        return 0


def sim_node() -> int:
    return _start("sim_node.node")


def controller_node() -> int:
    return _start("imcic_ros.nodes.controller_node")


def recorder_node() -> int:
    return _start("imcic_ros.bags.recorder_node")


def composed_nodes() -> int:
    return _start("imcic_ros.composed")
