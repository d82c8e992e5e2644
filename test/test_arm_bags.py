"""A URDF arm's recorded run: a short Panda run through the nodes in lockstep, recorded by
recorder_node (its own ROS_DOMAIN_ID, localhost only, every process stopped by PID), then
`imcic analyze` (the in-process run's figures, and with --plots the paper's figures 7-9 of it),
the simulator's markers in the bag (the chain
from the forward kinematics, the wall plane, the force at the tool), `imcic animate` and
`imcic replay` of it."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from conftest import ProcessStarter
from geometry_msgs.msg import Vector3Stamped
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from ros_probe import Probe, exe
from sensor_msgs.msg import JointState

from imcic_ros.bags.arm_analyze import analyze_arm_bag, analyze_arm_segments, arm_task_runs
from imcic_ros.bags.arm_reader import read_arm_recording
from imcic_ros.bags.writer import BagWriter
from imcic_ros.cli import main
from imcic_ros.core.robot.tasks import PANDA, WallKnots, default_urdf_dir
from imcic_ros.experiment import reserved_domain
from imcic_ros.interface import (
    CONTROLLER_NODE,
    FORCE_ARROW_M_PER_N,
    IMPEDANCE_ERROR,
    IMPEDANCE_ERROR_ROTATIONAL,
    RECORDER_NODE,
    SIM_NODE,
)
from imcic_ros.nodes.replay_node import replay
from imcic_ros.sim.urdf.contact import WallPlane
from imcic_ros.sim.urdf.rotation_metrics import rotation_sigma
from imcic_ros.sim.urdf.task_run import (
    TaskRunSettings,
    run_sigma,
    run_task,
    set_up_task,
    task_metrics,
    task_phases,
    wall_press,
)
from sim_node.markers import MARKER_PERIOD_S

pytestmark = pytest.mark.ros

DURATION_S = 1.0
#: The Panda's task in a second: 1 cm above the table, pressed 3 cm into it from 0.1 s to 0.5 s
#: (first contact at ~0.2 s), then a 3 cm slide.
TASK = dataclasses.replace(PANDA, knots=WallKnots(times=(0.0, 0.1, 0.5, 0.6, 1.0), along=(0.0, 0.0, 0.0, 0.0, 0.03),
                                                  off=(0.01, 0.01, -0.03, -0.03, -0.03)))
SETTINGS = TaskRunSettings(payload_mass=6.0, duration=DURATION_S)
#: The same task on a pose: the tool's orientation held too (rx, ry, rz).
POSE_SETTINGS = dataclasses.replace(SETTINGS, space="pose")


def _record(out: Path, settings: TaskRunSettings) -> Path:
    """The bag of the task's run with `settings` through the nodes: recorder, controller and
    simulator with the in-process run's parameters."""
    import os

    out.mkdir()
    setup = set_up_task(TASK, default_urdf_dir(), settings)
    chain = {k: setup.values[k] for k in ("robot_description_file", "base_frame", "tool_frame", "locked_joints")}
    sim = {**chain, "task.space": settings.space, "payload_mass": settings.payload_mass, "duration": settings.duration,
           "wall.point": list(TASK.wall_point), "wall.normal": list(TASK.normal),
           "initial_positions": list(setup.values["nullspace.posture"]), "wait_for_subscribers": 2,
           "command_timeout": 10.0}
    params = out / "params.yaml"
    bag = out / "bag"
    # Plain data (no YAML anchors: rcl's parser refuses them).
    params.write_text(yaml.safe_dump(json.loads(json.dumps({
        SIM_NODE: {"ros__parameters": sim}, CONTROLLER_NODE: {"ros__parameters": setup.values},
        RECORDER_NODE: {"ros__parameters": {"output": str(bag)}}}))))
    starter = ProcessStarter(out)
    with reserved_domain(None) as domain:
        env = {**os.environ, "ROS_DOMAIN_ID": str(domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
               "ROS_LOG_DIR": str(out / "ros_log")}
        try:
            args = ["--ros-args", "--params-file", str(params)]
            rec = starter([*exe("recorder_node"), *args], env=env, name="recorder")
            starter([*exe("controller_node"), *args], env=env, name="controller")
            sim_proc = starter([*exe("sim_node"), *args], env=env, name="sim")
            assert sim_proc.wait(timeout=180) == 0, starter.log(sim_proc)
            assert starter.stop(rec) == 0, starter.log(rec)
        finally:
            starter.stop_all()
    return bag


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """The position task's bag."""
    yield _record(tmp_path_factory.mktemp("runs") / "panda", SETTINGS)


@pytest.fixture(scope="module")
def recorded_pose(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """The pose task's bag (six task axes)."""
    yield _record(tmp_path_factory.mktemp("runs") / "panda_pose", POSE_SETTINGS)


def _messages(bag: Path, topic: str) -> list[tuple[int, Any]]:
    (mcap,) = bag.glob("*.mcap")
    with mcap.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        return [(m.log_time, d) for _, _, m, d in reader.iter_decoded_messages(topics=[topic])]


def _stamp(header: Any) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def test_imcic_analyze_of_the_bag_gives_the_in_process_runs_figures(
    recorded: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = run_task(TASK, default_urdf_dir(), SETTINGS)
    expected = task_metrics(run, TASK)
    assert expected.first_contact_s is not None and 0.1 < expected.first_contact_s < 0.4
    (report,) = analyze_arm_bag(recorded)
    assert report.samples == len(run.t) and report.axes == ("x", "y", "z") and report.robot == "panda"
    # From the truth (the plant's contact force, as the in-process run takes it): bit for bit.
    assert report.metrics_true == expected
    # From the controller's measurements: the F/T force in panda_link8 rotated by the model's
    # R(q) differs from the plant's contact force in the last bits only.
    for field in dataclasses.fields(expected):
        np.testing.assert_allclose(getattr(report.metrics, field.name), getattr(expected, field.name),
                                   rtol=1e-9, atol=1e-9, err_msg=field.name)
    got = report.to_json()
    assert got["kind"] == "urdf" and got["metrics"]["sigma_rms_contact"] == list(report.metrics.sigma_rms_contact)
    assert main(["analyze", str(recorded)]) == 0
    text = capsys.readouterr().out
    assert text.startswith("panda: panda (panda_link8), imc_tde, payload 6 kg, 1001 samples 0.000-1.000 s")
    assert "σ RMS contact: x" in text and "from the true state and force:" in text


#: The files `imcic analyze BAG --plots DIR` writes of the Panda's run.
PANDA_FIGURES = ("panda_fig7_paths.png", "panda_fig8_force.png", "panda_fig9_sigma.png")


def test_imcic_analyze_plots_draws_the_paper_figures_of_the_bags_analysis(
    recorded: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """--plots on a URDF arm's bag: the figures 7-9 of `imcic paper --robot` (robot_figures),
    drawn from the bag's segment, in the recorded wall's axes; what is drawn is the analysis'."""
    from matplotlib.image import imread

    from imcic_ros.paper import robot_figures

    drawn: dict[str, list[list[Any]]] = {}  # per figure, per axis: its lines
    save = robot_figures.save_figure

    def keep(fig: Any, path: Path) -> Path:
        drawn[path.name] = [list(ax.get_lines()) for ax in fig.axes]
        drawn[path.name + " xlim"] = [ax.get_xlim() for ax in fig.axes]
        return save(fig, path)

    monkeypatch.setattr(robot_figures, "save_figure", keep)
    out = tmp_path / "plots"
    assert main(["analyze", str(recorded), "--plots", str(out)]) == 0
    printed = capsys.readouterr()
    assert printed.out.startswith("panda: panda (panda_link8), imc_tde")
    assert printed.err.strip().splitlines()[-1] == "wrote " + ", ".join(str(out / name) for name in PANDA_FIGURES)
    assert sorted(p.name for p in out.iterdir()) == sorted(PANDA_FIGURES)
    for name in PANDA_FIGURES:
        image = imread(out / name)
        assert image.shape[0] > 300 and image.shape[1] > 500, (name, image.shape)
        assert image[..., :3].std() > 0.05, f"{name} has nothing drawn"
    ((report, part),) = analyze_arm_segments(recorded)
    first = report.metrics.first_contact_s
    assert first is not None
    # Fig. 7: the reference 1 cm off the wall, then 3 cm into it, along the task's slide.
    p, n = np.array(report.wall_point), np.array(report.wall_normal)
    desired, path, wall = drawn["panda_fig7_paths.png"][0]
    np.testing.assert_allclose(desired.get_xdata(), (part.measured.xd - p) @ np.array(TASK.slide), rtol=0, atol=1e-12)
    np.testing.assert_allclose(desired.get_ydata(), -((part.measured.xd - p) @ n), rtol=0, atol=1e-12)
    np.testing.assert_allclose(path.get_ydata(), -((part.measured.x - p) @ n), rtol=0, atol=1e-12)
    assert desired.get_ydata()[0] == pytest.approx(-0.01) and max(desired.get_ydata()) == pytest.approx(0.03)
    assert path.get_label() == "panda: Proposed (IMC+TDE)" and wall.get_label() == "wall"
    # Fig. 8: the force into the recorded wall, its first positive sample the report's first contact.
    press = wall_press(part.measured, WallPlane(report.wall_point, report.wall_normal))
    for (line,) in drawn["panda_fig8_force.png"]:
        np.testing.assert_allclose(line.get_ydata(), press, rtol=0, atol=1e-9)
        assert line.get_xdata()[np.argmax(line.get_ydata() > 0.0)] == first
    assert drawn["panda_fig8_force.png xlim"][1] == pytest.approx((first - 0.05, first + 0.5))
    # Fig. 9: |σ| of the segment per base axis, whose RMS in contact is the report's.
    contact = task_phases(part.measured, WallPlane(report.wall_point, report.wall_normal)).contact
    sigma = np.abs(run_sigma(part.measured))
    for axis, (line, contact_line) in enumerate(drawn["panda_fig9_sigma.png"]):
        np.testing.assert_array_equal(line.get_ydata(), np.maximum(sigma[:, axis], robot_figures.FLOOR))
        drawn_rms = np.sqrt(np.mean(np.asarray(line.get_ydata())[contact] ** 2))
        assert drawn_rms == pytest.approx(report.metrics.sigma_rms_contact[axis], rel=1e-9)
        assert contact_line.get_xdata()[0] == first


def test_imcic_analyze_plots_of_a_planar_and_a_urdf_bag_writes_both_sets(
    recorded: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A planar bag beside the Panda's: the planar figures as from the planar bag alone, byte
    for byte, and the Panda's beside them in the same folder."""
    from imcic_ros.synthetic_bag import simulate_and_write

    planar = tmp_path / "planar"
    simulate_and_write(planar, 1.5, markers=False)  # the arm moves from 1 s on
    alone, both = tmp_path / "alone", tmp_path / "both"
    assert main(["analyze", str(planar), "--plots", str(alone)]) == 0
    capsys.readouterr()
    assert main(["analyze", str(planar), str(recorded), "--plots", str(both)]) == 0
    printed = capsys.readouterr()
    assert "panda: panda (panda_link8)" in printed.out and "| planar |" in printed.out
    planar_figures = ("paths.png", "force.png", "sigma.png")
    assert sorted(p.name for p in alone.iterdir()) == sorted(planar_figures)
    assert sorted(p.name for p in both.iterdir()) == sorted(planar_figures + PANDA_FIGURES)
    assert printed.err.strip().splitlines()[-1] == "wrote " + ", ".join(
        str(both / name) for name in planar_figures + PANDA_FIGURES)
    for name in planar_figures:
        assert (both / name).read_bytes() == (alone / name).read_bytes(), name


def test_imcic_analyze_of_a_pose_bag_gives_the_sigma_the_controller_published_on_both_topics(
    recorded_pose: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """task.space pose: the six axes read (the wrench's moment, the orientation rows), σ of the
    position rows as on the position task and of the rotational rows in N·m beside it. The
    controller publishes σ with ẍ ≈ (ẋ_k − ẋ_{k−1})/Δt, the analysis takes ẍ by central
    differences (`task_run.run_sigma`): the two differ by Md (ẍ_live − ẍ_central) alone."""
    run = run_task(TASK, default_urdf_dir(), POSE_SETTINGS)
    (report,) = analyze_arm_bag(recorded_pose)
    assert report.axes == ("x", "y", "z", "rx", "ry", "rz") and report.samples == len(run.t)
    assert report.rotation is not None and report.rotation_true is not None
    # The position rows' figures from the truth are the in-process pose run's, bit for bit, and
    # so is its orientation error (the truth's e_R about the controller's R_d).
    assert report.metrics_true == task_metrics(run, TASK)
    assert run.orientation_error is not None
    error = np.linalg.norm(run.orientation_error, axis=1)
    assert report.rotation_true.orientation_error_max_rad == error.max() > 0.0
    assert report.rotation_true.orientation_error_rms_rad == np.sqrt(np.mean(error * error))
    # σ per sample against what the controller published, by stamp (ms on the lockstep grid).
    rec = read_arm_recording(recorded_pose)
    (part,) = arm_task_runs(rec)
    assert part.rotation is not None
    ms = np.round(rec.t * 1e3).astype(int).tolist()
    published = []
    for topic in ("/" + IMPEDANCE_ERROR, "/" + IMPEDANCE_ERROR_ROTATIONAL):
        by_ms = {_stamp(m.header) // 1_000_000: (m.vector.x, m.vector.y, m.vector.z)
                 for _, m in _messages(recorded_pose, topic)}
        assert sorted(by_ms) == ms, topic
        published.append(np.array([by_ms[k] for k in ms]))
    sigma_pub = np.hstack(published)
    dx = rec.dx
    ddx_live = np.vstack([np.zeros((1, 6)), np.diff(dx, axis=0) / np.diff(rec.t)[:, None]])
    mass = np.array(rec.controller.settings.law_config.impedance.mass)
    expected = sigma_pub + mass * (ddx_live - np.gradient(dx, SETTINGS.period, axis=0))
    got = np.hstack([run_sigma(part.measured), rotation_sigma(part.rotation)])
    assert np.abs(sigma_pub[:, 3:]).max() > 1e-3 and np.abs(sigma_pub[:, :3]).max() > 1e-2
    np.testing.assert_allclose(got, expected, rtol=0.0, atol=1e-9)
    # The report's figures are those σ's in the position rows' phases.
    phases = task_phases(part.measured, TASK)
    assert phases.first_contact_s is not None and phases.contact.any()
    for name, rows, figures in (("translational", slice(0, 3), report.metrics),
                                ("rotational", slice(3, 6), report.rotation)):
        for phase, mask in (("free", phases.free), ("contact", phases.contact)):
            want = expected[mask, rows]
            np.testing.assert_allclose(getattr(figures, f"sigma_rms_{phase}"), np.sqrt(np.mean(want**2, axis=0)),
                                       rtol=1e-9, atol=1e-12, err_msg=f"{name} {phase}")
            np.testing.assert_allclose(getattr(figures, f"sigma_max_{phase}"), np.abs(want).max(axis=0),
                                       rtol=1e-9, atol=1e-12, err_msg=f"{name} {phase}")
    # What imcic analyze prints and writes.
    assert main(["analyze", str(recorded_pose), "--json"]) == 0
    (written,) = json.loads(capsys.readouterr().out)["runs"]
    assert written["axes"] == list(report.axes)
    assert written["rotation"]["sigma_rms_contact"] == list(report.rotation.sigma_rms_contact)
    assert written["rotation_true"]["orientation_error_max_rad"] == report.rotation_true.orientation_error_max_rad
    assert main(["analyze", str(recorded_pose)]) == 0
    text = capsys.readouterr().out
    rx, ry, rz = report.rotation.sigma_rms_contact
    assert f"  σ RMS contact: rx {rx:.4g}, ry {ry:.4g}, rz {rz:.4g} N·m" in text
    assert "  σ RMS contact: x " in text and "orientation error |e_R| max" in text
    with capsys.disabled():
        print(f"\npose bag: |σ − (σ published + Md Δẍ)| max {np.abs(got - expected).max():.3g} (N, N·m), "
              f"|Md Δẍ| max {np.abs(expected - sigma_pub).max():.3g}")


def test_a_pose_bags_moment_is_read_and_rotated_into_the_base_as_the_controller_does(
    recorded_pose: Path, tmp_path: Path
) -> None:
    """The simulator's contact has no moment (it touches the tool at its origin): the bag's
    copy with a moment T (N·m, tool frame) in every wrench moves σ on rx, ry, rz by −R(q) T and
    leaves the position rows alone."""
    from rosbags.rosbag2 import Reader

    moment = np.array([0.3, -0.2, 0.1])
    copy = BagWriter(tmp_path / "bag")
    store = copy.types
    with Reader(recorded_pose) as reader:
        for conn in reader.connections:
            copy.add(conn.topic, conn.msgtype)
        for conn, t_ns, raw in reader.messages():
            if conn.topic == "/ft_sensor/wrench":
                msg = store.deserialize_cdr(raw, conn.msgtype)
                msg.wrench.torque.x, msg.wrench.torque.y, msg.wrench.torque.z = moment.tolist()
                raw = bytes(store.serialize_cdr(msg, conn.msgtype))
            copy.write(conn.topic, t_ns, raw)
    copy.close()
    (base,), (moved,) = (arm_task_runs(read_arm_recording(bag)) for bag in (recorded_pose, tmp_path / "bag"))
    assert base.rotation is not None and moved.rotation is not None
    model = read_arm_recording(recorded_pose).controller.settings.model
    turned = np.array([model.tool_state(q, np.zeros_like(q)).rotation @ moment for q in base.measured.q])
    np.testing.assert_array_equal(base.rotation.moment, 0.0)
    np.testing.assert_allclose(moved.rotation.moment, turned, rtol=0.0, atol=1e-15)
    np.testing.assert_allclose(rotation_sigma(moved.rotation) - rotation_sigma(base.rotation), -turned, rtol=0.0,
                               atol=1e-12)
    np.testing.assert_array_equal(run_sigma(moved.measured), run_sigma(base.measured))


def test_the_simulators_markers_draw_the_urdf_chain_the_wall_plane_and_the_force(recorded: Path) -> None:
    arrays = _messages(recorded, "/imcic/markers")
    assert len(arrays) == round(DURATION_S / MARKER_PERIOD_S) + 1
    # The arrays and the truth by stamp (a log time is the last /clock before it: not the step's).
    truth = {_stamp(m.header): m for _, m in _messages(recorded, "/imcic/ground_truth")}
    arm = TASK.arm(default_urdf_dir())
    pressed = 0
    for _, a in arrays:
        parts = {m.ns: m for m in a.markers}
        assert set(parts) == {"wall", "links", "joints", "tip", "reference", "force"}
        assert {m.header.frame_id for m in a.markers} == {"panda_link0"}
        gt = truth[_stamp(a.markers[0].header)]
        chain = np.array([[p.x, p.y, p.z] for p in parts["links"].points])
        np.testing.assert_allclose(chain, arm.joint_origins(np.array(gt.position)), atol=1e-12)
        assert len(parts["joints"].points) == 8 and len(chain) == 9
        f = np.array(gt.effort[:3])
        if np.any(f):
            pressed += 1
            head = parts["force"].points[1]
            np.testing.assert_allclose([head.x, head.y, head.z], chain[-1] + FORCE_ARROW_M_PER_N * f, atol=1e-12)
    assert pressed > len(arrays) / 2  # the arrow is drawn while the tool presses
    wall = parts["wall"]
    assert wall.action == 0 and wall.pose.position.z == pytest.approx(TASK.wall_point[2] - 0.005)
    assert (wall.pose.orientation.w, wall.pose.orientation.x) == (1.0, 0.0)  # the plate's z is the normal, +z


def test_imcic_animate_draws_the_arm_from_its_kinematics(recorded: Path, tmp_path: Path) -> None:
    out = tmp_path / "panda.gif"
    assert main(["animate", str(recorded), "--out", str(out), "--frame-period", "0.1", "--quiet"]) == 0
    from PIL import Image

    with Image.open(out) as im:
        assert im.n_frames == round(DURATION_S / 0.1) + 1
        assert im.size == (960, 720)


def test_imcic_animate_draws_a_pose_run_with_the_rotational_sigma(recorded_pose: Path, tmp_path: Path) -> None:
    out = tmp_path / "panda_pose.gif"
    assert main(["animate", str(recorded_pose), "--out", str(out), "--frame-period", "0.25", "--quiet"]) == 0
    from PIL import Image

    with Image.open(out) as im:
        assert im.n_frames == round(DURATION_S / 0.25) + 1


def test_imcic_replay_republishes_the_urdf_runs_topics(
    recorded: Path, probe: Probe, ros_env: dict[str, str]
) -> None:
    states = probe.record(JointState, "/joint_states")
    counts = replay(recorded, rate=20.0, topics=["/joint_states"], clock=False, wait_for_subscribers=5.0)
    assert counts["/joint_states"] == len(_messages(recorded, "/joint_states"))
    assert probe.spin_until(lambda: len(states) == counts["/joint_states"], 30.0)
    assert tuple(states[-1].name) == tuple(f"panda_joint{i}" for i in range(1, 8))


def test_imcic_replay_republishes_a_pose_runs_rotational_sigma(
    recorded_pose: Path, probe: Probe, ros_env: dict[str, str]
) -> None:
    topic = "/" + IMPEDANCE_ERROR_ROTATIONAL
    sigmas = probe.record(Vector3Stamped, topic)
    counts = replay(recorded_pose, rate=20.0, topics=[topic], clock=False, wait_for_subscribers=5.0)
    recorded = _messages(recorded_pose, topic)
    assert counts[topic] == len(recorded) == round(DURATION_S / SETTINGS.period) + 1
    assert probe.spin_until(lambda: len(sigmas) == counts[topic], 30.0)
    assert [(m.vector.x, m.vector.y, m.vector.z) for m in sigmas] == [(m.vector.x, m.vector.y, m.vector.z)
                                                                      for _, m in recorded]
