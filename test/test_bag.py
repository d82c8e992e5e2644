"""Bags written here with the project's BagWriter and read back by `imcic_ros.bags`: the ground
truth when the bag has it, the contact threshold and the task windows from the recorded
parameters, and older bags without /imcic/ground_truth. No ROS process: rosbags only."""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from imcic_ros.analysis import Report, Samples, TaskWindows, analyze, default_contact_threshold
from imcic_ros.bags import BagError, analyze_bag, analyze_segments
from imcic_ros.bags.writer import GROUND_TRUTH_TOPIC, TOPICS, BagWriter, typestore
from imcic_ros.cli import main
from imcic_ros.core.arm import ArmModel
from imcic_ros.core.impedance import Impedance
from imcic_ros.core.sim_time import from_stamp, to_stamp

N = 2500  # 0 … 2.499 s at 1 kHz
NOISE, RESOLUTION = 0.5, 0.125
#: The default task's knots compressed to 2 s: approach end 0.6 s, slide 0.8–1.4 s, retract 1.6 s.
TIMES = [0.0, 0.2, 0.6, 0.8, 1.4, 1.6, 1.8, 2.0]
WINDOWS = TaskWindows(0.6, 0.8, 1.4, 1.6)
T_ON = 0.5  # the true contact onset, s
LINKS = (0.35, 0.294)


def _run() -> dict[str, np.ndarray]:
    """A synthetic run: true joint motion and wall force, their measurement (noisy joints,
    noisy quantised force) and a reference."""
    k = np.arange(N)
    t = k * 1e-3
    q = np.column_stack([0.2 + 0.1 * np.sin(t), 1.5 + 0.2 * np.sin(2.0 * t)])
    dq = np.column_stack([0.1 * np.cos(t), 0.4 * np.cos(2.0 * t)])
    fy = np.clip(7500.0 * (t - T_ON), 0.0, 20.0)
    fy[t >= 2.2] = 0.0
    f = np.column_stack([np.zeros_like(t), fy])
    rng = np.random.default_rng(7)
    x, dx = ArmModel(LINKS, (11.17, 6.82)).tip_states(q, dq)
    return {
        "q": q,
        "dq": dq,
        "f": f,
        "q_meas": q + rng.normal(0.0, 1e-4, q.shape),
        "dq_meas": dq + rng.normal(0.0, 1e-2, dq.shape),
        "f_meas": np.round((f + rng.normal(0.0, NOISE, f.shape)) / RESOLUTION) * RESOLUTION,
        "tau": np.column_stack([np.sin(t), np.cos(t)]),
        "xd": x + 1e-3,
        "dxd": dx,
        "ddxd": np.zeros_like(x),
    }


def _parameter_event(store: Any, node: str, values: dict[str, Any]) -> bytes:
    """`node`'s ParameterEvent announcing `values` (float, list of floats or str) as new."""
    pv = store.types["rcl_interfaces/msg/ParameterValue"]

    def value(v: Any) -> Any:
        kind, dbl, txt, arr = (
            (8, 0.0, "", v) if isinstance(v, list) else (4, 0.0, v, []) if isinstance(v, str) else (3, v, "", [])
        )
        return pv(
            type=kind,
            bool_value=False,
            integer_value=0,
            double_value=float(dbl),
            string_value=txt,
            byte_array_value=np.zeros(0, dtype=np.uint8),
            bool_array_value=np.zeros(0, dtype=bool),
            integer_array_value=np.zeros(0, dtype=np.int64),
            double_array_value=np.array(arr, dtype=np.float64),
            string_array_value=[],
        )

    params = [store.types["rcl_interfaces/msg/Parameter"](name=n, value=value(v)) for n, v in values.items()]
    event = store.types["rcl_interfaces/msg/ParameterEvent"](
        stamp=store.types["builtin_interfaces/msg/Time"](sec=0, nanosec=0),
        node=node,
        new_parameters=params,
        changed_parameters=[],
        deleted_parameters=[],
    )
    return bytes(store.serialize_cdr(event, "rcl_interfaces/msg/ParameterEvent"))


