"""A fifth law as a user adds one: a ControlLaw subclass and its registry line, nothing else in
the project edited. `register()` runs first in a fresh interpreter, before anything reads the
registry (the parameters, the command line and the tables are made from it at import):
`in_fresh_interpreter` runs a script that does so, and the registry of the tests' own process
is never changed."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import imcic_ros.core.laws as laws
from imcic_ros.core.arm import Pair
from imcic_ros.core.laws import ArmState, ControlLaw, LawConfig
from imcic_ros.core.paramspec import double_array
from imcic_ros.core.trajectory import ReferencePoint

__all__ = ["TaskSpring", "in_fresh_interpreter", "register"]

ROOT = Path(__file__).resolve().parents[1]


class TaskSpring(ControlLaw):
    """τ = Jᵀ (K (x_d − x) + B (ẋ_d − ẋ)): a task-space spring-damper toward the reference."""

    name = "task_spring"
    summary = "a task-space spring-damper (a test of the registry)"
    title = "task spring"
    color = "tab:purple"
    parameters = (
        double_array("task_spring.k", (2000.0, 2000.0), "N/m", "task stiffness K", 0.0, 1e6, True),
        double_array("task_spring.b", (200.0, 200.0), "N·s/m", "task damping B", 0.0, 1e5),
    )

    @classmethod
    def gains_of(cls, config: LawConfig) -> tuple[Pair, Pair]:
        values = cls.parameter_values(config)
        k, b = values["task_spring.k"], values["task_spring.b"]
        return (k[0], k[1]), (b[0], b[1])

    def reset(self, state: ArmState, tau_prev: Pair, prev_state: ArmState | None = None) -> None:
        """Static: nothing to start."""

    def update(self, state: ArmState, ref: ReferencePoint) -> Pair:
        (k0, k1), (b0, b1) = self.gains
        f0 = k0 * (ref.x[0] - state.x[0]) + b0 * (ref.dx[0] - state.dx[0])
        f1 = k1 * (ref.x[1] - state.x[1]) + b1 * (ref.dx[1] - state.dx[1])
        (j00, j01), (j10, j11) = state.jac
        return (j00 * f0 + j10 * f1, j01 * f0 + j11 * f1)


def register() -> None:
    """The registry line: the four laws, then TaskSpring."""
    assert "imcic_ros.core.parameters" not in sys.modules, "the registry must be complete before it is read"
    laws.LAWS = laws.registry(*laws.LAWS.values(), TaskSpring)


def in_fresh_interpreter(script: str, *args: str, timeout: float = 300.0) -> dict[str, Any]:
    """Run `script` (which imports this module and calls `register()` first) in a new Python of
    the project's sources, with `args`; the JSON object its last line of output prints."""
    path = os.pathsep.join([str(ROOT), str(ROOT / "test"), os.environ.get("PYTHONPATH", "")])
    proc = subprocess.run(
        [sys.executable, "-c", script, *args],
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": path},
        cwd=ROOT,
        timeout=timeout,
    )
    assert proc.returncode == 0, proc.stderr
    out: dict[str, Any] = json.loads(proc.stdout.strip().splitlines()[-1])
    return out
