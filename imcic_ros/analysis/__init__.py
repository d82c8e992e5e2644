"""Reports of runs: the phases and contact (`phases`), σ per phase and the report
figures of docs/interface.md (`report`), their tables (`tables`), plots (`plots`) and videos
(`animate`), from `Samples` (imcic_ros.core.samples)."""

from __future__ import annotations

from imcic_ros.analysis.phases import (
    DEFAULT_TASK_WINDOWS,
    PHASES,
    TaskWindows,
    contact_intervals,
    contact_threshold_from,
    default_contact_threshold,
    phase_intervals,
    task_windows,
    task_windows_from,
)
from imcic_ros.analysis.report import ByPhase, PhaseStats, Report, analyze
from imcic_ros.core.samples import Samples

__all__ = [
    "DEFAULT_TASK_WINDOWS",
    "PHASES",
    "ByPhase",
    "PhaseStats",
    "Report",
    "Samples",
    "TaskWindows",
    "analyze",
    "contact_intervals",
    "contact_threshold_from",
    "default_contact_threshold",
    "phase_intervals",
    "task_windows",
    "task_windows_from",
]
