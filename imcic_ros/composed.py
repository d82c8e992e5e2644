"""The simulator, the controller and the recorder in one process: `ros2 run imcic_ros composed_nodes`.

What a component container is for C++ nodes: imcic_sim, imcic_controller and imcic_recorder,
the same nodes as the three executables, with their names, topics, services and parameters,
on one EventsExecutor in one process. Their messages go from publisher to subscription inside
the process (Fast DDS delivers them without shared memory or waking another process), so a
recorded lockstep run takes about half the CPU a step of three processes (bench/bench_composed.py),
and two such processes on two cores record about twice as many steps a second as one.
`experiment.Session(composed=True)` starts one, and `imcic paper` two side by side.

Three processes stay the default of `imcic run` and of a `Session`: they are what a deployment
on a real arm looks like (the controller in a process of its own, its timing its own), and a
node that fails takes only itself down. Composed, the simulator's loop runs the controller's
and the recorder's callbacks between its steps: in lockstep that changes nothing of the run
(the same messages in the same order, the final state equal to the bit: test/test_session.py);
in realtime mode the three share one thread, so the controller's latency is the simulator's
too.

Parameters: a parameter file by node name gives each node its own values
(`imcic_sim: ros__parameters: ...`, or `/**/imcic_sim:` for any namespace); a plain
`-p NAME:=VALUE` goes to every node that declares NAME. The controller and the recorder run on
sim time unless the command line sets `use_sim_time`. The process ends when the simulator does
(the run's duration, SIGINT or SIGTERM); the recorder then closes its bag.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Any

from imcic_ros.core.parameters import (
    CONTROLLER_NODE,
    CONTROLLER_PARAMS,
    RECORDER_NODE,
    RECORDER_PARAMS,
    SIM_NODE,
    SIM_PARAMS,
)
from imcic_ros.nodes.controller_node import ControllerNode
from imcic_ros.nodes.process import run_node, usage
from imcic_ros.nodes.recorder_node import RecorderNode
from imcic_ros.nodes.sim_clock import sim_time_overrides
from sim_node.node import SimNode

__all__ = ["main"]


def _help() -> str:
    parts = [usage(__doc__ or "", SIM_NODE, SIM_PARAMS)]
    for node, specs in ((CONTROLLER_NODE, CONTROLLER_PARAMS), (RECORDER_NODE, RECORDER_PARAMS)):
        parts.append(usage("", node, specs).split("\n\n")[-1])
    return "\n\n".join(parts)


def main(args: Sequence[str] | None = None) -> int:
    """`ros2 run imcic_ros composed_nodes [--ros-args --params-file FILE ...]`."""
    argv = list(sys.argv if args is None else args)

    def companions() -> list[Any]:
        overrides = sim_time_overrides(argv)
        return [ControllerNode(parameter_overrides=overrides), RecorderNode(parameter_overrides=overrides)]

    return run_node(SimNode, argv, _help(), own_signals=True, companions=companions)


if __name__ == "__main__":
    raise SystemExit(main())
