"""`task.space: pose` on a URDF arm, in process (no ROS): the tool's position and orientation on six
task axes, the rotational impedance about the orientation at activation with the log-map error
(core/robot/arm_controller.py), the TDE check per axis group and through their coupling
(core/task_space/axis_groups.py, core/laws/imc_tde_stability.py). Short runs only: the whole task
on the Panda, against the position task, is in test_task_run.py."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from imcic_ros.core.impedance import Impedance
from imcic_ros.core.robot.arm_controller import ArmController, controller_for
from imcic_ros.core.robot.tasks import PANDA
from imcic_ros.errors import ParameterError, UnstableGainError
from imcic_ros.sim.urdf.task_run import TaskRunSettings, TaskSetUp, set_up_task

URDF = Path(__file__).resolve().parents[1] / "urdf"
#: A stiffer rotational impedance than the task's (poles at −20 rad/s, double): the rest
#: equilibrium is reached to 1e-4 of the step within the 0.7 s run ((1 + 20 t) e^(−20 t)).
STIFF = Impedance((1.0,) * 3, (40.0,) * 3, (400.0,) * 3)
#: The moment the environment exerts on the tool, N·m, base frame (the tool then exerts −M_env).
M_ENV = np.array([0.3, 0.0, -0.5])


@pytest.fixture(scope="module")
def pose_values() -> dict[str, Any]:
    """The controller's parameters of the Panda's pose task (what run_task runs)."""
    return set_up_task(PANDA, URDF, TaskRunSettings(space="pose", duration=0.01)).values


@pytest.fixture(scope="module")
def pose_core(pose_values: dict[str, Any]) -> ArmController:
    """The pose task's controller core, whose `check_parameters` checks a set on its arm."""
    return ArmController(pose_values)


@pytest.fixture(scope="module")
def stiff_setup() -> TaskSetUp:
    """The Panda's pose task with the payload and the STIFF rotational impedance, for 0.7 s (the
    rest before the approach), whose plant and controller the equilibrium runs restart."""
    return set_up_task(PANDA, URDF, TaskRunSettings(payload_mass=6.0, space="pose", rotational_impedance=STIFF,
                                                    duration=0.7))


def _at_rest_under_a_moment(setup: TaskSetUp, law: str) -> tuple[np.ndarray, np.ndarray]:
    """The orientation error e_R (k, 3), rad, and the measured F_e's moment (k, 3), N·m, of the
    Panda (6 kg payload) at the task's first knot, its reference at rest, under `law` from rest,
    with the moment M_ENV applied from t = 0: the plant gets the joint torque J_ωᵀ M_env (held
    over each period) and the F/T sensor reads the tool's moment on the environment, −M_env, in
    the tool frame."""
    controller, plant, arm = setup.controller, setup.plant, setup.plant.arm
    plant.reset(np.array(setup.values["nullspace.posture"]))  # the first knot's joints, at rest
    controller.set_parameters({"law": law})
    controller.activate()
    errors, moments = [], []
    for k in range(setup.steps + 1):
        reading = plant.read()
        rotation = arm.forward_kinematics(reading.position)[1]
        wrench = np.array(reading.wrench)
        wrench[3:] += rotation.T @ -M_ENV
        state = controller.measure(reading.t, reading.position, reading.velocity, wrench)
        tau = np.array(controller.step(state).tau)
        errors.append(state.x[3:])
        moments.append(state.f_ext[3:])
        if k < setup.steps:
            plant.step(tau + arm.jacobian(reading.position)[3:].T @ M_ENV)
    return np.array(errors), np.array(moments)


@pytest.mark.parametrize("law", ["imc_tde", "db_ic", "pb_ic", "im_ic"])
def test_the_rest_equilibrium_holds_on_the_rotational_axes_under_a_moment(stiff_setup: TaskSetUp, law: str) -> None:
    """Kd (x_d − x) = F_e on rx, ry, rz at rest: −Kd e_R = F_e, the moment of the tool on the
    environment, to 0.1 % of the moment, for every law (each one's fixed point at rest is u = 0)."""
    errors, moments = _at_rest_under_a_moment(stiff_setup, law)
    np.testing.assert_allclose(moments[-1], -M_ENV, rtol=1e-12, atol=1e-12)  # the sensor's moment, base frame
    held = -STIFF.stiffness * errors[-1]
    print(f"\n{law}: Kd·(−e_R) {held.tolist()} N·m against F_e {moments[-1].tolist()} N·m")
    loaded = M_ENV != 0.0
    np.testing.assert_allclose(held[loaded], moments[-1][loaded], rtol=1e-3)
    assert np.all(np.abs(held[~loaded]) < 1e-3 * np.abs(M_ENV).max())


