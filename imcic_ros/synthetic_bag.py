"""Bags of any length without running the ROS nodes for it: an in-process run (imcic_ros.sim.simulation)
written as the recorder writes a lockstep run, for the analysis' memory and speed benchmarks and
its tests (`python -m imcic_ros.synthetic_bag OUT --duration 600` writes one).

What is written, per step k (t_k = k ms): /joint_states (q, q̇, the effort applied after state
k-1), /ft_sensor/wrench (F_e), /clock, /imcic/reference (x_d, ẋ_d, ẍ_d, task time t_k),
/imcic/impedance_error (σ of eq. (46) as the analysis computes it, standing in for the
controller's live one), /effort_controller/commands (τ_k, labelled as the controller labels
it), /imcic/ground_truth (the measured q, q̇ and the true F_e: the truth itself for the default,
ideal sensors) and every 20 ms /imcic/markers; at the start each node's parameters as the recorder's snapshot
(ParameterEvent with new_parameters), and each scheduled parameter change as the node's own
event (changed_parameters, stamped with sim time). The bytes are the nodes' own CDR writers
(`imcic_ros.wire`), the offered QoS that a recorder of the real nodes records (reliable,
volatile, history and depth as rmw reports them: unknown, 0), the log time is the stamp.

`driver` (a `DriverLayout`) writes the run as one recorded beside an arm's driver would be: the
joints by other names and in another order, stamps on the wall clock, the wrench stamped apart
from the state, a biased force in the tool frame, the task time starting after an approach or
a hold.

`tiles` > 1 repeats the run back to back, time running on (its changes with it, and at the
start of each repeat a change back to the first values): an hour of sim time from 20 s of
simulation, for a benchmark of memory and time, whose figures are not a physical run's.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

from imcic_ros.bags.writer import TOPICS, BagWriter
from imcic_ros.core.parameters import CONTROLLER_NODE, SIM_NODE, defaults, merge
from imcic_ros.interface import (
    BASE_FRAME,
    CLOCK,
    COMMANDS,
    GROUND_TRUTH,
    IMPEDANCE_ERROR,
    JOINT_NAMES,
    JOINT_STATES,
    MARKERS,
    PARAMETER_EVENTS,
    REFERENCE,
    WRENCH,
    command_label,
    qualified,
)
from imcic_ros.sim.simulation import Event, Run, simulate
from imcic_ros.wire import (
    ClockWriter,
    JointStateWriter,
    ReferenceWriter,
    Vector3StampedWriter,
    WrenchStampedWriter,
    write_labelled_float64_array,
)

__all__ = ["RECORDED_QOS", "DriverLayout", "parameter_event", "simulate_and_write", "write_run"]

NS = 1_000_000_000
T = TypeVar("T")
_FOREVER = QosTime(9223372036, 854775807)
#: What the recorder records as the offered QoS of each of the nodes' publishers.
RECORDED_QOS = Qos(
    history=QosHistory.UNKNOWN,
    depth=0,
    reliability=QosReliability.RELIABLE,
    durability=QosDurability.VOLATILE,
    deadline=_FOREVER,
    lifespan=_FOREVER,
    liveliness=QosLiveliness.AUTOMATIC,
    liveliness_lease_duration=_FOREVER,
    avoid_ros_namespace_conventions=False,
)
MARKER_EVERY = 20  # steps: sim_node.markers.MARKER_PERIOD_S at 1 kHz
_KINDS = {bool: (1, "bool_value"), int: (2, "integer_value"), float: (3, "double_value"), str: (4, "string_value")}
_ARRAYS = {
    bool: (6, "bool_array_value", bool),
    int: (7, "integer_array_value", np.int64),
    float: (8, "double_array_value", np.float64),
    str: (9, "string_array_value", None),
}


def _parameter_value(store: Any, v: Any) -> Any:
    """rcl_interfaces/ParameterValue of a bool, int, float, str or a list of one of them."""
    fields: dict[str, Any] = {
        "type": 0,
        "bool_value": False,
        "integer_value": 0,
        "double_value": 0.0,
        "string_value": "",
        "byte_array_value": np.zeros(0, np.uint8),
        "bool_array_value": np.zeros(0, bool),
        "integer_array_value": np.zeros(0, np.int64),
        "double_array_value": np.zeros(0, np.float64),
        "string_array_value": [],
    }
    if isinstance(v, (list, tuple)):
        kind = float if any(isinstance(e, float) for e in v) else type(v[0]) if v else float
        code, name, dtype = _ARRAYS[kind]
        fields["type"], fields[name] = code, [str(e) for e in v] if dtype is None else np.array(v, dtype=dtype)
    else:
        code, name = _KINDS[type(v)]
        fields["type"], fields[name] = code, v
    return store.types["rcl_interfaces/msg/ParameterValue"](**fields)


def parameter_event(store: Any, node: str, values: Mapping[str, Any], *, changed: bool = False, t_ns: int = 0) -> bytes:
    """`node`'s rcl_interfaces/ParameterEvent with `values` as new (the recorder's snapshot) or,
    `changed`, as changed parameters, stamped at `t_ns` (the controller stamps with sim time)."""
    ty = store.types
    params = [ty["rcl_interfaces/msg/Parameter"](name=n, value=_parameter_value(store, v)) for n, v in values.items()]
    sec, nanosec = divmod(t_ns, NS)
    event = ty["rcl_interfaces/msg/ParameterEvent"](
        stamp=ty["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec),
        node=node,
        new_parameters=[] if changed else params,
        changed_parameters=params if changed else [],
        deleted_parameters=[],
    )
    return bytes(store.serialize_cdr(event, "rcl_interfaces/msg/ParameterEvent"))


@dataclass(frozen=True)
class DriverLayout:
    """How `write_run` writes a run; the defaults are the simulator's own lockstep run."""

    joints: tuple[str, str] = JOINT_NAMES  # the names of the shoulder and the elbow (states and truth)
    elbow_first: bool = False  # the messages list the elbow first
    stamp_offset_ns: int = 0  # added to every stamp and log time (a wall clock: ~1.7e18)
    wrench_offset_ns: int = 0  # the wrench's stamp minus its state's (the values are the step's)
    force_bias: tuple[float, float] = (0.0, 0.0)  # N, the F/T sensor's bias in its own frame
    tool_frame: bool = False  # the force in the tool frame (x along link 2): rotated by -(q1 + q2)
    task_start_ns: int = 0  # the references' time_from_start is the run's time minus this
    #: s: the controller holds (reference.source hold) until this time of the run, then the
    #: task starts there (reference.source task: its time_from_start from 0 again)
    hold_until: float | None = None
    #: (t s, bias N): from the run's time t on, the bias is this, and the controller's ft.offset
    #: becomes it there (a drift, then a ~/tare)
    tare: tuple[float, tuple[float, float]] | None = None

    def measured(self, t: np.ndarray, q: np.ndarray, f: np.ndarray) -> np.ndarray:
        """The published forces (n, 2) of the true F_e `f` (n, 2, base_link) at times `t`, joints `q`."""
        bias = np.tile(np.asarray(self.force_bias, dtype=float), (len(t), 1))
        if self.tare is not None:
            bias[t >= self.tare[0]] = self.tare[1]
        if not self.tool_frame and not np.any(bias):
            return f  # the floats as simulated
        if self.tool_frame:
            c, s = np.cos(q[:, 0] + q[:, 1]), np.sin(q[:, 0] + q[:, 1])
            f = np.column_stack([c * f[:, 0] + s * f[:, 1], -s * f[:, 0] + c * f[:, 1]])
        return f + bias

    def events(self) -> list[Event]:
        """The controller's parameter changes of the layout (the tare's ft.offset, the task's start)."""
        out = []
        if self.tare is not None:
            out.append(Event(self.tare[0], "controller", {"ft.offset": list(self.tare[1])}))
        if self.hold_until is not None:
            out.append(Event(self.hold_until, "controller", {"reference.source": "task"}))
        return out

    def task_ns(self, run_ns: int) -> int:
        """The task time of the reference at the run's time `run_ns`."""
        if self.hold_until is not None and run_ns >= round(self.hold_until * NS):
            return run_ns - round(self.hold_until * NS)
        return run_ns - self.task_start_ns

    def ordered(self, pair: Sequence[T]) -> Sequence[T]:
        """A (shoulder, elbow) pair in the messages' order."""
        return (pair[1], pair[0]) if self.elbow_first else pair


