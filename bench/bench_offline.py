"""Benchmark: the in-process runner and `imcic paper --offline`.

Targets: a 20 s run in <= 1 s (20x real time) per law; the whole offline
reproduction (14 runs, with figures) in under a minute on a 2-core machine.
Prints figures; asserts nothing.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from imcic_ros.core.laws import LAWS
from imcic_ros.sim.simulation import simulate


def runner(repeats: int = 3) -> dict[str, float]:
    simulate({"law": "imc_tde"}, {}, duration=0.05)  # compile the plant (numba cache) once
    out = {}
    for law in LAWS:
        times = []
        for _ in range(repeats):
            start = time.perf_counter()
            simulate({"law": law}, {})
            times.append(time.perf_counter() - start)
        out[law] = statistics.median(times)
    return out


def paper_offline() -> float:
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        subprocess.run(
            [sys.executable, "-m", "imcic_ros.cli", "paper", "--offline", "--quiet", "--out", str(Path(tmp) / "r")],
            check=True,
            stdout=subprocess.DEVNULL,
        )
        return time.perf_counter() - start


def main() -> None:
    print("## in-process runner, 20 s scenario (median of 3)")
    print("| law | wall time s | x real time |")
    print("| --- | --- | --- |")
    for law, t in runner().items():
        print(f"| {law} | {t:.2f} | {20.0 / t:.1f} |")
    t = paper_offline()
    print(f"\n`imcic paper --offline` (14 runs, 2 processes, figures): {t:.1f} s")


if __name__ == "__main__":
    main()
