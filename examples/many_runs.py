"""Many recorded runs through one simulator, one controller and one recorder.

The four laws, each with the "unknown" 6 kg payload, for 20 s of sim time: one bag per run
in OUT/LAW/bag, the three processes started once (imcic_ros.experiment.Session).

    python examples/many_runs.py [OUT_FOLDER]

Run it with AMENT_PREFIX_PATH set to your ROS 2 prefix (`AMENT_PREFIX_PATH=.venv` in a
checkout with `make venv`).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from imcic_ros.bags import analyze_bag
from imcic_ros.experiment import Session

out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path("runs") / time.strftime("many-%Y%m%d-%H%M%S")

# The simulator's start-up values hold for every run of the session (its read-only ones:
# sensors, wall, duration ...); a lockstep run that waits up to 10 s for each command stays
# the deterministic lockstep run on a busy machine.
with Session(out / "session", sim={"duration": 20.0, "command_timeout": 10.0}) as session:
    for law in ("db_ic", "pb_ic", "im_ic", "imc_tde"):
        # Every runtime parameter is set anew for each run: only what is given here differs
        # from the session's start-up values.
        result = session.run(out / law, controller={"law": law}, sim={"payload_mass": 6.0}, progress=True)
        assert result.bag is not None
        (report,) = analyze_bag(result.bag)
        contact = report.sigma["contact"].rms
        sigma = "no contact" if contact is None else f"σ contact RMS {contact[0]:.3g} / {contact[1]:.3g} N"
        print(
            f"{law:8s} {result.wall_time_s:5.1f} s wall, {result.sim_stats['steps_per_s']:6.0f} steps/s: "
            f"contact lost {report.contact_lost_s or 0.0:.2f} s, {sigma}"
        )
print(f"bags in {out}/*/bag; the session's logs in {out / 'session' / 'logs'}")