def _markers(link_lengths: Sequence[float], wall_y: float) -> Any:
    """(q, f, xd, sec, nanosec) → the simulator's MarkerArray CDR (sim_node.markers.ArmMarkers.write)."""
    from sim_node.markers import ArmMarkers

    arm = ArmMarkers((float(link_lengths[0]), float(link_lengths[1])), wall_y)

    def write(q: Sequence[float], f: Sequence[float], xd: Sequence[float], sec: int, nanosec: int) -> bytes:
        return arm.write(sec, nanosec, (q[0], q[1]), (f[0], f[1]), (xd[0], xd[1]))

    return write


def write_run(
    path: Path,
    run: Run,
    start: Mapping[str, Mapping[str, Any]] | None = None,
    *,
    tiles: int = 1,
    namespace: str = "",
    markers: bool = True,
    driver: DriverLayout = DriverLayout(),
) -> Path:
    """The in-process `run` as the bag a recorder of the nodes would have written, at `path`;
    `tiles` times over, back to back (the module's docstring). `start`: each node's parameters
    ("controller", "sim") as the run started, where its events changed them (default: the run's
    final values, right for a run without events). `driver`: how the nodes stamp and name what
    they publish (the controller's parameters that read it go in `start`)."""
    s = run.samples
    n = len(s.t)
    sigma = s.sigma(run.controller.settings.law_config.impedance)
    stamps = np.rint(s.t * NS).astype(np.int64)  # the stamps the run's times were read from
    period_ns = round(float(np.median(np.diff(stamps))))
    tile_ns = n * period_ns
    bag = BagWriter(path)
    store = bag.types
    topic = {
        name: qualified(namespace, name)
        for name in (JOINT_STATES, WRENCH, CLOCK, REFERENCE, IMPEDANCE_ERROR, COMMANDS, GROUND_TRUTH, MARKERS)
    }
    for name, full in topic.items():
        if name != MARKERS or markers:
            bag.add(full, TOPICS[qualified("", name)], [RECORDED_QOS])
    bag.add(PARAMETER_EVENTS, TOPICS[PARAMETER_EVENTS], [RECORDED_QOS])
    ctl_node, sim_node = qualified(namespace, CONTROLLER_NODE), qualified(namespace, SIM_NODE)
    started = {"controller": dict(run.controller.values), "sim": dict(run.sim_values)}
    for node, values in (start or {}).items():
        started[node].update(values)
    wall = driver.stamp_offset_ns
    bag.write(PARAMETER_EVENTS, wall, parameter_event(store, sim_node, started["sim"]))
    bag.write(PARAMETER_EVENTS, wall, parameter_event(store, ctl_node, started["controller"]))
    nodes = {"controller": ctl_node, "sim": sim_node}
    events = sorted([*run.events, *driver.events()], key=lambda e: e.t)
    changed = {node: sorted({k for ev in events if ev.node == node for k in ev.changes}) for node in nodes}
    joint = truth = JointStateWriter(tuple(driver.ordered(driver.joints)))
    wrench, clock = WrenchStampedWriter(BASE_FRAME), ClockWriter()
    ref, err = ReferenceWriter(("x", "y"), BASE_FRAME), Vector3StampedWriter(BASE_FRAME)
    marker = _markers(run.sim_values["arm.link_lengths"], float(run.sim_values["wall.y"])) if markers else None
    measured = driver.measured(s.t, run.q, s.f_ext)
    rows = [tuple(map(tuple, a.tolist())) for a in (run.q, run.dq, measured, s.xd, s.dxd, s.ddxd, s.tau, sigma)]
    f_true = tuple(map(tuple, (s.f_true if s.has_truth else s.f_ext).tolist()))
    q, dq, fe, xd, dxd, ddxd, tau, sig = rows
    zero = (0.0, 0.0)
    write = bag.write
    js_t, wr_t, cl_t, ref_t, err_t, cmd_t, gt_t, mk_t = (topic[k] for k in topic)
    order = driver.ordered
    for tile in range(tiles):
        offset = tile * tile_ns
        pending = list(events)
        if tile and events:  # back to the first values, as the run started
            for node, names in changed.items():
                if names:
                    back = {k: started[node][k] for k in names}
                    write(
                        PARAMETER_EVENTS,
                        wall + offset,
                        parameter_event(store, nodes[node], back, changed=True, t_ns=wall + offset),
                    )
        for k in range(n):
            t_ns = int(stamps[k]) + offset + wall
            while pending and pending[0].t * NS <= stamps[k] + 1e3:
                ev = pending.pop(0)
                write(
                    PARAMETER_EVENTS, t_ns, parameter_event(store, nodes[ev.node], ev.changes, changed=True, t_ns=t_ns)
                )
            sec, nanosec = divmod(t_ns, NS)
            w_ns = t_ns + driver.wrench_offset_ns
            write(wr_t, w_ns, wrench.write(*divmod(w_ns, NS), (*fe[k], 0.0)))
            write(js_t, t_ns, joint.write(sec, nanosec, order(q[k]), order(dq[k]), order(tau[k - 1] if k else zero)))
            write(cl_t, t_ns, clock.write(sec, nanosec))
            write(gt_t, t_ns, truth.write(sec, nanosec, order(q[k]), order(dq[k]), f_true[k]))
            write(cmd_t, t_ns, write_labelled_float64_array(command_label(ctl_node, sec, nanosec), tau[k]))
            write(ref_t, t_ns, ref.write(sec, nanosec, xd[k], dxd[k], ddxd[k], driver.task_ns(t_ns - wall)))
            write(err_t, t_ns, err.write(sec, nanosec, (*sig[k], 0.0)))
            if marker is not None and k % MARKER_EVERY == 0:
                write(mk_t, t_ns, marker(q[k], fe[k], xd[k], sec, nanosec))
    bag.close()
    return path