def test_the_pose_controller_has_six_axes_and_needs_the_moment(pose_values: dict[str, Any]) -> None:
    core = ArmController(pose_values)  # its own: the test steps it
    assert core.axis_names == ("x", "y", "z", "rx", "ry", "rz")
    assert core.settings.space.dimension == 6 and core.settings.law_config.impedance.axes == 6
    q = np.array(pose_values["nullspace.posture"])  # the first knot's joints
    state = core.measure(0.0, q, np.zeros(7), np.zeros(6))
    assert len(state.x) == len(state.f_ext) == len(state.jac) == 6
    assert state.x[3:] == (0.0, 0.0, 0.0)  # R_d is the orientation at the first step
    ref = core.step(state).reference
    assert tuple(ref.x[3:]) == tuple(ref.dx[3:]) == tuple(ref.ddx[3:]) == (0.0, 0.0, 0.0)
    core.reset()
    with pytest.raises(ParameterError, match=r"wrench \(6,\): force and moment, got 3"):
        core.measure(0.0, q, np.zeros(7), np.zeros(3))


def test_the_controller_node_takes_the_pose(pose_values: dict[str, Any]) -> None:
    core = controller_for(pose_values)  # the node's core: the arm's controller on six axes
    assert isinstance(core, ArmController) and core.axis_names == ("x", "y", "z", "rx", "ry", "rz")


@pytest.mark.parametrize(
    "change, reason",
    [
        ({"tde.mbar": [2.0] * 3}, "tde.mbar has 3 values: give one, or one per task axis (6)"),
        ({"impedance.stiffness": [400.0] * 4}, "impedance.stiffness has 4 values: give one, or one per task axis (6)"),
        ({"pb_ic.kp": [1e4] * 5}, "pb_ic.kp has 5 values: give one, or one per task axis (6)"),
    ],
)
def test_a_per_axis_value_of_the_wrong_length_is_refused(
    pose_values: dict[str, Any], pose_core: ArmController, change: dict[str, Any], reason: str
) -> None:
    with pytest.raises(ParameterError, match=re.escape(reason)):
        ArmController({**pose_values, **change})
    with pytest.raises(ParameterError, match=re.escape(reason)):
        pose_core.check_parameters(change)


def test_a_rotational_mbar_outside_its_window_is_refused_with_the_reason(
    pose_values: dict[str, Any], pose_core: ArmController
) -> None:
    """The rotational block of Λ along the task (kg·m²) has a range of its own: one M̄ for every
    axis, or a rotational M̄ in kg, is refused naming the rotational axes and their window."""
    groups = pose_core.settings.law_config.task_inertia.groups  # type: ignore[union-attr]
    (t_lo, t_hi), (r_lo, r_hi) = groups[0].inertia, groups[1].inertia
    print(f"\nthe Panda's task: Λ translational {t_lo:.4f}-{t_hi:.4f} kg, rotational {r_lo:.5f}-{r_hi:.5f} kg·m²")
    assert groups[1].unit == "kg*m^2" and r_hi / r_lo > 10.0 and r_hi < 0.2 < t_lo
    translational = pose_values["tde.mbar"][:3]
    for rotational in ([0.05] * 3, [1e-4] * 3):
        with pytest.raises(UnstableGainError) as err:
            pose_core.check_parameters({"tde.mbar": translational + rotational})
        text = str(err.value)
        assert "on the rotational axes (rx, ry, rz)" in text and "kg*m^2" in text, text
        assert f"({r_lo:.4g} … {r_hi:.4g} kg*m^2)" in text
    with pytest.raises(UnstableGainError, match=r"on the translational axes \(x, y, z\)"):
        pose_core.check_parameters({"tde.mbar": [50.0] * 3 + pose_values["tde.mbar"][3:]})
    with pytest.raises(UnstableGainError, match=r"on the rotational axes"):  # at start-up as well
        ArmController({**pose_values, "tde.mbar": translational + [0.05] * 3})


def test_each_group_inside_its_window_can_still_be_unstable_through_the_coupling(
    pose_values: dict[str, Any], pose_core: ArmController
) -> None:
    """M̄ at 0.95 of each group's upper end passes each group's check, but the coupled modes of
    Λ⁻¹ g·M̄ reach beyond r_max: refused, and the ratio is the eigenvalue of Λ⁻¹ M̄ itself."""
    core = pose_core
    config = core.settings.law_config
    inertia = config.task_inertia
    assert inertia is not None
    r_max = min(r[1] for r in core.law.axis_ratios(config))  # type: ignore[attr-defined]
    mbar = [0.95 * r_max * g.inertia[0] for g in inertia.groups for _ in range(3)]
    k = 123
    direct = np.linalg.eigvals(inertia.inverse[k] @ np.diag(mbar)).real
    d = np.sqrt(mbar)
    np.testing.assert_allclose(np.sort(direct), np.linalg.eigvalsh(d[:, None] * inertia.inverse[k] * d), rtol=1e-9)
    hi = inertia.ratios(mbar)[1]
    assert hi > r_max
    with pytest.raises(UnstableGainError, match=rf"couple through the operational inertia.*reaches {hi:.3g}"):
        core.check_parameters({"tde.mbar": mbar})
    core.check_parameters({"tde.mbar": pose_values["tde.mbar"]})  # the run's own M̄ keeps every mode inside
    assert inertia.ratios(pose_values["tde.mbar"])[1] < r_max
