"""What a run through the nodes left behind: `RunResult`, of `run_experiment` and of each run of
a `Session`."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from imcic_ros.experiment.changes import AppliedChange

__all__ = ["RunResult"]


@dataclass
class RunResult:
    """What a run left behind."""

    out: Path  #: the run's folder
    bag: Path | None  #: the rosbag2 folder (out/bag), None without recording
    sim_stats: dict[str, Any]  #: the simulator's counters (its stats_file, out/sim_stats.json)
    returncodes: dict[str, int]  #: exit code per process: "controller", "recorder", "sim"
    log_dir: Path  #: out/logs: NAME.log per process (its command line, then its output), ros/ for ROS's own
    wall_time_s: float  #: from the first process start to the last process gone
    duration: float  #: the simulator's `duration`, s of sim time
    domain_id: int  #: the ROS_DOMAIN_ID the run used
    commands: dict[str, list[str]] = field(default_factory=dict)  #: the command line per process
    applied: list[AppliedChange] = field(default_factory=list)  #: the changes, in the order applied
    namespace: str = ""  #: the namespace the nodes ran under ("" for the root)

    @property
    def ok(self) -> bool:
        """True if every process exited with code 0."""
        return all(rc == 0 for rc in self.returncodes.values())

    def log(self, name: str) -> str:
        """The log of process `name` ("controller", "recorder" or "sim")."""
        return (self.log_dir / f"{name}.log").read_text(errors="replace")
