"""sim_node: the simulated two-link arm against a stiff wall (the plant's truth)."""

from __future__ import annotations
