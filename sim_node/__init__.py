"""sim_node: the simulator node, the simulated arm of imcic_ros.sim (the plant's truth) behind
ROS 2 topics: its loops, reset, stats, command gate, messages and markers; and the in-process
runner compiled (compiled.py, with core's kernels compiled by jit.py)."""

from __future__ import annotations