def _write_bag(path: Path, truth: bool = True, truth_missing: Iterable[int] = ()) -> Path:
    """The run of `_run` as a bag of the recorder's topics; /imcic/ground_truth if `truth`,
    without its messages at the sample indices `truth_missing`."""
    r = _run()
    bag = BagWriter(path)
    store = bag.types
    ty = store.types
    topics = ["/joint_states", "/ft_sensor/wrench", "/imcic/reference", "/parameter_events"]
    for topic in [*topics, GROUND_TRUTH_TOPIC] if truth else topics:
        bag.add(topic, TOPICS[topic])
    sim = {"arm.link_lengths": list(LINKS), "noise.force": NOISE, "sensors.force_resolution": RESOLUTION}
    ctl = {"law": "pb_ic", "trajectory.times": TIMES}
    bag.write("/parameter_events", 0, _parameter_event(store, "/imcic_sim", sim))
    bag.write("/parameter_events", 0, _parameter_event(store, "/imcic_controller", ctl))
    missing = set(truth_missing)

    def header(k: int) -> Any:
        sec, nanosec = to_stamp(k * 1e-3)
        return ty["std_msgs/msg/Header"](stamp=ty["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec), frame_id="")

    def write(topic: str, msgtype: str, k: int, msg: Any) -> None:
        bag.write(topic, k * 1_000_000, bytes(store.serialize_cdr(msg, msgtype)))

    def joint_state(k: int, q: np.ndarray, dq: np.ndarray, effort: np.ndarray) -> Any:
        return ty["sensor_msgs/msg/JointState"](
            header=header(k), name=["joint1", "joint2"], position=q, velocity=dq, effort=effort
        )

    vec = ty["geometry_msgs/msg/Vector3"]
    for k in range(N):
        write(
            "/joint_states",
            "sensor_msgs/msg/JointState",
            k,
            joint_state(k, r["q_meas"][k], r["dq_meas"][k], r["tau"][k - 1] if k else np.zeros(2)),
        )
        wrench = ty["geometry_msgs/msg/Wrench"](
            force=vec(x=r["f_meas"][k, 0], y=r["f_meas"][k, 1], z=0.0), torque=vec(x=0.0, y=0.0, z=0.0)
        )
        write(
            "/ft_sensor/wrench",
            "geometry_msgs/msg/WrenchStamped",
            k,
            ty["geometry_msgs/msg/WrenchStamped"](header=header(k), wrench=wrench),
        )
        point = ty["trajectory_msgs/msg/JointTrajectoryPoint"](
            positions=r["xd"][k],
            velocities=r["dxd"][k],
            accelerations=r["ddxd"][k],
            effort=np.zeros(0),
            time_from_start=ty["builtin_interfaces/msg/Duration"](sec=0, nanosec=0),
        )
        write(
            "/imcic/reference",
            "trajectory_msgs/msg/JointTrajectory",
            k,
            ty["trajectory_msgs/msg/JointTrajectory"](header=header(k), joint_names=["x", "y"], points=[point]),
        )
        if truth and k not in missing:
            # The truth's effort is F_e [x, y], not torques; joint order reversed to check the names are used.
            gt = ty["sensor_msgs/msg/JointState"](
                header=header(k),
                name=["joint2", "joint1"],
                position=r["q"][k, ::-1].copy(),
                velocity=r["dq"][k, ::-1].copy(),
                effort=r["f"][k].copy(),
            )
            write(GROUND_TRUTH_TOPIC, "sensor_msgs/msg/JointState", k, gt)
    bag.close()
    return path


def _expected(truth: bool) -> Samples:
    """The samples the bag should read back as: the stamps' times, x and ẋ through the kinematics,
    τ_k the effort of state k+1."""
    r = _run()
    arm = ArmModel(LINKS, (11.17, 6.82))
    t = np.array([from_stamp(*to_stamp(k * 1e-3)) for k in range(N)])
    x, dx = arm.tip_states(r["q_meas"], r["dq_meas"])
    # State k carries the torque sent after state k-1: the effort of k+1 is tau[k]; the last repeats.
    tau = np.vstack([r["tau"][: N - 1], r["tau"][N - 2 : N - 1]])
    extra: dict[str, np.ndarray] = {}
    if truth:
        x_true, dx_true = arm.tip_states(r["q"], r["dq"])
        extra = {"x_true": x_true, "dx_true": dx_true, "f_true": r["f"]}
    return Samples(t, x, dx, r["f_meas"], r["xd"], r["dxd"], r["ddxd"], tau, **extra)


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("bags")
    return {
        "truth": _write_bag(root / "truth"),
        "old": _write_bag(root / "old", truth=False),
        "gaps": _write_bag(root / "gaps", truth_missing=range(1000, 1010)),
    }


def test_a_bag_with_ground_truth_reads_back_with_its_truth(bags: dict[str, Path]) -> None:
    ((report, samples),) = analyze_segments(bags["truth"])
    want = _expected(truth=True)
    assert samples.has_truth
    np.testing.assert_array_equal(samples.t, want.t)
    np.testing.assert_allclose(samples.x_true, want.x_true, rtol=0, atol=1e-15)
    np.testing.assert_allclose(samples.dx_true, want.dx_true, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(samples.f_true, want.f_true)
    np.testing.assert_array_equal(samples.f_ext, want.f_ext)
    np.testing.assert_array_equal(samples.tau, want.tau)
    # The threshold from the recorded sensor noise and resolution, the windows from the recorded knots.
    threshold = default_contact_threshold(NOISE, RESOLUTION)
    assert report.contact_threshold_n == pytest.approx(2.625)
    assert report.task_windows == TaskWindows(approach_end=0.6, slide_start=0.8, slide_end=1.4, retract_start=1.6)
    assert report.first_contact_s == pytest.approx(T_ON, abs=2e-3)
    assert report.law == "pb_ic" and report.notes == ()
    offline = analyze(want, Impedance(), contact_threshold=threshold, windows=WINDOWS)
    for key in ("first_contact_s", "impact_force_n", "contact_lost_s", "max_free_deviation_mm"):
        assert getattr(report, key) == pytest.approx(getattr(offline, key), rel=1e-12), key
    assert report.phases == offline.phases
    assert report.phases.rest == ((0.6, 0.8), (1.4, 1.6)) and report.phases.slide == ((0.8, 1.4),)
    assert report.sigma_true is not None and offline.sigma_true is not None
    for phase in offline.sigma:
        for kind in ("sigma", "sigma_true"):
            for stat in ("rms", "max"):
                got, want_stat = (getattr(getattr(r, kind)[phase], stat) for r in (report, offline))
                assert got == pytest.approx(want_stat, rel=1e-9), (kind, phase)
    # The measurement is noisy, the truth is not: σ from the truth is the smaller.
    true_rest, rest = report.sigma_true.rest.rms, report.sigma.rest.rms
    assert true_rest is not None and rest is not None and true_rest[0] < rest[0]


def test_a_bag_without_ground_truth_still_analyses_without_sigma_true(bags: dict[str, Path]) -> None:
    (old,) = analyze_bag(bags["old"])
    (new,) = analyze_bag(bags["truth"])
    assert old.sigma_true is None and new.sigma_true is not None
    assert "sigma_true" not in old.to_json() and "sigma_true" in new.to_json()
    assert old.sigma == new.sigma and old.first_contact_s == new.first_contact_s
    assert old.notes == ()


def test_samples_without_a_truth_message_are_left_out_of_sigma_true(bags: dict[str, Path]) -> None:
    ((report, samples),) = analyze_segments(bags["gaps"])
    assert samples.has_truth and np.isnan(samples.x_true[1000:1010]).all()
    assert np.isfinite(samples.x_true[:1000]).all() and np.isfinite(samples.x_true[1010:]).all()
    assert any("no message for 10 of 2500 samples" in n for n in report.notes or ())
    assert report.sigma_true is not None
    for phase in ("free", "impact", "contact", "rest", "slide"):
        rms = report.sigma_true[phase].rms
        assert rms is not None and np.isfinite(rms).all(), phase


def test_a_given_contact_threshold_overrides_the_recorded_one(bags: dict[str, Path]) -> None:
    (report,) = analyze_bag(bags["truth"], contact_threshold=0.0)
    assert report.contact_threshold_n == 0.0
    assert report.first_contact_s is not None and report.first_contact_s < 0.01  # force noise taken for contact


def test_imcic_analyze_reports_threshold_truth_and_phases(
    bags: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["analyze", str(bags["truth"]), "--json"]) == 0
    (run,) = json.loads(capsys.readouterr().out)["runs"]
    (report,) = analyze_bag(bags["truth"])
    assert run == report.to_json() and Report.from_json(run) == report  # the JSON is the report's
    assert run["contact_threshold_n"] == pytest.approx(2.625)
    assert set(run["sigma_true"]) == set(run["sigma"]) == {"free", "impact", "contact", "rest", "slide"}
    assert run["phases"]["slide"] == [[0.8, 1.4]] and run["phases"]["rest"] == [[0.6, 0.8], [1.4, 1.6]]
    assert main(["analyze", str(bags["truth"]), "--json", "--contact-threshold", "5"]) == 0
    (run,) = json.loads(capsys.readouterr().out)["runs"]
    assert run["contact_threshold_n"] == 5.0 and run["first_contact_s"] == pytest.approx(T_ON, abs=2e-3)
    assert main(["analyze", str(bags["old"])]) == 0
    assert "| run |" in capsys.readouterr().out


def test_a_ground_truth_without_the_force_is_refused(tmp_path: Path) -> None:
    bag = BagWriter(tmp_path / "bad")
    store = typestore()
    ty = store.types
    for topic in ("/joint_states", "/ft_sensor/wrench", "/imcic/reference", GROUND_TRUTH_TOPIC):
        bag.add(topic, TOPICS[topic])
    msg = ty["sensor_msgs/msg/JointState"](
        header=ty["std_msgs/msg/Header"](stamp=ty["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id=""),
        name=["joint1", "joint2"],
        position=np.zeros(2),
        velocity=np.zeros(2),
        effort=np.zeros(0),
    )
    bag.write(GROUND_TRUTH_TOPIC, 0, bytes(store.serialize_cdr(msg, "sensor_msgs/msg/JointState")))
    bag.close()
    with pytest.raises(BagError, match=r"has 0 efforts: its effort must be the true F_e"):
        analyze_bag(tmp_path / "bad")


def test_a_bag_cut_anywhere_is_recovered_up_to_the_cut_or_refused_with_a_bag_error(tmp_path: Path) -> None:
    # A killed recorder or a full disk cuts the MCAP file at any byte, also inside a record's
    # length fields: recovery keeps what came before, or says it cannot; nothing else escapes.
    import random
    import shutil

    from imcic_ros.bags.recovery import recover

    source = _write_bag(tmp_path / "whole")
    (mcap,) = source.glob("*.mcap")
    data = mcap.read_bytes()
    rng = random.Random(7)
    kept: list[int] = []
    for i in range(60):
        cut = tmp_path / f"cut{i}"
        cut.mkdir()
        (cut / "run.mcap").write_bytes(data[: rng.randrange(8, len(data))])
        try:
            kept.append(recover(cut))
        except BagError:
            kept.append(-1)
        shutil.rmtree(cut)
    assert any(n > 0 for n in kept)  # most cuts keep a prefix of the run


def test_a_metadata_yaml_that_names_a_topic_otherwise_is_refused_and_the_bag_reads_again_without_it(
    tmp_path: Path,
) -> None:
    # A reader takes the topics from metadata.yaml: one damaged letter in the ground truth's name
    # (a bit flipped by a disk or a copy) lost sigma_true without a word.
    bag = _write_bag(tmp_path / "run")
    (intact,) = analyze_bag(bag)
    assert intact.sigma_true is not None
    meta = bag / "metadata.yaml"
    meta.write_text(meta.read_text().replace(f"name: {GROUND_TRUTH_TOPIC}", "name: /imbic/ground_truth", 1))
    with pytest.raises(BagError, match=r"does not list the topics of the bag's MCAP file.*/imbic/ground_truth"):
        analyze_bag(bag)
    meta.rename(bag / "metadata.yaml.damaged")  # as the message says: rebuilt from the MCAP file
    (again,) = analyze_bag(bag)
    assert again.sigma_true == intact.sigma_true and again.sigma == intact.sigma


def test_a_nodes_own_use_sim_time_at_start_is_a_starting_value_not_a_change_of_the_run() -> None:
    # A recorder up before the controller hears rclpy's `use_sim_time` being set as the node
    # starts as a "changed" event; the run's changes are only what someone changed later.
    from types import SimpleNamespace as NS

    from imcic_ros.bags.timeline import parameter_timeline

    def param(name: str, kind: int, **value: Any) -> NS:
        return NS(name=name, value=NS(type=kind, **value))

    def event(stamp_s: int, new: list[NS], changed: list[NS]) -> NS:
        return NS(node="/imcic_controller", new_parameters=new, changed_parameters=changed,
                  stamp=NS(sec=stamp_s, nanosec=0))

    events = [
        (1, event(1_798_000_000, [], [param("use_sim_time", 1, bool_value=True)])),
        (2, event(0, [param("law", 4, string_value="imc_tde")], [])),
        (3, event(2, [], [param("state_timeout", 3, double_value=0.5)])),
    ]
    parameters, changes, _ = parameter_timeline(events, "/", None)
    assert parameters["/imcic_controller"]["use_sim_time"] is True
    assert changes == [(2.0, "/imcic_controller", {"state_timeout": 0.5})]
