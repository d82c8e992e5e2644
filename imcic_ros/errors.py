"""The project's own exception classes.

Every error a user can cause (a bad parameter, an unknown law, an unreachable point, an
unstable gain) is raised as one of these, with a message that says what to change.
"""

from __future__ import annotations

__all__ = [
    "AnalysisError",
    "ExecutableNotFoundError",
    "ImcicError",
    "ParameterError",
    "RunError",
    "SimulationError",
    "SweepError",
    "UnknownLawError",
    "UnstableGainError",
    "WorkspaceError",
]


class ImcicError(Exception):
    """Base class of every error raised by imcic_ros."""


class ParameterError(ImcicError, ValueError):
    """A parameter value is of the wrong type, length or range."""


class UnknownLawError(ParameterError):
    """A `law` name that is not in the registry."""


class UnstableGainError(ParameterError):
    """A gain for which the closed loop cannot be stable."""


class WorkspaceError(ImcicError, ValueError):
    """A Cartesian point that the arm cannot reach."""


class AnalysisError(ImcicError):
    """Recorded data that cannot be analysed (missing signals, too short, no contact ...)."""


class RunError(ImcicError):
    """An experiment could not start, or did not run to its end as it should."""


class SimulationError(ImcicError):
    """A simulated arm whose integration left the finite numbers: the step is refused and the
    state kept as it was, never integrated on as NaN."""


class ExecutableNotFoundError(RunError):
    """A node executable of imcic_ros is not installed where ROS 2 or pip put it."""


class SweepError(ImcicError):
    """A sweep that cannot run: a grid file or `--set` axis that is no sweep, a cluster that
    cannot be reached or whose workers run another version of the package."""
