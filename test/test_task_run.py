"""The paper's experiment on the Panda and the UR5, in process (imcic_ros/sim/urdf/task_run.py):
the proposed law on the tool's position (and on the Panda its pose) against the table, with the
6 kg payload and the 10 % model error. Each run is the whole 20 s task (~5 s here): `make check`
leaves this file out (test_pose_task.py has the pose's short runs)."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from imcic_ros.core.robot.tasks import PANDA, UR5
from imcic_ros.core.task_space import rotation_log
from imcic_ros.paper.robots import ROBOT_RUNS
from imcic_ros.sim.urdf.task_run import TaskRun, TaskRunSettings, describe, run_task, task_metrics

URDF = Path(__file__).resolve().parents[1] / "urdf"
PAYLOAD = TaskRunSettings(payload_mass=6.0)
POSE = replace(PAYLOAD, space="pose")


@pytest.fixture(scope="module")
def panda_with_payload() -> TaskRun:
    """The Panda's run with the payload, shared by the tests that read it (~5 s each)."""
    return run_task(PANDA, URDF, PAYLOAD)


@pytest.fixture(scope="module")
def panda_pose_with_payload() -> TaskRun:
    """The same run on the pose task (six axes, the orientation held about the start's)."""
    return run_task(PANDA, URDF, POSE)


@pytest.mark.parametrize("task", [PANDA, UR5], ids=lambda t: t.robot)
def test_the_proposed_law_holds_the_impedance_on_the_arm_with_the_payload(
    task: object, request: pytest.FixtureRequest
) -> None:
    run = request.getfixturevalue("panda_with_payload") if task is PANDA else run_task(task, URDF, PAYLOAD)  # type: ignore[arg-type]
    m = task_metrics(run, task)  # type: ignore[arg-type]
    print(f"\n{task.robot}: g·M̄x {run.mbar:.3f} kg in Λ {run.inertia_range[0]:.3f}-{run.inertia_range[1]:.3f} kg\n"  # type: ignore[attr-defined]
          + describe(m))
    assert m.first_contact_s is not None and 3.5 < m.first_contact_s < 4.5
    assert m.free_deviation_mm < 0.1
    assert m.contact_lost_s == 0.0
    # At rest against the table the impedance's equilibrium, Kd (x_d − x) = F_e along the normal.
    rest = (run.t > 14.5) & (run.t < 15.0)
    np.testing.assert_allclose(-run.f_ext[rest, 2], 400.0 * 0.03 * 1.5e5 / (1.5e5 + 400.0), rtol=0.01)
    assert max(m.sigma_rms_contact) < 0.05 * 12.0


def test_the_null_space_posture_does_not_load_the_task(panda_with_payload: TaskRun) -> None:
    """The redundant Panda with and without its posture term: the same task σ (the posture acts
    in the null space only), while without it the joints wander along the self-motion."""
    with_posture = panda_with_payload
    without = run_task(PANDA, URDF, replace(PAYLOAD, posture_stiffness=0.0, posture_damping=0.0))
    a, b = task_metrics(with_posture, PANDA), task_metrics(without, PANDA)
    rms_a, rms_b = np.linalg.norm(a.sigma_rms_contact), np.linalg.norm(b.sigma_rms_contact)
    print(f"\ncontact σ RMS with the posture {rms_a:.5f} N, without {rms_b:.5f} N; joint travel "
          f"{np.ptp(with_posture.q, axis=0).max():.3f} against {np.ptp(without.q, axis=0).max():.3f} rad")
    assert abs(rms_a - rms_b) <= 0.01 * max(rms_a, rms_b) + 1e-3
    assert abs(a.impact_force_n - b.impact_force_n) <= 0.01 * b.impact_force_n
    assert np.ptp(with_posture.q, axis=0).max() < np.ptp(without.q, axis=0).max()


def test_every_law_runs_on_the_panda_and_ranks_as_on_the_planar_arm(panda_with_payload: TaskRun) -> None:
    """The model-based laws through the controller's model object (eq. (5) in n-D, 10 % light,
    without the payload): as on the planar arm (docs/results.md), DB-IC and IM-IC, which have no
    position feedback around the model, leave the free motion by millimetres; PB-IC's inner loop
    and the proposed law hold it to micrometres and keep the contact through the slide."""
    metrics = {"imc_tde": task_metrics(panda_with_payload, PANDA)}
    for law in ("db_ic", "pb_ic", "im_ic"):
        metrics[law] = task_metrics(run_task(PANDA, URDF, replace(PAYLOAD, law=law)), PANDA)
    for law, m in metrics.items():
        print(f"\n{law}: " + describe(m).replace("\n", "; "))
        assert m.first_contact_s is not None
    for law in ("pb_ic", "imc_tde"):
        assert metrics[law].free_deviation_mm < 0.01 and metrics[law].contact_lost_s == 0.0
        assert max(metrics[law].sigma_rms_contact) < 0.01
    for law in ("db_ic", "im_ic"):
        assert metrics[law].free_deviation_mm > 100.0 * metrics["pb_ic"].free_deviation_mm
        assert metrics[law].free_deviation_mm > 1.0


