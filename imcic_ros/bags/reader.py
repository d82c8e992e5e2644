"""Reading a recorded run: opening (and recovering) its bag and decoding it into samples,
with its parameter timeline (`timeline`).

- The parameter events are read first (a small topic): the controller's parameters say how it
  read its measurements (`controller_inputs`): the joints' names, the wrench pairing, the F/T
  offset and frame, and the task time of its references.
- The samples pair /joint_states, /imcic/reference (stamped with the state it answers) and
  /ft_sensor/wrench: by stamp, or with `wrench.pairing` latest the nearest wrench within
  `wrench.max_age`; x and ẋ come from the joint state through the kinematics recorded in the
  simulator's parameters (`arm.link_lengths`); F_e is the force in base_link after
  `ft.offset`; τ_k is the effort of state k+1 (the torque applied after state k); t is the
  stamp's time, or the task time where the references carry one that is not the stamp.
- When the bag has /imcic/ground_truth (optional: older bags do not), the truth of each
  sample is the message of the same stamp: x_true, ẋ_true from its q, q̇ through the same
  kinematics, F_e,true from its effort [x, y]; a sample without one has NaN truth.
- A bag whose recorder was killed is recovered first (`bags.recovery.open_bag`).
- A run recorded under a namespace (/arm2/joint_states ..., the parameters of
  /arm2/imcic_controller and /arm2/imcic_sim) is read the same way; the namespace is found
  from the topics, and a bag that holds runs under several namespaces needs one named.
"""

from __future__ import annotations

