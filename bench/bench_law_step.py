"""Benchmark: the per-step cost of each law's `update` in Python, as the controller node calls it.

Each law (and the proposed law's three estimators) is run in process for 6 s of the paper's
task under the `realistic` profile, then its `update` is timed with timeit at the last state
and its reference: `--repeats` repeats of `--number` calls; prints µs per call, min / median /
max over the repeats. Asserts nothing.

    python -m bench.bench_law_step [--repeats 15] [--number 5000]
"""

from __future__ import annotations

import argparse
import functools
import statistics
import timeit

from imcic_ros.core.profiles import profile
from imcic_ros.sim.simulation import simulate

REAL = profile("realistic")
CASES = {
    "db_ic": {"law": "db_ic"},
    "pb_ic": {"law": "pb_ic"},
    "im_ic": {"law": "im_ic"},
    "imc_tde (paper)": {"law": "imc_tde", "tde.estimator": "paper", "tde.mbar": [2.485, 2.485]},
    "imc_tde (delay_aware)": {"law": "imc_tde", "tde.estimator": "delay_aware"},
    "imc_tde (observer)": {"law": "imc_tde", **REAL.variants["imc_tde_observer"]},
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--number", type=int, default=5000)
    args = parser.parse_args()
    print(f"## a law's `update` per call, µs: min / median / max of {args.repeats} × {args.number} calls\n")
    print("| law | µs per call |")
    print("| --- | --- |")
    for name, values in CASES.items():
        run = simulate({**REAL.controller, **values}, dict(REAL.sim), 6.0)
        ctl = run.controller
        law, state = ctl.law, ctl.prev_state
        assert state is not None
        ref = ctl.reference(state.t)
        step = functools.partial(law.update, state, ref)
        times = [t / args.number * 1e6 for t in timeit.repeat(step, number=args.number, repeat=args.repeats)]
        print(f"| {name} | {min(times):.2f} / {statistics.median(times):.2f} / {max(times):.2f} |")


if __name__ == "__main__":
    main()
