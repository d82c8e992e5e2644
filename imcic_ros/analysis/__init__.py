"""Reports of runs: σ per phase and the figures of INTERFACE.md's "Reports" (`report`), their
tables (`tables`) and plots (`plots`), from `Samples` (imcic_ros.core.samples)."""

from __future__ import annotations

from imcic_ros.analysis.report import (
    DEFAULT_TASK_WINDOWS,
    PHASES,
    TaskWindows,
    analyze,
    contact_intervals,
    contact_threshold_from,
    default_contact_threshold,
    phase_intervals,
    task_windows,
    task_windows_from,
)
from imcic_ros.core.samples import Samples

__all__ = [
    "DEFAULT_TASK_WINDOWS",
    "PHASES",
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
