"""Reading recorded runs: opening (and recovering) a bag, its samples, its parameter timeline,
and the report of every segment between parameter changes, from the bag alone.

- The samples pair /joint_states, /ft_sensor/wrench and /imcic/reference by stamp; x and ẋ
  come from the joint state through the kinematics recorded in the simulator's parameters
  (`arm.link_lengths`); τ_k is the effort of state k+1 (the torque applied after state k).
  When the bag has /imcic/ground_truth (optional: older bags do not), the truth of each
  sample is the message of the same stamp: x_true, ẋ_true from its q, q̇ through the same
  kinematics, F_e,true from its effort [x, y]; a sample without one has NaN truth.
- The parameters come from /parameter_events: the recorder's snapshot of each node's
  parameters (new_parameters) and every change since (changed_parameters). A run splits into
  segments at each change of a controller parameter or of the payload; each is analysed
  with the law, impedance and payload in force (`analysis.analyze`), absolute times kept,
  its task windows from the recorded `trajectory.*` and `wall.y`, and its contact threshold
  from the recorded force-sensor noise and resolution unless one is given.
- A bag whose recorder was killed is recovered first (`bags.recovery.open_bag`).
- A run recorded under a namespace (/arm2/joint_states ..., the parameters of
  /arm2/imcic_controller and /arm2/imcic_sim) is read the same way; the namespace is found
  from the topics, and a bag that holds runs under several namespaces needs one named.
"""

from __future__ import annotations

from array import array
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from imcic_ros.analysis import Report, Samples, analyze, contact_threshold_from, task_windows_from
from imcic_ros.bags.recovery import BagError, open_bag, recover
from imcic_ros.bags.writer import GROUND_TRUTH_TOPIC, ground_truth_topic, run_namespaces, run_topics, typestore
from imcic_ros.core.arm import ArmModel
from imcic_ros.core.impedance import Impedance
from imcic_ros.core.parameters import CONTROLLER_NODE, SIM_NODE, defaults
from imcic_ros.core.profiles import profile_of
from imcic_ros.errors import ImcicError
from imcic_ros.interface import JOINT_NAMES, PARAMETER_EVENTS, qualified, validated_namespace
from imcic_ros.nodes.wire import (
    JointStateSample,
    UnsupportedEncoding,
    WireError,
    WrenchSample,
    read_joint_state,
    read_wrench_stamped,
)

T = TypeVar("T")

__all__ = [
    "BagError",
    "Recording",
    "analyze_bag",
    "analyze_segments",
    "open_bag",
    "read_recording",
    "recover",
    "segments",
]

NS = 1_000_000_000
_CONTROLLER, _SIM = f"/{CONTROLLER_NODE}", f"/{SIM_NODE}"
#: Changes of these do not change the behaviour under study: they start no new segment.
_NO_SEGMENT = {"use_sim_time", "state_timeout", "stats_file", "command_timeout"}


@dataclass
class Recording:
    """What a bag holds, decoded: samples, the parameter timeline and the message counts."""

    path: Path
    samples: Samples
    q: np.ndarray
    dq: np.ndarray
    parameters: dict[str, dict[str, Any]]  # node → parameters at the start
    changes: list[tuple[float, str, dict[str, Any]]]  # (t s, node, changed parameters)
    counts: dict[str, int]
    recovered: bool = False
    notes: list[str] = field(default_factory=list)
    namespace: str = ""  # the namespace of the run's topics and nodes ("" for the root)


def _value(v: Any) -> Any:
    """A decoded rcl_interfaces/ParameterValue as plain Python."""
    kind = int(v.type)
    fields = {
        1: "bool_value",
        2: "integer_value",
        3: "double_value",
        4: "string_value",
        6: "bool_array_value",
        7: "integer_array_value",
        8: "double_array_value",
        9: "string_array_value",
    }
    if kind not in fields:
        return None
    out = getattr(v, fields[kind])
    return out.tolist() if isinstance(out, np.ndarray) else (list(out) if isinstance(out, list) else out)


def _read(reader: Any, raw: bytes, msgtype: str, read: Callable[[bytes], T], convert: Callable[[Any], T], t: int) -> T:
    """A sensor message read by `imcic_ros.nodes.wire` (2.5-8x faster than rosbags' deserializer, and
    it accepts the trailing padding that rosbags rejects), other encodings through rosbags."""
    try:
        return read(raw)
    except UnsupportedEncoding:
        return convert(reader.deserialize(raw, msgtype))
    except WireError as err:
        raise BagError(f"a {msgtype} message logged at {t / NS:.3f} s cannot be read: {err}") from err