def test_imcic_paper_robot_writes_the_table_and_the_reports(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from imcic_ros.cli import main

    # One law (test_every_law_runs_on_the_panda... runs them all): the CLI's files, for a third
    # of the time.
    assert main(["paper", "--robot", "ur5", "--laws", "imc_tde", "--out", str(tmp_path), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "Experiment 1 on the ur5" in printed and "6 kg payload, joint friction" in printed
    assert "| Proposed (IMC+TDE) | no payload | 3.497 |" in printed
    report = json.loads((tmp_path / "ur5" / "robot.json").read_text())
    labels = [label for label, _ in ROBOT_RUNS]
    assert report["robot"] == "ur5"
    expected = [("imc_tde", label) for label in labels]
    assert [(r["law"], r["run"]) for r in report["runs"]] == expected
    for r in report["runs"]:
        assert r["contact_lost_s"] == 0.0 and r["free_deviation_mm"] < 0.1 and 3.5 < r["first_contact_s"] < 4.5
    assert (tmp_path / "ur5" / "robot.md").read_text().startswith("## Experiment 1 on the ur5")
    # The paper's figures 7-9, drawn (a PNG of the figure's size, not an empty canvas).
    from matplotlib.image import imread

    for name in ("fig7_paths.png", "fig8_force.png", "fig9_sigma.png"):
        image = imread(tmp_path / "ur5" / name)
        assert image.shape[0] > 300 and image.shape[1] > 500, (name, image.shape)
        assert image[..., :3].std() > 0.05, f"{name} has nothing drawn"


def test_imcic_paper_refuses_a_robot_without_a_task(capsys: pytest.CaptureFixture[str]) -> None:
    from imcic_ros.cli import main

    assert main(["paper", "--robot", "kuka", "--quiet"]) == 2
    assert "known: panda, ur5" in capsys.readouterr().err


def test_the_pose_task_holds_the_orientation_with_the_position_tasks_results(
    panda_with_payload: TaskRun, panda_pose_with_payload: TaskRun
) -> None:
    """Free motion, impact on the table and the slide: the pose task holds the tool's orientation
    within 1 mrad (a fingertip 0.1 m from the flange then moves under 0.1 mm, the free motion's
    bound here), where the position task lets it turn by tenths of a radian, and its position
    results are the position task's (paths within 0.01 mm, a tenth of that bound)."""
    pose, position = panda_pose_with_payload, panda_with_payload
    assert pose.orientation_error is not None and pose.rotational_mbar is not None
    arm = PANDA.arm(URDF)
    r0 = arm.forward_kinematics(position.q[0])[1]
    drift = max(float(np.linalg.norm(rotation_log(arm.forward_kinematics(q)[1] @ r0.T))) for q in position.q[::20])
    error = np.linalg.norm(pose.orientation_error, axis=1)
    a, b = task_metrics(pose, PANDA), task_metrics(position, PANDA)
    print(f"\npose: orientation error max {error.max():.3g} rad (RMS {np.sqrt(np.mean(error ** 2)):.3g}), the position "
          f"task's turn {drift:.3f} rad; paths {1e3 * np.abs(pose.x - position.x).max():.5f} mm apart; g·M̄ "
          f"{pose.mbar:.3f} kg, {pose.rotational_mbar:.5f} kg·m²\n" + describe(a))
    assert error.max() < 1e-3 < 0.01 * drift
    assert np.abs(pose.x - position.x).max() < 1e-5
    assert a.first_contact_s == b.first_contact_s and a.contact_lost_s == 0.0 and a.free_deviation_mm < 0.1
    assert abs(a.impact_force_n - b.impact_force_n) <= 0.01 * b.impact_force_n
    assert max(a.sigma_rms_contact) < 0.05 * 12.0
    rest = (pose.t > 14.5) & (pose.t < 15.0)
    np.testing.assert_allclose(-pose.f_ext[rest, 2], 400.0 * 0.03 * 1.5e5 / (1.5e5 + 400.0), rtol=0.01)


def test_the_null_space_posture_does_not_load_the_pose_task(panda_pose_with_payload: TaskRun) -> None:
    """The Panda's pose task leaves a one-dimensional null space: the posture term changes the
    task σ by under 1 %, and without it the elbow wanders along the self-motion."""
    without = run_task(PANDA, URDF, replace(POSE, posture_stiffness=0.0, posture_damping=0.0))
    a, b = task_metrics(panda_pose_with_payload, PANDA), task_metrics(without, PANDA)
    rms_a, rms_b = np.linalg.norm(a.sigma_rms_contact), np.linalg.norm(b.sigma_rms_contact)
    travel_a, travel_b = np.ptp(panda_pose_with_payload.q, axis=0).max(), np.ptp(without.q, axis=0).max()
    print(f"\npose: contact σ RMS with the posture {rms_a:.6f} N, without {rms_b:.6f} N; joint travel {travel_a:.3f} "
          f"against {travel_b:.3f} rad")
    assert abs(rms_a - rms_b) <= 0.01 * max(rms_a, rms_b)
    assert without.orientation_error is not None and np.abs(without.orientation_error).max() < 1e-3
    assert travel_a < travel_b
