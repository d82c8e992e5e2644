"""Where the executables of imcic_ros are: `ros2 run imcic_ros NAME` where a ROS 2 command line
exists, else the installed file itself."""

from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

from imcic_ros.errors import ExecutableNotFoundError

__all__ = ["PACKAGE", "node_command"]

PACKAGE = "imcic_ros"


def node_command(name: str) -> list[str]:
    """The command that runs executable `name` of imcic_ros: `ros2 run imcic_ros NAME` if `ros2`
    is on PATH, else the installed file itself (`<prefix>/lib/imcic_ros/NAME` of a colcon
    install, found through the ament index, or the console script next to this interpreter)."""
    if shutil.which("ros2"):
        return ["ros2", "run", PACKAGE, name]
    looked: list[str] = []
    try:
        from ament_index_python.packages import get_package_prefix

        prefix = Path(get_package_prefix(PACKAGE))
    except (ImportError, LookupError, OSError, ValueError) as err:
        looked.append(f"the ament index ({type(err).__name__}: {err})")
    else:
        candidate = prefix / "lib" / PACKAGE / name
        if _executable(candidate):
            return [str(candidate)]
        looked.append(str(candidate))
    candidate = Path(sys.executable).parent / name
    if _executable(candidate):
        return [str(candidate)]
    looked.append(str(candidate))
    raise ExecutableNotFoundError(
        f"cannot find the executable {name!r} of {PACKAGE}: no `ros2` on PATH, and no file at "
        + " or ".join(looked)
        + "; install the package (`make venv`, `pip install .`, or `colcon build` and source install/setup.bash)"
    )


def _executable(path: Path) -> bool:
    return path.is_file() and os.access(path, os.X_OK)
