"""Run every benchmark in bench/ and print their figures (`make bench`, not in CI: with the soak at
its defaults, 10 min of realtime and 3.6 M lockstep steps, it takes hours); one alone:
`python -m bench.bench_ros` from the checkout, e.g. `python -m bench.bench_soak --minutes 1
--steps 200000` for the short soak."""

from __future__ import annotations

import runpy
import sys
from pathlib import Path

BENCHES = [
    "bench.bench_offline",
    "bench.bench_urdf_plant",
    "bench.bench_ros",
    "bench.bench_bag",
    "bench.bench_session",
    "bench.bench_cpu",
    "bench.bench_composed",
    "bench.bench_sweep",
    "bench.bench_soak",
]

if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    for name in BENCHES:
        print(f"\n# {name}\n", flush=True)
        runpy.run_module(name, run_name="__main__")
