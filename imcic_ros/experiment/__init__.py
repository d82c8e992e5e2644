"""Experiments through the real nodes, as a user's script runs them (`run_experiment`), one
module per job: finding the executables (`executables`), their command lines (`arguments`),
a ROS_DOMAIN_ID of their own (`domains`), the processes (`processes`), the changes applied
while they run (`changes`), the runner's own node (`monitor`), following a run as sim time
passes (`follow`), its recording and the check of its bag (`recording`), the checks of the
values (`checks`), many runs through one set of nodes (`session`), one run (`run`: a one-run
session) and what a run leaves (`result`)."""

from __future__ import annotations

from imcic_ros.errors import ExecutableNotFoundError, RunError
from imcic_ros.experiment.arguments import format_value, ros_arguments
from imcic_ros.experiment.changes import AppliedChange, Change, ChangeRefusedError
from imcic_ros.experiment.domains import DOMAIN_IDS, reserved_domain, user_domain_id
from imcic_ros.experiment.executables import node_command
from imcic_ros.experiment.processes import group_alive
from imcic_ros.experiment.result import RunResult
from imcic_ros.experiment.run import run_experiment
from imcic_ros.experiment.session import Session

__all__ = [
    "DOMAIN_IDS",
    "AppliedChange",
    "Change",
    "ChangeRefusedError",
    "ExecutableNotFoundError",
    "RunError",
    "RunResult",
    "Session",
    "format_value",
    "group_alive",
    "node_command",
    "reserved_domain",
    "ros_arguments",
    "run_experiment",
    "user_domain_id",
]
