"""Where the executables of imcic_ros are, and how to start them.

`ros2 run imcic_ros NAME` only works where the ament index lists the package AND its prefix
holds `lib/imcic_ros/NAME` (a colcon install). A `pip install .` into an environment that
has `ros2` (a sourced ROS 2 plus a venv, or ros2cli next to the PyPI wheels) registers the
package in the index too, but its executables are console scripts in `bin/`: `ros2 run`
answers "No executable found" there. So: `ros2 run` where both hold, else the installed file
itself (`lib/imcic_ros/NAME` of a colcon install without `ros2` on PATH, or the console
script next to this interpreter). `how_started` says which, for the run's log, and
`node_environment` gives the environment the nodes of a run start in.
"""

from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

from imcic_ros.errors import ExecutableNotFoundError

__all__ = ["PACKAGE", "how_started", "node_command", "node_environment"]

PACKAGE = "imcic_ros"


def _package_prefix() -> tuple[Path | None, str]:
    """(the ament prefix of imcic_ros or None, why not)."""
    try:
        from ament_index_python.packages import get_package_prefix

        return Path(get_package_prefix(PACKAGE)), ""
    except (ImportError, LookupError, OSError, ValueError) as err:
        return None, f"the ament index ({type(err).__name__}: {err})"


def node_command(name: str) -> list[str]:
    """The command that runs executable `name` of imcic_ros (see the module docstring)."""
    looked: list[str] = []
    prefix, why = _package_prefix()
    if prefix is None:
        looked.append(why)
    else:
        candidate = prefix / "lib" / PACKAGE / name
        if _executable(candidate):
            return ["ros2", "run", PACKAGE, name] if shutil.which("ros2") else [str(candidate)]
        looked.append(str(candidate))
    candidate = Path(sys.executable).parent / name
    if _executable(candidate):
        return [str(candidate)]
    looked.append(str(candidate))
    raise ExecutableNotFoundError(
        f"cannot find the executable {name!r} of {PACKAGE}: no file at "
        + " or ".join(looked)
        + "; install the package (`make venv`, `pip install .`, or `colcon build` and source install/setup.bash)"
    )


def how_started(cmd: list[str]) -> str:
    """One line for a run's log: which of the three ways `cmd` (from node_command) is."""
    if cmd[:2] == ["ros2", "run"]:
        return f"started with `ros2 run` ({shutil.which('ros2')}): the ament index lists lib/{PACKAGE}/{cmd[3]}"
    if Path(cmd[0]).parent.name == PACKAGE and Path(cmd[0]).parent.parent.name == "lib":
        return f"started as {cmd[0]} (a colcon install; no `ros2` on PATH)"
    return f"started as the console script {cmd[0]} (a pip install: `ros2 run` would find no executable)"


def node_environment(domain: int, logs: Path) -> dict[str, str]:
    """The environment of a run's node processes: this one's, on ROS_DOMAIN_ID `domain` with
    localhost discovery, ROS's own logs under `logs`/ros, unbuffered output."""
    env = dict(os.environ)
    env.pop("ROS_LOCALHOST_ONLY", None)  # deprecated in Jazzy, conflicts with the range
    env.setdefault("AMENT_PREFIX_PATH", sys.prefix)
    env.update(
        ROS_DOMAIN_ID=str(domain),
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
        ROS_LOG_DIR=str(logs / "ros"),
        PYTHONUNBUFFERED="1",
    )
    return env


def _executable(path: Path) -> bool:
    return path.is_file() and os.access(path, os.X_OK)
