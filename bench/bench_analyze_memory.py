"""Benchmark: the memory and time of `imcic analyze` against the sim time of the bag (target:
RSS <= 300 MB on the bag of an hour, flat against duration). `python -m bench.bench_analyze_memory`
(`--durations 20 120 600 3600`, the default); prints a table; asserts nothing.

The bags are made in-process (`imcic_ros.synthetic_bag`: the 20 s scenario simulated once and
tiled to each duration, written as the recorder writes a lockstep run: every topic, ~8 messages a
step, ~0.95 MB per s of sim time), into `--dir` (default: a temporary folder), and deleted
afterwards unless `--keep`. Each analysis runs in a process of its own (`python -m
imcic_ros.cli analyze BAG --json`, this checkout's sources), its peak RSS from the kernel
(ru_maxrss of the only child of a probe process), its time the wall time of that process.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from imcic_ros.synthetic_bag import simulate_and_write

ROOT = Path(__file__).resolve().parent.parent
TILE_S = 20.0  # the scenario: free motion, impact, rest, slide, retract
#: Runs its arguments as a child and prints "exit code, peak RSS of the child (kB), wall s".
_PROBE = (
    "import resource, subprocess, sys, time; t = time.monotonic(); "
    "r = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE); "
    "sys.stderr.buffer.write(r.stderr[-2000:]); "
    "print(r.returncode, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss, time.monotonic() - t)"
)


def analyze_rss(bag: Path, *extra: str) -> tuple[int, float, float]:
    """(exit code, peak RSS MB, wall s) of `imcic analyze BAG --json` in a process of its own."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep))
    cmd = [sys.executable, "-c", _PROBE, sys.executable, "-m", "imcic_ros.cli", "analyze", str(bag), "--json", *extra]
    out = subprocess.run(cmd, capture_output=True, text=True, env=env, check=True)
    rc, maxrss_kb, seconds = out.stdout.split()
    if int(rc) != 0:
        print(f"imcic analyze {bag} exited {rc}: {out.stderr}", file=sys.stderr)
    return int(rc), int(maxrss_kb) / 1024, float(seconds)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument(
        "--durations",
        type=float,
        nargs="+",
        default=[20.0, 120.0, 600.0, 3600.0],
        help="sim time of each bag, s (rounded to whole 20 s tiles; default 20 120 600 3600)",
    )
    parser.add_argument("--dir", type=Path, default=None, help="where to write the bags (default: a temporary folder)")
    parser.add_argument("--keep", action="store_true", help="keep the bags")
    args = parser.parse_args(argv)
    root = Path(tempfile.mkdtemp(prefix="analyze-rss-", dir=args.dir))
    rows = []
    try:
        for duration in args.durations:
            tiles = max(1, round(duration / TILE_S))
            bag = root / f"bag_{tiles * TILE_S:g}s"
            began = time.monotonic()
            simulate_and_write(bag, TILE_S, tiles=tiles)
            made_s = time.monotonic() - began
            size_mb = sum(f.stat().st_size for f in bag.iterdir()) / 2**20
            rc, rss, seconds = analyze_rss(bag)
            rows.append((tiles * TILE_S, size_mb, made_s, rc, rss, seconds))
            print(
                f"{tiles * TILE_S:g} s: bag {size_mb:.0f} MB (made in {made_s:.0f} s), imcic analyze exit {rc}, "
                f"peak RSS {rss:.0f} MB, {seconds:.1f} s",
                file=sys.stderr,
            )
            if not args.keep:
                shutil.rmtree(bag)
    finally:
        if not args.keep:
            shutil.rmtree(root, ignore_errors=True)
    print("## imcic analyze: peak RSS and time against the bag's sim time (target <= 300 MB at 1 h, flat)")
    print("| sim time s | steps | bag MB | exit | peak RSS MB | wall s | µs per step |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for duration, size_mb, _, rc, rss, seconds in rows:
        steps = round(duration * 1000)
        print(
            f"| {duration:g} | {steps:,} | {size_mb:.0f} | {rc} | {rss:.0f} | {seconds:.1f} | "
            f"{1e6 * seconds / steps:.0f} |"
        )


if __name__ == "__main__":
    main(sys.argv[1:])
