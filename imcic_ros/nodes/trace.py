"""Wall-clock marks of each step in a node, for the latency budget of the 1 kHz loop
(`python -m bench.bench_ros --budget`): where the time from a published state to the command
that answers it goes, stage by stage.

Off unless the environment names a folder in `IMCIC_STEP_TRACE`; then each node keeps, per
mark, the state's stamp (ns of sim time: the key that joins the nodes' marks) and
CLOCK_MONOTONIC (ns: one clock for every process of the machine), and writes them to
`FOLDER/NODE.npz` when it closes. Off, a mark costs one attribute test.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

__all__ = ["ENV", "StepTrace", "load"]

#: The environment variable that turns the marks on: the folder they are written to.
ENV = "IMCIC_STEP_TRACE"


class StepTrace:
    """Marks of one node: `mark(name, stamp_ns)` while running, `save()` at the end."""

    def __init__(self, node: str, folder: str | None = None) -> None:
        folder = os.environ.get(ENV, "") if folder is None else folder
        self.path = Path(folder) / f"{node.strip('/').replace('/', '_')}.npz" if folder else None
        self.enabled = self.path is not None
        self._marks: dict[str, list[tuple[int, int]]] = {}

    def mark(self, name: str, stamp_ns: int, at_ns: int | None = None) -> None:
        """Mark `name` of the step of state `stamp_ns` now (or at `at_ns`, monotonic ns)."""
        if self.enabled:
            self._marks.setdefault(name, []).append((stamp_ns, time.monotonic_ns() if at_ns is None else at_ns))

    def save(self) -> Path | None:
        """Write the marks (one (n, 2) int64 array per mark name: stamp, monotonic); the path, or
        None when off."""
        if self.path is None:
            return None
        self.path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {name: np.asarray(rows, dtype=np.int64).reshape(-1, 2) for name, rows in self._marks.items()}
        tmp = self.path.with_name(self.path.name + ".tmp.npz")
        np.savez(tmp, **arrays)  # type: ignore[arg-type]
        os.replace(tmp, self.path)
        return self.path


def load(path: Path | str) -> dict[str, dict[int, int]]:
    """The marks of a saved trace: mark name → {stamp ns: monotonic ns} (the first of each
    stamp: a state answered twice keeps its first answer)."""
    out: dict[str, dict[int, int]] = {}
    with np.load(path) as data:
        for name in data.files:
            marks: dict[int, int] = {}
            for stamp, t in data[name].tolist():
                marks.setdefault(int(stamp), int(t))
            out[name] = marks
    return out
