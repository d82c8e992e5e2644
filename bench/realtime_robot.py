"""The arms of bench_ros's realtime runs (`--robot`), and the cost of each node's step.

- `planar`: the paper's 2-DOF arm, the simulator's defaults, PB-IC at the gains tuned for one
  period of delay (imcic_ros.experiment.soak.REALTIME_LAW);
- `panda`: the Panda's task of the robots' experiment (urdf/panda.urdf, its 6 kg payload, the
  M̄x fraction and posture of imcic_ros.paper.robots.ROBOT_GAINS), set up for realtime by
  imcic_ros.sim.urdf.task_realtime (PB-IC at the same gains, the URDF's effort limits, the guard).

`step_costs` reads the nodes' step marks (imcic_ros.nodes.trace): per step, the controller's
time from having both inputs to its command's publish (reading the messages, the model's
kinematics, the law, the null-space posture), the simulator's publish of a state (the sensors,
the messages) and its integration of one period.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from imcic_ros.core.parameters import CONTROLLER_NODE, SIM_NODE
from imcic_ros.core.robot.tasks import PANDA, default_urdf_dir
from imcic_ros.experiment.soak import REALTIME_LAW
from imcic_ros.nodes.trace import load as load_trace
from imcic_ros.paper.robots import ROBOT_GAINS
from imcic_ros.sim.urdf.task_realtime import realtime_values
from imcic_ros.sim.urdf.task_run import TaskRunSettings

__all__ = ["COSTS", "ROBOTS", "robot_args", "step_costs"]

ROBOTS = ("planar", "panda")
#: A step's costs: (name, node, mark where it starts, mark where it ends).
COSTS = (
    ("controller: inputs to command", CONTROLLER_NODE, "state_in", "command_out_begin"),
    ("sim: publish a state", SIM_NODE, "state_out_begin", "state_out"),
    ("sim: integrate a period", SIM_NODE, "step_begin", "step_end"),
)


def robot_args(robot: str, folder: Path) -> tuple[list[str], list[str]]:
    """(the simulator's, the controller's) ROS arguments of a realtime run of `robot` (ROBOTS),
    parameter files written into `folder`; the simulator's `mode`, `duration` and scheduling
    are the caller's."""
    if robot == "planar":
        return [], ["--ros-args", *REALTIME_LAW]
    if robot != "panda":
        raise SystemExit(f"bench_ros: --robot {robot}: one of {', '.join(ROBOTS)}")
    settings = TaskRunSettings(payload_mass=6.0, **ROBOT_GAINS["panda"])
    controller, sim = realtime_values(PANDA, default_urdf_dir(), settings)
    files = []
    for node, values in ((SIM_NODE, sim), (CONTROLLER_NODE, controller)):
        path = folder / f"{node}.yaml"
        path.write_text(yaml.safe_dump({node: {"ros__parameters": values}}))
        files.append(["--params-file", str(path)])
    return files[0], ["--ros-args", *files[1]]


def step_costs(folder: Path) -> dict[str, tuple[float, float]]:
    """Per cost of COSTS that the traces in `folder` hold: (p50, p99) µs over the steps."""
    out = {}
    traces = {node: load_trace(folder / f"{node}.npz") for node in (SIM_NODE, CONTROLLER_NODE)}
    for name, node, begin, end in COSTS:
        a, b = traces[node].get(begin, {}), traces[node].get(end, {})
        d = np.array([b[k] - a[k] for k in a.keys() & b.keys()], dtype=float) / 1e3
        if d.size:
            out[name] = (float(np.percentile(d, 50)), float(np.percentile(d, 99)))
    return out