from array import array
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from imcic_ros.analysis import Samples
from imcic_ros.bags.controller_inputs import ControllerInputs, TaskClock, base_forces, input_notes
from imcic_ros.bags.recovery import BagError, open_bag
from imcic_ros.bags.timeline import arm_of, parameter_timeline, segment_spans
from imcic_ros.bags.writer import GROUND_TRUTH_TOPIC, ground_truth_topic, run_namespaces, run_topics, typestore
from imcic_ros.core.arm import ArmModel
from imcic_ros.core.measurements import JointMap
from imcic_ros.core.sim_time import NS_PER_S as NS
from imcic_ros.errors import ImcicError
from imcic_ros.interface import PARAMETER_EVENTS, validated_namespace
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
    "WIDTHS",
    "Recording",
    "RunTopics",
    "read_recording",
    "require_samples",
    "run_reader",
    "segments",
    "stamp_times",
]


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
    task: TaskClock = field(default_factory=TaskClock)  # the tasks of the run (their origins)

    @property
    def task_origin_ns(self) -> int:
        """The stamp (ns) of the samples' time 0: the first task's origin, 0 for the stamps' time."""
        return self.task.origin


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
    The whole run is held in memory (~0.7 MB per s of sim time); `analyze.analyze_bag` is not."""
    rows = {kind: _Rows(width) for kind, width in WIDTHS.items()}
    with run_reader(path, namespace) as (folder, reader, run):
        for conn, t_log, raw in reader.messages(connections=run.sensor_connections):
            kind, stamp, row = run.decode(reader, conn, t_log, raw)
            rows[kind].add(stamp, row)
    note = run.note
    ns, counts, truth_topic = run.namespace, run.counts, run.truth_topic
    (jt, jv), (wt, wv), (rt, rv) = rows["joints"].table(), rows["wrench"].table(), rows["reference"].table()
    keys, at_wrench, unpaired = run.inputs.paired(jt, wt, rt)
    require_samples(folder, len(keys))
    r = rv[np.searchsorted(rt, keys)]
    clock = TaskClock()
    clock.see(keys, r[:, 6])
    parameters, changes, notes = run.timeline(clock.origin)
    arm = arm_of(parameters)
    t = stamp_times(keys - clock.origin if clock.origin else keys)
    js_rows = jv[np.searchsorted(jt, keys)]
    q, dq, effort = js_rows[:, 0:2].copy(), js_rows[:, 2:4].copy(), js_rows[:, 4:6]
    x, dx = arm.tip_states(q, dq)
    tau = np.vstack([effort[1:], effort[-1:]])  # effort of k+1 = the torque applied after k
    f_ext = base_forces(wv[at_wrench], q, t, parameters, changes)
    notes += input_notes(run.inputs, parameters, changes, clock, unpaired, len(keys))
    truth = _truth(arm, keys, rows["truth"], notes, truth_topic)
    samples = Samples(
        t,
        x,
        dx,
        f_ext,
        r[:, 0:2].copy(),
        r[:, 2:4].copy(),
        r[:, 4:6].copy(),
        tau,
        *truth,
    )
    return Recording(folder, samples, q, dq, parameters, changes, counts, note is not None, notes, ns, clock)


@contextmanager
def run_reader(path: Path | str, namespace: str | None = None) -> Iterator[tuple[Path, Any, RunTopics]]:
    """(folder, rosbags reader, `RunTopics`) of the run in the bag at `path`, recovered first
    if needed (`namespace` as in `read_recording`); rosbags' own errors, of a broken or foreign
    file, raised as BagError."""
    from rosbags.highlevel import AnyReader

    folder, note = open_bag(path)
    try:
        with AnyReader([folder], default_typestore=typestore()) as reader:
            yield folder, reader, RunTopics(folder, reader, namespace, note)
    except ImcicError:
        raise
    except Exception as err:  # rosbags' own errors: a broken or foreign file
        raise BagError(f"cannot read {folder}: {err}") from err


#: The rows kept of each sensor topic: joints (q, q̇, effort), wrench (F_e x, y), reference
#: (x_d, ẋ_d, ẍ_d, task time ns: exact up to 2^53 ns, 104 days), truth (q, q̇, F_e of
#: /imcic/ground_truth).
WIDTHS = {"joints": 6, "wrench": 2, "reference": 7, "truth": 6}


class RunTopics:
    """The run's topics in an open bag: its namespace, connections and counts, its parameter
    events (read at once: the decoding needs the controller's `joints`), how the controller
    read its inputs, and the decoding of its sensor messages into (kind, stamp ns, row).
    `note`: the recovery's, if any."""

    def __init__(self, folder: Path, reader: Any, namespace: str | None, note: str | None = None) -> None:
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
        self.events = [
            (t_log, reader.deserialize(raw, conn.msgtype))
            for conn, t_log, raw in reader.messages(connections=self.event_connections)
        ] if self.event_connections else []
        self.note = note  # the recovery's, if any
        self.inputs = ControllerInputs.of(*self.timeline()[:2])
        self._joints, self._truth_joints = self.inputs.joint_maps()

    def timeline(
        self, origin_ns: int = 0
    ) -> tuple[dict[str, dict[str, Any]], list[tuple[float, str, dict[str, Any]]], list[str]]:
        """`timeline.parameter_timeline` of the run, its changes timed from `origin_ns`."""
        return parameter_timeline(self.events, self.namespace, self.note, origin_ns)

    def decode(self, reader: Any, conn: Any, t_log: int, raw: bytes) -> tuple[str, int, Sequence[float]]:
        """(kind, stamp ns, row) of one message of the run's sensor topics."""
        kind = self.kinds[conn.topic]
        if kind == "joints":
            js = _read(reader, raw, conn.msgtype, read_joint_state, JointStateSample.of, t_log)
            i, j = _joints(js, self._joints, conn.topic, t_log)
            row = (js.position[i], js.position[j], js.velocity[i], js.velocity[j], js.effort[i], js.effort[j])
            return kind, js.sec * NS + js.nanosec, row
        if kind == "truth":
            gt = _read(reader, raw, conn.msgtype, read_joint_state, JointStateSample.of, t_log)
            i, j = _joints(gt, self._truth_joints, conn.topic, t_log)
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
        ref = (*p.positions[:2], *p.velocities[:2], *p.accelerations[:2], float(p.task_ns))
        if len(ref) != 7:
            raise BagError(
                f"a {conn.topic} message logged at {t_log / NS:.3f} s holds {ref}: need x, y of the "
                "reference's positions, velocities and accelerations"
            )
        return kind, p.sec * NS + p.nanosec, ref


def require_samples(folder: Path, n: int) -> None:
    if n < 3:
        raise BagError(f"{folder} holds {n} complete measurements (state, wrench and reference): too few")


def stamp_times(keys: np.ndarray) -> np.ndarray:
    """sec + nanosec·1e-9 of stamps (ns) as the controller read them (core.sim_time.from_stamp),
    element by element."""
    return (keys // NS).astype(float) + (keys % NS).astype(float) * 1e-9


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


def _joints(js: JointStateSample, joints: JointMap, topic: str, t_log: int) -> tuple[int, int]:
    """The indices of the run's two joints (the node's `joints` parameter, joint1 and joint2
    by default) in a joint state message, found as the controller finds them."""
    found = joints.measured(js.name, len(js.position), len(js.velocity))
    if found is None:
        raise BagError(
            f"a {topic} message logged at {t_log / NS:.3f} s names {list(js.name)} with {len(js.position)} "
            f"positions and {len(js.velocity)} velocities: need position and velocity of "
            f"{' and '.join(joints.joints)} (the `joints` parameter of the node that publishes it)"
        )
    i, j = found[0], found[1]  # the planar arm's two
    return i, j


class _Rows:
    """Rows of `width` floats by stamp (ns), kept compact while a bag is read (two flat arrays:
    ~8·(width + 1) bytes a message, where a dict of tuples took ~400): the reader's memory is
    the bag's size, not ten times it."""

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


def segments(rec: Recording) -> list[tuple[float, float, dict[str, Any], dict[str, Any]]]:
    """(start, end, controller parameters, sim parameters) between behaviour changes
    (`timeline.segment_spans` over the recording's samples)."""
    return segment_spans(rec.parameters, rec.changes, float(rec.samples.t[0]), float(rec.samples.t[-1]) + 1e-9)
