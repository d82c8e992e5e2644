"""The paper's experiments 1 and 2 (docs/scenario.md) under a named profile, their reports and
the results folder.

definitions  the experiments (`Experiment`, `experiments`) and the paper's own figures
offline      the runs in-process, without ROS (`run_in_process`, `run_offline`)
ros          the runs through the real nodes, one recorded bag each (`run_ros`)
results      paper.json, paper.md and the figures (`write_results`, `write_json`, `read_json`)
"""

from __future__ import annotations

from imcic_ros.paper.definitions import PAPER_FIGURES, Experiment, experiments
from imcic_ros.paper.offline import run_in_process, run_offline
from imcic_ros.paper.results import markdown, read_json, write_json, write_results
from imcic_ros.paper.ros import LOCKSTEP_COMMAND_TIMEOUT_S, run_ros

__all__ = [
    "LOCKSTEP_COMMAND_TIMEOUT_S",
    "PAPER_FIGURES",
    "Experiment",
    "experiments",
    "markdown",
    "read_json",
    "run_in_process",
    "run_offline",
    "run_ros",
    "write_json",
    "write_results",
]
