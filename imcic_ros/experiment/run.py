"""Run an experiment through the real ROS 2 nodes, as a user's script would.

`run_experiment` is a one-run `Session`: it starts controller_node, recorder_node (optional)
and sim_node as separate processes on a ROS_DOMAIN_ID of their own (localhost discovery only),
applies scheduled parameter changes over the nodes' `set_parameters` services as sim time
passes them, waits for the simulator to end its run, then stops every process it started::

    from pathlib import Path
    from imcic_ros.experiment import Change, run_experiment

    result = run_experiment(
        Path("runs/payload"),
        controller={"law": "imc_tde"},
        sim={"duration": 12.0},
        changes=[Change(2.0, "sim", {"payload_mass": 6.0}), Change(8.0, "controller", {"law": "pb_ic"})],
    )
    print(result.sim_stats["steps"], result.bag)

With `namespace="/arm2"` every node runs under /arm2 (`-r __ns:=/arm2 -r /clock:=/arm2/clock`):
its topics are /arm2/joint_states ..., its clock /arm2/clock, its nodes /arm2/imcic_sim ..., and
the bag holds those names; so several runs can share one ROS domain (pass the same
`domain_id=`) without seeing each other.

The simulator is started with `wait_for_subscribers` counting the runner's own node as well
(2 + recorder): it takes no step before the runner has set the run's parameters and opened
its gate.
The controller's `wait_for_subscribers` counts the readers of its answers (`controller_readers`):
it subscribes to the states, and so lets the simulator start, once none of them can miss the
first answers (a recorder's bag would lack them otherwise).
A change lands when the node answers the call, a few milliseconds of sim time after its `t`
(the simulator does not wait for it); `RunResult.applied` gives the sim time of each answer.
Start-up values belong in `controller=` / `sim=`, not in a change at t = 0.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from imcic_ros.experiment.changes import Change
from imcic_ros.experiment.checks import checked_run
from imcic_ros.experiment.result import RunResult
from imcic_ros.experiment.session import Session

__all__ = ["RunResult", "run_experiment"]


def run_experiment(
    out: Path,
    controller: Mapping[str, Any] = {},
    sim: Mapping[str, Any] = {},
    changes: Sequence[Change] = (),
    params_file: Path | None = None,
    record: bool = True,
    domain_id: int | None = None,
    progress: bool = True,
    timeout: float | None = None,
    namespace: str = "",
) -> RunResult:
    """Run one experiment through controller_node, recorder_node (if `record`) and sim_node.

    `controller` and `sim` are start-up parameter overrides (after `params_file`, which both
    nodes load, in the form of config/scenario.yaml); `changes` are applied over the nodes'
    set_parameters services as sim time passes each `t`. Writes out/bag (the rosbag2 bag),
    out/logs/NAME.log and out/sim_stats.json. Uses `domain_id`, or a free ROS_DOMAIN_ID locked
    machine-wide, with localhost discovery only. Ends when the simulator ends its run after its
    `duration` (sim time; must be > 0); `timeout` (wall clock, default 120 s + 10 × duration)
    bounds the whole run. `namespace` ("" the root, or e.g. "/arm2") moves every node, its topics
    and its clock under that namespace, so that runs in different namespaces can share a domain.
    Every process started is stopped before this returns or raises.

    Raises ParameterError for a bad argument (before anything starts: the session's checks and
    its run's), ChangeRefusedError for a change a node refuses (with its reason), RunError for a
    node that fails or a run that does not end in time, ExecutableNotFoundError if a node is not
    installed.
    """
    session = Session(out, controller, sim, params_file, record, domain_id, namespace, start=False)
    if timeout is None:
        timeout = 120.0 + 10.0 * session.duration  # the processes' start-up too
    checked = checked_run(session.start_values, record, True, out, {}, {}, changes, progress, timeout)
    started = time.monotonic()
    try:
        session.start()
        result = session.run_checked(checked)
    except BaseException:
        session.close()
        raise
    returncodes = session.close(check=True)  # RunError for a node that did not exit with 0
    return replace(result, returncodes=returncodes, wall_time_s=time.monotonic() - started)
