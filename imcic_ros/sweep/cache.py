"""The results of a sweep's runs on disk, one JSON file per run, named by its configuration's hash.

The key (`Configuration.key`) hashes every parameter of both nodes with `package_salt()`: the
package's version and the contents of the modules a run's result depends on. An interrupted
sweep, a sweep grown by one more value, or the same configuration in another sweep with the same
folder runs only what has no file yet; a change to the maths makes every key new. Each file is
written whole (a temporary file renamed over it), so a killed sweep leaves no half a result.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import imcic_ros
import sim_node

__all__ = ["ResultCache", "package_salt"]

#: The sources a run's result depends on: the maths, the simulated arm, the analysis, the paper's
#: experiments (`paper/`, which the runner builds its runs with) and the runner.
_SOURCES = ("core", "sim", "analysis", "paper", "sweep/run.py")


def package_salt() -> str:
    """`imcic_ros <version> <digest>`: the digest of the files in _SOURCES and of sim_node (the
    runner's compiled loop), as they are now (read anew at each call: a few ms)."""
    root = Path(imcic_ros.__file__).parent
    missing = [name for name in _SOURCES if not (root / name).exists()]
    if missing:  # a source moved or renamed would otherwise leave the key blind to its changes
        raise RuntimeError(f"sweep cache: the sources {missing} of a run's result are not in {root}")
    files = [p for name in _SOURCES for p in sorted((root / name).rglob("*.py")) if (root / name).is_dir()]
    files += [root / name for name in _SOURCES if (root / name).is_file()]
    files += sorted(Path(sim_node.__file__).parent.rglob("*.py"))
    digest = hashlib.sha256()
    for path in files:
        digest.update(path.relative_to(root.parent).as_posix().encode())
        digest.update(path.read_bytes())
    return f"imcic_ros {imcic_ros.__version__} {digest.hexdigest()[:16]}"


class ResultCache:
    """key → the result of a run (a JSON object), under `folder`."""

    def __init__(self, folder: Path) -> None:
        self.folder = Path(folder)

    def _path(self, key: str) -> Path:
        return self.folder / key[:2] / f"{key}.json"

    def __contains__(self, key: object) -> bool:
        return isinstance(key, str) and self._path(key).is_file()

    def get(self, key: str) -> dict[str, Any] | None:
        """The stored result, or None (none yet, or a file that cannot be read)."""
        try:
            result: dict[str, Any] = json.loads(self._path(key).read_text())
        except (OSError, ValueError):
            return None
        return result

    def put(self, key: str, result: dict[str, Any]) -> None:
        path = self._path(key)
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".", suffix=".part")
        try:
            with os.fdopen(fd, "w") as f:
                json.dump(result, f)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise

    def keys(self) -> Iterator[str]:
        """The keys of every stored result."""
        return (p.stem for p in self.folder.glob("*/*.json"))
