"""Run every benchmark in bench/ and print their figures (`make bench`); one alone:
`python -m bench.bench_ros` from the checkout."""

from __future__ import annotations

import runpy
import sys
from pathlib import Path

BENCHES = ["bench.bench_offline", "bench.bench_ros", "bench.bench_bag", "bench.bench_session", "bench.bench_sweep"]

if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    for name in BENCHES:
        print(f"\n# {name}\n", flush=True)
        runpy.run_module(name, run_name="__main__")
