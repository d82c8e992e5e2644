"""Run every benchmark in bench/ and print their figures (`make bench`)."""

from __future__ import annotations

import runpy
import sys
from pathlib import Path

BENCHES = ["bench_offline.py", "bench_ros.py", "bench_bag.py"]

if __name__ == "__main__":
    here = Path(__file__).resolve().parent
    sys.path.insert(0, str(here.parent))
    for name in BENCHES:
        print(f"\n# {name}\n", flush=True)
        runpy.run_path(str(here / name), run_name="__main__")
