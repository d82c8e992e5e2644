"""Run one experiment through the real ROS 2 nodes and look at the result.

The proposed law (imc_tde) runs for 12 s of sim time; at t = 2 s the "unknown" 6 kg payload
is put at the tip, and at t = 8 s the controller switches to PB-IC. The run is recorded
into a rosbag2 bag.

    python examples/run_experiment.py [OUT_FOLDER]

Run it with AMENT_PREFIX_PATH set to your ROS 2 prefix (`AMENT_PREFIX_PATH=.venv` in a
checkout with `make venv`). Every run needs a folder of its own: the bag must not exist yet.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from imcic_ros.experiment import Change, run_experiment

# Where the run goes: OUT/bag (the bag), OUT/logs/*.log, OUT/sim_stats.json.
out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path("runs") / time.strftime("example-%Y%m%d-%H%M%S")

result = run_experiment(
    out,
    # Start-up parameters of /imcic_controller and /imcic_sim (names as in `imcic params`).
    controller={"law": "imc_tde"},
    sim={"duration": 12.0},
    # Changes while it runs, at sim time t (s), as `ros2 param set` would make them.
    changes=[
        Change(2.0, "sim", {"payload_mass": 6.0}),
        Change(8.0, "controller", {"law": "pb_ic"}),
    ],
    record=True,  # write OUT/bag
)

print(f"finished in {result.wall_time_s:.1f} s wall; the simulator's counters:")
for name, value in result.sim_stats.items():
    print(f"  {name}: {value}")
for applied in result.applied:
    change = applied.change
    print(f"  change due at t = {change.t:g} s {dict(change.params)} answered at t = {applied.sim_time:.3f} s")
assert result.bag is not None  # record=True: the bag is OUT/bag
print(f"bag: {result.bag}\nlogs: {result.log_dir}")

# The figures of the paper, from the bag alone: one report per segment between changes.
try:
    from imcic_ros.bags import analyze_bag
except ImportError:
    print(f"to analyse the run: imcic analyze {result.bag}")
else:

    def g(value: object) -> str:
        """A figure in 3 significant digits, lists element by element."""
        if isinstance(value, list):
            return "/".join(g(v) for v in value)
        return f"{value:.3g}" if isinstance(value, float) else str(value)

    for report in analyze_bag(result.bag):
        sigma = report.get("sigma", {}).get("contact", {}).get("rms")
        print(
            f"  t = {g(report.get('t_start'))}-{g(report.get('t_end'))} s: {report['law']}, "
            f"payload {g(report['payload_mass'])} kg, max free deviation {g(report['max_free_deviation_mm'])} mm, "
            f"impact force {g(report['impact_force_n'])} N, sigma contact RMS x/y {g(sigma)} N"
        )
    print(f"every figure: imcic analyze {result.bag} --json")