def simulate_and_write(
    path: Path,
    duration: float,
    controller: Mapping[str, Any] | None = None,
    sim: Mapping[str, Any] | None = None,
    events: Iterable[Event] = (),
    *,
    tiles: int = 1,
    namespace: str = "",
    markers: bool = True,
) -> Run:
    """Simulate `duration` s in-process (`imcic_ros.sim.simulation.simulate`) and write it with
    `write_run`; returns the run."""
    events = tuple(events)
    run = simulate(controller or {}, sim or {}, duration=duration, events=events)
    start = {
        "controller": merge(CONTROLLER_NODE, defaults(CONTROLLER_NODE), controller or {}),
        "sim": merge(SIM_NODE, defaults(SIM_NODE), sim or {}),
    }
    write_run(path, run, start, tiles=tiles, namespace=namespace, markers=markers)
    return run


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("out", type=Path, help="the bag folder to write (must not exist)")
    parser.add_argument("--duration", type=float, default=20.0, help="sim time of the bag, s (default 20)")
    parser.add_argument(
        "--simulate",
        type=float,
        default=20.0,
        help="sim time simulated, s, tiled to --duration (default 20: the scenario)",
    )
    args = parser.parse_args(argv)
    tiles = max(1, round(args.duration / args.simulate))
    began = time.monotonic()
    simulate_and_write(args.out, args.simulate, tiles=tiles)
    size = sum(f.stat().st_size for f in args.out.iterdir()) / 2**20
    print(
        f"wrote {args.out}: {tiles} x {args.simulate:g} s of sim time, {size:.0f} MB, {time.monotonic() - began:.0f} s"
    )


if __name__ == "__main__":
    main(sys.argv[1:])
