"""The recorder node's parameters: where to record, what, and how often to hand it to the OS."""

from __future__ import annotations

from imcic_ros.core.paramspec import ParamSpec, double
from imcic_ros.interface import RECORDED_TOPICS

__all__ = ["RECORDER_PARAMS"]

#: Parameters of the recorder node. `topics` default: every topic of docs/interface.md plus the
#: parameter events and the log.
RECORDER_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec(
        name="output",
        kind="string",
        default="",
        unit="-",
        description=(
            "the bag folder to create (must not exist); set while running, the current bag is closed and "
            "the next one started there ('' closes it and records nothing until the next output)"
        ),
    ),
    ParamSpec(
        name="topics",
        kind="string_array",
        default=list(RECORDED_TOPICS),
        unit="-",
        read_only=True,
        description="the topics to record",
    ),
    double(
        name="flush_period",
        default=0.5,
        unit="s",
        minimum=0.01,
        maximum=10.0,
        read_only=True,
        description="wall-clock period of handing the data to the OS: what a SIGKILL can lose at most",
    ),
)