def read_recording(path: Path | str, namespace: str | None = None) -> Recording:
    """Decode a run's bag (recovering it if needed) into samples and its parameter timeline.

    The run's topics may live under a namespace (/arm2/joint_states ..., its parameters those of
    /arm2/imcic_controller and /arm2/imcic_sim): `namespace` None finds it from the topics,
    and a bag with runs under several namespaces needs it said ("/arm2", "" for the root)."""
    from rosbags.highlevel import AnyReader

    folder, note = open_bag(path)
    store = typestore()
    joints, wrenches, refs, truths = _Rows(6), _Rows(2), _Rows(6), _Rows(6)
    events: list[tuple[int, Any]] = []
    try:
        with AnyReader([folder], default_typestore=store) as reader:
            topics = {c.topic for c in reader.connections}
            ns = _run_namespace(folder, topics, namespace)
            js_topic, wrench_topic, ref_topic = run_topics(ns)
            truth_topic = ground_truth_topic(ns)
            missing = [t for t in run_topics(ns) if t not in topics]
            if missing:
                raise BagError(
                    f"{folder} is not a run of imcic_ros: it has no {', '.join(missing)} "
                    f"(its topics: {', '.join(sorted(topics)) or 'none'})"
                )
            counts = {c.topic: c.msgcount for c in reader.connections}
            wanted = [
                c for c in reader.connections if c.topic in (*run_topics(ns), truth_topic, PARAMETER_EVENTS)
            ]
            for conn, t_log, raw in reader.messages(connections=wanted):
                if conn.topic == js_topic:
                    js = _read(reader, raw, conn.msgtype, read_joint_state, JointStateSample.of, t_log)
                    i, j = _joints(js, conn.topic, t_log)
                    joints.add(
                        js.sec * NS + js.nanosec,
                        (js.position[i], js.position[j], js.velocity[i], js.velocity[j], js.effort[i], js.effort[j]),
                    )
                    continue
                if conn.topic == truth_topic:
                    gt = _read(reader, raw, conn.msgtype, read_joint_state, JointStateSample.of, t_log)
                    i, j = _joints(gt, conn.topic, t_log)
                    if len(gt.effort) < 2:
                        raise BagError(
                            f"a {conn.topic} message logged at {t_log / NS:.3f} s has {len(gt.effort)} efforts: "
                            "its effort must be the true F_e [x, y]"
                        )
                    truths.add(
                        gt.sec * NS + gt.nanosec,
                        (gt.position[i], gt.position[j], gt.velocity[i], gt.velocity[j], *gt.effort[:2]),
                    )
                    continue
                if conn.topic == wrench_topic:
                    w = _read(reader, raw, conn.msgtype, read_wrench_stamped, WrenchSample.of, t_log)
                    wrenches.add(w.sec * NS + w.nanosec, w.force[:2])
                    continue
                msg: Any = reader.deserialize(raw, conn.msgtype)
                if conn.topic == ref_topic:
                    p = msg.points[0]
                    row = (*p.positions[:2], *p.velocities[:2], *p.accelerations[:2])
                    if len(row) != 6:
                        raise BagError(
                            f"a {conn.topic} message logged at {t_log / NS:.3f} s holds {row}: need x, y of the "
                            "reference's positions, velocities and accelerations"
                        )
                    refs.add(_ns(msg.header.stamp), row)
                else:
                    events.append((t_log, msg))
    except ImcicError:
        raise
    except Exception as err:  # rosbags' own errors: a broken or foreign file
        raise BagError(f"cannot read {folder}: {err}") from err
    (jt, jv), (wt, wv), (rt, rv) = joints.table(), wrenches.table(), refs.table()
    keys = np.intersect1d(np.intersect1d(jt, wt, assume_unique=True), rt, assume_unique=True)
    if len(keys) < 3:
        raise BagError(f"{folder} holds {len(keys)} complete measurements (state, wrench and reference): too few")
    parameters: dict[str, dict[str, Any]] = {_CONTROLLER: {}, _SIM: {}}
    changes: list[tuple[float, str, dict[str, Any]]] = []
    # /parameter_events is global: only the run's own nodes count, kept under their root names.
    own = {qualified(ns, CONTROLLER_NODE): _CONTROLLER, qualified(ns, SIM_NODE): _SIM}
    for t_log, ev in sorted(events, key=lambda e: e[0]):  # in the order they were recorded
        node = own.get(ev.node)
        if node is None:
            continue
        new = {p.name: _value(p.value) for p in ev.new_parameters}
        changed = {p.name: _value(p.value) for p in ev.changed_parameters}
        # Declarations (a node announces its parameters in several events) and the recorder's
        # snapshot both arrive as new_parameters: together they are the starting values.
        parameters[node].update(new)
        if changed:
            # The controller stamps its events with sim time (use_sim_time): exact. The
            # simulator's own clock is the wall clock, so its changes are dated by the
            # recorder's (sim-time) log time, which lags under load.
            t_change = _ns(ev.stamp) if node == _CONTROLLER and _ns(ev.stamp) > 0 else t_log
            changes.append((t_change / NS, node, changed))
    changes.sort(key=lambda c: c[0])
    notes = [note] if note else []
    for node, name in ((_CONTROLLER, CONTROLLER_NODE), (_SIM, SIM_NODE)):
        if not parameters[node]:
            notes.append(f"no parameters of {qualified(ns, name)} in the bag: its defaults are assumed")
            parameters[node] = defaults(name)
    sim = {**defaults(SIM_NODE), **parameters[_SIM]}
    arm = ArmModel(tuple(sim["arm.link_lengths"]), tuple(sim["arm.link_masses"]))
    # sec + nanosec·1e-9 as the controller read it (core.sim_time.from_stamp), element by element
    t = (keys // NS).astype(float) + (keys % NS).astype(float) * 1e-9
    js_rows, r = jv[np.searchsorted(jt, keys)], rv[np.searchsorted(rt, keys)]
    q, dq, effort = js_rows[:, 0:2].copy(), js_rows[:, 2:4].copy(), js_rows[:, 4:6]
    x, dx = arm.tip_states(q, dq)
    tau = np.vstack([effort[1:], effort[-1:]])  # effort of k+1 = the torque applied after k
    truth = _truth(arm, keys, truths, notes, truth_topic)
    samples = Samples(
        t,
        x,
        dx,
        wv[np.searchsorted(wt, keys)],
        r[:, 0:2].copy(),
        r[:, 2:4].copy(),
        r[:, 4:6].copy(),
        tau,
        *truth,
    )
    return Recording(folder, samples, q, dq, parameters, changes, counts, note is not None, notes, ns)


def _run_namespace(folder: Path, topics: set[str], namespace: str | None) -> str:
    """The namespace of the run in a bag with `topics`: `namespace` if given, else the one
    namespace holding run topics ("" for the root, or when none does)."""
    if namespace is not None:
        return validated_namespace(namespace)
    found = run_namespaces(topics)
    if len(found) > 1:
        raise BagError(
            f"{folder} holds runs under {len(found)} namespaces, {', '.join(ns or '/' for ns in found)}: "
            f"say which one to read (namespace='{found[-1] or '/'}', or imcic analyze --namespace {found[-1] or '/'})"
        )
    return found[0] if found else ""


def _joints(js: JointStateSample, topic: str, t_log: int) -> tuple[int, int]:
    """The indices of joint1 and joint2 (interface.JOINT_NAMES) in a joint state message."""
    try:
        return js.name.index(JOINT_NAMES[0]), js.name.index(JOINT_NAMES[1])
    except ValueError:
        raise BagError(
            f"a {topic} message logged at {t_log / NS:.3f} s names {list(js.name)}, not {' and '.join(JOINT_NAMES)}"
        ) from None


class _Rows:
    """Rows of `width` floats by stamp (ns), kept compact while a bag is read (two flat arrays:
    ~8·(width + 1) bytes a message, where a dict of tuples took ~400): the reader's memory is
    the bag's size, not ten times it (issue 11: 490 MB for 200 s of sim time before)."""

    def __init__(self, width: int) -> None:
        self.width = width
        self.stamps = array("q")
        self.values = array("d")

    def add(self, stamp: int, row: Sequence[float]) -> None:
        self.stamps.append(stamp)
        self.values.extend(row)

    def __len__(self) -> int:
        return len(self.stamps)

    def table(self) -> tuple[np.ndarray, np.ndarray]:
        """(sorted unique stamps, their rows (n, width)); of a stamp recorded more than once (the
        simulator re-offers its first state until a controller answers) the last row counts."""
        stamps = np.frombuffer(self.stamps, dtype=np.int64) if self.stamps else np.zeros(0, np.int64)
        rows = np.frombuffer(self.values, dtype=np.float64).reshape(-1, self.width) if self.values else (
            np.zeros((0, self.width))
        )
        unique, last = np.unique(stamps[::-1], return_index=True)
        return unique, rows[::-1][last]


def _truth(
    arm: ArmModel,
    keys: np.ndarray,
    truths: _Rows,
    notes: list[str],
    topic: str = GROUND_TRUTH_TOPIC,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x_true, dx_true, f_true) at the stamps `keys`, NaN where a stamp has no truth, or three
    empty (0, 2) arrays when the bag holds none; a note says how many samples lack it."""
    if not len(truths):
        return np.zeros((0, 2)), np.zeros((0, 2)), np.zeros((0, 2))
    gt, gv = truths.table()
    at = np.minimum(np.searchsorted(gt, keys), len(gt) - 1)
    found = gt[at] == keys
    rows = np.where(found[:, None], gv[at], np.nan)
    missing = int(np.count_nonzero(~found))
    if missing:
        notes.append(
            f"{topic} has no message for {missing} of {len(keys)} samples: sigma_true leaves them out"
        )
    x, dx = arm.tip_states(rows[:, 0:2].copy(), rows[:, 2:4].copy())
    return x, dx, rows[:, 4:6].copy()


def _ns(stamp: Any) -> int:
    return int(stamp.sec) * NS + int(stamp.nanosec)


def segments(rec: Recording) -> list[tuple[float, float, dict[str, Any], dict[str, Any]]]:
    """(start, end, controller parameters, sim parameters) between behaviour changes."""
    ctl = {**defaults(CONTROLLER_NODE), **rec.parameters[_CONTROLLER]}
    sim = {**defaults(SIM_NODE), **rec.parameters[_SIM]}
    t0, t_end = float(rec.samples.t[0]), float(rec.samples.t[-1]) + 1e-9
    out = []
    start = t0
    for t, node, changed in rec.changes:
        if t >= t_end:
            break  # after the last sample (the run's end, or the next run of a session)
        relevant = {k: v for k, v in changed.items() if k not in _NO_SEGMENT}
        if node == _SIM:
            relevant = {k: v for k, v in relevant.items() if k == "payload_mass"}
        if not relevant or t <= t0:
            (ctl if node == _CONTROLLER else sim).update(changed)
            continue
        out.append((start, t, dict(ctl), dict(sim)))
        (ctl if node == _CONTROLLER else sim).update(changed)
        start = t
    out.append((start, t_end, dict(ctl), dict(sim)))
    return out


def analyze_bag(
    path: Path | str, contact_threshold: float | None = None, namespace: str | None = None
) -> list[Report]:
    """One report per segment of the run in `path` (INTERFACE.md's keys, with the run's `bag`,
    `segment`, `t_start`, `t_end` and `notes`). `contact_threshold` (N): F_e,y above it is
    contact; None takes `analysis.default_contact_threshold` of each segment's recorded
    `noise.force` and `sensors.force_resolution`. `namespace`: the run's, as in `read_recording`."""
    return [r for r, _ in analyze_segments(path, contact_threshold, namespace)]


def analyze_segments(
    path: Path | str, contact_threshold: float | None = None, namespace: str | None = None
) -> list[tuple[Report, Samples]]:
    """(report, samples) per segment of the run in `path`; `contact_threshold` and `namespace` as
    in `analyze_bag`."""
    rec = read_recording(path, namespace)
    # `imcic run` and `imcic paper` put the bag in RUN/bag: the run's name is the folder's.
    name = rec.path.parent.name if rec.path.name == "bag" else rec.path.name
    reports: list[tuple[Report, Samples]] = []
    parts = segments(rec)
    for i, (start, end, ctl, sim) in enumerate(parts):
        part = rec.samples.slice(start, end)
        if len(part.t) < 3:
            continue
        imp = Impedance(ctl["impedance.mass"], ctl["impedance.damping"], ctl["impedance.stiffness"])
        threshold = contact_threshold_from(sim) if contact_threshold is None else contact_threshold
        report = analyze(part, imp, contact_threshold=threshold, windows=task_windows_from(ctl, sim))
        report = replace(
            report,
            bag=str(rec.path),
            name=name if len(parts) == 1 else f"{name}#{i}",
            segment=i,
            t_start=start,
            t_end=min(end, float(rec.samples.t[-1])),
            group="bag",
            law=str(ctl["law"]),
            payload_mass=float(sim["payload_mass"]),
            label=str(ctl["law"]),
            profile=profile_of(sim),
            notes=tuple(rec.notes),
        )
        reports.append((report, part))
    return reports
