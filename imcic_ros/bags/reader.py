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
from imcic_ros.analysis.streaming import Block, NotStreamable, StreamingAnalysis
from imcic_ros.bags.recovery import BagError, open_bag, recover
from imcic_ros.bags.writer import GROUND_TRUTH_TOPIC, ground_truth_topic, run_namespaces, run_topics, typestore
from imcic_ros.core.arm import ArmModel
from imcic_ros.core.impedance import Impedance
from imcic_ros.core.parameters import CONTROLLER_NODE, SIM_NODE, defaults
from imcic_ros.core.profiles import profile_of
from imcic_ros.errors import ImcicError
from imcic_ros.interface import JOINT_NAMES, PARAMETER_EVENTS, qualified, validated_namespace
from imcic_ros.wire import (
    JointStateSample,
    ReferenceSample,
    UnsupportedEncoding,
    WireError,
    WrenchSample,
    read_joint_state,
    read_reference,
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
    """A sensor message read by `imcic_ros.wire` (2.5-8x faster than rosbags' deserializer, and
    it accepts the trailing padding that rosbags rejects), other encodings through rosbags."""
    try:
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
    and a bag with runs under several namespaces needs it said ("/arm2", "" for the root).
    The whole run is held in memory (~0.7 MB per s of sim time); `analyze_bag` is not."""
    from rosbags.highlevel import AnyReader

    folder, note = open_bag(path)
    store = typestore()
    rows = {kind: _Rows(width) for kind, width in _WIDTHS.items()}
    events: list[tuple[int, Any]] = []
    try:
        with AnyReader([folder], default_typestore=store) as reader:
            run = _RunTopics(folder, reader, namespace)
            for conn, t_log, raw in reader.messages(connections=[*run.sensor_connections, *run.event_connections]):
                if conn.topic == PARAMETER_EVENTS:
                    events.append((t_log, reader.deserialize(raw, conn.msgtype)))
                else:
                    kind, stamp, row = run.decode(reader, conn, t_log, raw)
                    rows[kind].add(stamp, row)
    except ImcicError:
        raise
    except Exception as err:  # rosbags' own errors: a broken or foreign file
        raise BagError(f"cannot read {folder}: {err}") from err
    ns, counts, truth_topic = run.namespace, run.counts, run.truth_topic
    (jt, jv), (wt, wv), (rt, rv) = rows["joints"].table(), rows["wrench"].table(), rows["reference"].table()
    keys = np.intersect1d(np.intersect1d(jt, wt, assume_unique=True), rt, assume_unique=True)
    _enough(folder, len(keys))
    parameters, changes, notes = _timeline(events, ns, note)
    arm = _arm(parameters)
    t = _times(keys)
    js_rows, r = jv[np.searchsorted(jt, keys)], rv[np.searchsorted(rt, keys)]
    q, dq, effort = js_rows[:, 0:2].copy(), js_rows[:, 2:4].copy(), js_rows[:, 4:6]
    x, dx = arm.tip_states(q, dq)
    tau = np.vstack([effort[1:], effort[-1:]])  # effort of k+1 = the torque applied after k
    truth = _truth(arm, keys, rows["truth"], notes, truth_topic)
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


#: The rows kept of each sensor topic: joints (q, q̇, effort), wrench (F_e x, y), reference
#: (x_d, ẋ_d, ẍ_d), truth (q, q̇, F_e of /imcic/ground_truth).
_WIDTHS = {"joints": 6, "wrench": 2, "reference": 6, "truth": 6}


class _RunTopics:
    """The run's topics in an open bag: its namespace, connections and counts, and the decoding
    of its sensor messages into (kind, stamp ns, row)."""

    def __init__(self, folder: Path, reader: Any, namespace: str | None) -> None:
        topics = {c.topic for c in reader.connections}
        ns = _run_namespace(folder, topics, namespace)
        missing = [t for t in run_topics(ns) if t not in topics]
        if missing:
            raise BagError(
                f"{folder} is not a run of imcic_ros: it has no {', '.join(missing)} "
                f"(its topics: {', '.join(sorted(topics)) or 'none'})"
            )
        self.namespace = ns
        self.truth_topic = ground_truth_topic(ns)
        js, wrench, ref = run_topics(ns)
        self.kinds = {js: "joints", wrench: "wrench", ref: "reference", self.truth_topic: "truth"}
        self.counts = {c.topic: c.msgcount for c in reader.connections}
        self.sensor_connections = [c for c in reader.connections if c.topic in self.kinds]
        self.event_connections = [c for c in reader.connections if c.topic == PARAMETER_EVENTS]
        self.has_truth = any(c.topic == self.truth_topic and c.msgcount for c in reader.connections)

    def decode(self, reader: Any, conn: Any, t_log: int, raw: bytes) -> tuple[str, int, Sequence[float]]:
        """(kind, stamp ns, row) of one message of the run's sensor topics."""
        kind = self.kinds[conn.topic]
        if kind == "joints":
            js = _read(reader, raw, conn.msgtype, read_joint_state, JointStateSample.of, t_log)
            i, j = _joints(js, conn.topic, t_log)
            row = (js.position[i], js.position[j], js.velocity[i], js.velocity[j], js.effort[i], js.effort[j])
            return kind, js.sec * NS + js.nanosec, row
        if kind == "truth":
            gt = _read(reader, raw, conn.msgtype, read_joint_state, JointStateSample.of, t_log)
            i, j = _joints(gt, conn.topic, t_log)
            if len(gt.effort) < 2:
                raise BagError(
                    f"a {conn.topic} message logged at {t_log / NS:.3f} s has {len(gt.effort)} efforts: "
                    "its effort must be the true F_e [x, y]"
                )
            truth = (gt.position[i], gt.position[j], gt.velocity[i], gt.velocity[j], *gt.effort[:2])
            return kind, gt.sec * NS + gt.nanosec, truth
        if kind == "wrench":
            w = _read(reader, raw, conn.msgtype, read_wrench_stamped, WrenchSample.of, t_log)
            return kind, w.sec * NS + w.nanosec, w.force[:2]
        p = _read(reader, raw, conn.msgtype, read_reference, ReferenceSample.of, t_log)
        ref = (*p.positions[:2], *p.velocities[:2], *p.accelerations[:2])
        if len(ref) != 6:
            raise BagError(
                f"a {conn.topic} message logged at {t_log / NS:.3f} s holds {ref}: need x, y of the "
                "reference's positions, velocities and accelerations"
            )
        return kind, p.sec * NS + p.nanosec, ref


def _enough(folder: Path, n: int) -> None:
    if n < 3:
        raise BagError(f"{folder} holds {n} complete measurements (state, wrench and reference): too few")


def _times(keys: np.ndarray) -> np.ndarray:
    """sec + nanosec·1e-9 of stamps (ns) as the controller read them (core.sim_time.from_stamp),
    element by element."""
    return (keys // NS).astype(float) + (keys % NS).astype(float) * 1e-9


def _arm(parameters: dict[str, dict[str, Any]]) -> ArmModel:
    """The kinematics recorded in the simulator's parameters."""
    sim = {**defaults(SIM_NODE), **parameters[_SIM]}
    return ArmModel(tuple(sim["arm.link_lengths"]), tuple(sim["arm.link_masses"]))


def _timeline(
    events: list[tuple[int, Any]], ns: str, note: str | None
) -> tuple[dict[str, dict[str, Any]], list[tuple[float, str, dict[str, Any]]], list[str]]:
    """(parameters at the start, changes (t s, node, values), notes) of the run's nodes from the
    bag's /parameter_events (t_log ns, message); `note` is the recovery's, if any."""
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
    return parameters, changes, notes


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
    return _segments(rec.parameters, rec.changes, float(rec.samples.t[0]), float(rec.samples.t[-1]) + 1e-9)


def _segments(
    parameters: dict[str, dict[str, Any]],
    changes: list[tuple[float, str, dict[str, Any]]],
    t0: float,
    t_end: float,
) -> list[tuple[float, float, dict[str, Any], dict[str, Any]]]:
    """`segments` of a run whose samples span [t0, t_end)."""
    ctl = {**defaults(CONTROLLER_NODE), **parameters[_CONTROLLER]}
    sim = {**defaults(SIM_NODE), **parameters[_SIM]}
    out = []
    start = t0
    for t, node, changed in changes:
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


def _segment_settings(ctl: dict[str, Any], sim: dict[str, Any], contact_threshold: float | None) -> dict[str, Any]:
    """The keywords of `analyze` for a segment run with `ctl` and `sim`."""
    return {
        "contact_threshold": contact_threshold_from(sim) if contact_threshold is None else contact_threshold,
        "windows": task_windows_from(ctl, sim),
        "effort_limit": float(ctl["effort_limit"]),
    }


def _impedance(ctl: dict[str, Any]) -> Impedance:
    return Impedance(ctl["impedance.mass"], ctl["impedance.damping"], ctl["impedance.stiffness"])


def _with_run(
    report: Report,
    folder: Path,
    parts: int,
    i: int,
    span: tuple[float, float],
    ctl: dict[str, Any],
    sim: dict[str, Any],
    notes: list[str],
) -> Report:
    """`report` of segment `i` of `parts` with the run's metadata; `span`: (start, last sample) s."""
    # `imcic run` and `imcic paper` put the bag in RUN/bag: the run's name is the folder's.
    name = folder.parent.name if folder.name == "bag" else folder.name
    return replace(
        report,
        bag=str(folder),
        name=name if parts == 1 else f"{name}#{i}",
        segment=i,
        t_start=span[0],
        t_end=span[1],
        group="bag",
        law=str(ctl["law"]),
        payload_mass=float(sim["payload_mass"]),
        label=str(ctl["law"]),
        profile=profile_of(sim),
        notes=tuple(notes),
    )


def analyze_bag(
    path: Path | str, contact_threshold: float | None = None, namespace: str | None = None
) -> list[Report]:
    """One report per segment of the run in `path` (INTERFACE.md's keys, with the run's `bag`,
    `segment`, `t_start`, `t_end` and `notes`). `contact_threshold` (N): F_e,y above it is
    contact; None takes `analysis.default_contact_threshold` of each segment's recorded
    `noise.force` and `sensors.force_resolution`. `namespace`: the run's, as in `read_recording`.

    The bag is read twice, its parameter events first (only the chunks that hold them), then its
    sensor topics, paired and analysed block by block (`analysis.streaming`): the memory does not
    grow with the run, and the reports are those of `analyze_segments`, bit for bit. A bag whose
    stamps go back in time on a topic, or whose samples come exactly evenly spaced, is analysed
    by `analyze_segments` instead (the same reports, the memory of the whole run)."""
    try:
        return _analyze_streaming(path, contact_threshold, namespace)
    except (_NotInOrder, NotStreamable):
        return [r for r, _ in analyze_segments(path, contact_threshold, namespace)]


def analyze_segments(
    path: Path | str, contact_threshold: float | None = None, namespace: str | None = None
) -> list[tuple[Report, Samples]]:
    """(report, samples) per segment of the run in `path`; `contact_threshold` and `namespace` as
    in `analyze_bag`. The whole run is held in memory (`read_recording`), for plots."""
    rec = read_recording(path, namespace)
    reports: list[tuple[Report, Samples]] = []
    parts = segments(rec)
    for i, (start, end, ctl, sim) in enumerate(parts):
        part = rec.samples.slice(start, end)
        if len(part.t) < 3:
            continue
        report = analyze(part, _impedance(ctl), **_segment_settings(ctl, sim, contact_threshold))
        span = (start, min(end, float(rec.samples.t[-1])))
        reports.append((_with_run(report, rec.path, len(parts), i, span, ctl, sim, rec.notes), part))
    return reports


class _NotInOrder(ImcicError):
    """A message whose stamp is older than samples already analysed: the bag is not streamable."""


#: How far (ns of stamps) a topic may fall behind the others before its samples are taken as
#: missing (a later message for them makes the bag `_NotInOrder`): a recorder lags by ~1 s.
_LAG_NS = 10 * NS
#: Messages read between two pairings of what has come.
_PAIR_EVERY = 8192


class _Pairing:
    """The sensor messages of a run paired by stamp as they are read, in stamp order: a stamp is
    done when every topic has gone past it (or fallen _LAG_NS behind the others); of a stamp
    recorded more than once the last message counts, as in `read_recording`."""

    def __init__(self, truth: bool) -> None:
        self.kinds = ("joints", "wrench", "reference", *(("truth",) if truth else ()))
        self.pending: dict[str, dict[int, Sequence[float]]] = {k: {} for k in _WIDTHS}
        self.newest = dict.fromkeys(_WIDTHS, -1)
        self.done = -1  # every stamp below this has been handed on
        self.truth_missing = 0
        self.samples = 0

    def add(self, kind: str, stamp: int, row: Sequence[float]) -> None:
        if stamp < self.done:
            raise _NotInOrder(f"a {kind} message stamped {stamp} ns after the samples up to {self.done} ns")
        self.pending[kind][stamp] = row
        if stamp > self.newest[kind]:
            self.newest[kind] = stamp

    def take(self, final: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
        """(stamps, joints, wrench, reference, truth (NaN where none)) of the stamps now done."""
        if final:
            limit = max(max(self.newest.values()) + 1, self.done)
        else:
            ahead = max(self.newest[k] for k in self.kinds)
            limit = min(max(self.newest[k], ahead - _LAG_NS) for k in self.kinds) if ahead >= 0 else -1
        if limit <= self.done:
            return None
        self.done = limit
        taken = {k: {s: r for s, r in d.items() if s < limit} for k, d in self.pending.items()}
        for k, d in taken.items():
            for stamp in d:
                del self.pending[k][stamp]
        js, wr, ref, gt = taken["joints"], taken["wrench"], taken["reference"], taken["truth"]
        keys = sorted(s for s in js if s in wr and s in ref)
        if not keys:
            return None
        self.samples += len(keys)
        nan = (np.nan,) * 6
        truth = [gt.get(s, nan) for s in keys]
        if "truth" in self.kinds:
            self.truth_missing += sum(1 for s in keys if s not in gt)
        return (
            np.array(keys, dtype=np.int64),
            np.array([js[s] for s in keys], dtype=float).reshape(-1, 6),
            np.array([wr[s] for s in keys], dtype=float).reshape(-1, 2),
            np.array([ref[s] for s in keys], dtype=float).reshape(-1, 6),
            np.array(truth, dtype=float).reshape(-1, 6),
        )


class _Segments:
    """Samples routed into the segments of a run, each analysed as it comes (StreamingAnalysis)."""

    def __init__(
        self,
        parameters: dict[str, dict[str, Any]],
        changes: list[tuple[float, str, dict[str, Any]]],
        arm: ArmModel,
        truth: bool,
        contact_threshold: float | None,
    ) -> None:
        self.parameters, self.changes, self.arm, self.truth = parameters, changes, arm, truth
        self.contact_threshold = contact_threshold
        self.parts: list[tuple[float, float, dict[str, Any], dict[str, Any]]] = []
        self.streams: dict[int, StreamingAnalysis] = {}
        self.t0: float | None = None
        self.t_last = 0.0
        self._held: tuple[np.ndarray, ...] | None = None  # the last sample: its τ is the next one's effort

    def add(self, taken: tuple[np.ndarray, ...], final: bool = False) -> None:
        if self._held is not None:
            taken = tuple(np.concatenate([a, b]) for a, b in zip(self._held, taken))
        keys, js, wr, ref, gt = taken
        if not len(keys):
            return
        n = len(keys) if final else len(keys) - 1
        self._held = tuple(a[n:] for a in taken)
        if n == 0:
            return
        effort = js[:, 4:6]
        tau = effort[1 : n + 1] if not final else np.vstack([effort[1:], effort[-1:]])
        keys, js, wr, ref, gt = (a[:n] for a in (keys, js, wr, ref, gt))
        t = _times(keys)
        x, dx = self.arm.tip_states(js[:, 0:2].copy(), js[:, 2:4].copy())
        if self.truth:
            x_true, dx_true = self.arm.tip_states(gt[:, 0:2].copy(), gt[:, 2:4].copy())
            f_true = gt[:, 4:6].copy()
        else:
            x_true = dx_true = f_true = np.zeros((0, 2))
        reference = (ref[:, 0:2].copy(), ref[:, 2:4].copy(), ref[:, 4:6].copy())
        block = Block(t, x, dx, wr, *reference, tau, x_true, dx_true, f_true)
        if self.t0 is None:
            self.t0 = float(t[0])
            self.parts = _segments(self.parameters, self.changes, self.t0, np.inf)
        self.t_last = float(t[-1])
        bounds = np.array([start for start, _, _, _ in self.parts[1:]])
        which = np.searchsorted(bounds, t, side="right")  # start <= t < end
        for i in np.unique(which).tolist():
            if i not in self.streams:
                _, _, ctl, sim = self.parts[i]
                self.streams[i] = StreamingAnalysis(
                    _impedance(ctl), truth=self.truth, **_segment_settings(ctl, sim, self.contact_threshold)
                )
            sel = which == i
            self.streams[i].add(Block(*(a[sel] if len(a) else a for a in block)))

    def flush(self) -> None:
        if self._held is not None and len(self._held[0]):
            held, self._held = self._held, None
            self.add(held, final=True)


def _analyze_streaming(path: Path | str, contact_threshold: float | None, namespace: str | None) -> list[Report]:
    from rosbags.highlevel import AnyReader

    folder, note = open_bag(path)
    try:
        with AnyReader([folder], default_typestore=typestore()) as reader:
            run = _RunTopics(folder, reader, namespace)
            events = [
                (t_log, reader.deserialize(raw, conn.msgtype))
                for conn, t_log, raw in reader.messages(connections=run.event_connections)
            ] if run.event_connections else []
            parameters, changes, notes = _timeline(events, run.namespace, note)
            pairing = _Pairing(run.has_truth)
            parts = _Segments(parameters, changes, _arm(parameters), run.has_truth, contact_threshold)
            for count, (conn, t_log, raw) in enumerate(reader.messages(connections=run.sensor_connections), 1):
                pairing.add(*run.decode(reader, conn, t_log, raw))
                if count % _PAIR_EVERY == 0 and (taken := pairing.take()) is not None:
                    parts.add(taken)
            if (taken := pairing.take(final=True)) is not None:
                parts.add(taken)
            parts.flush()
    except (ImcicError, NotStreamable):
        raise
    except Exception as err:  # rosbags' own errors: a broken or foreign file
        raise BagError(f"cannot read {folder}: {err}") from err
    _enough(folder, pairing.samples)
    if pairing.truth_missing:
        notes.append(
            f"{run.truth_topic} has no message for {pairing.truth_missing} of {pairing.samples} samples: "
            "sigma_true leaves them out"
        )
    assert parts.t0 is not None
    real = _segments(parameters, changes, parts.t0, parts.t_last + 1e-9)
    reports = []
    for i, (start, end, ctl, sim) in enumerate(real):
        stream = parts.streams.get(i)
        if stream is None or stream.n < 3:
            continue
        span = (start, min(end, parts.t_last))
        reports.append(_with_run(stream.report(), folder, len(real), i, span, ctl, sim, notes))
    return reports
