"""The old name of `imcic_ros.experiment` (`from imcic_ros.runner import Change,
run_experiment` in scripts written for earlier versions), kept so that they keep working.
New code imports `imcic_ros.experiment`."""

from __future__ import annotations

from imcic_ros.experiment import *  # noqa: F403
from imcic_ros.experiment import __all__  # noqa: F401
