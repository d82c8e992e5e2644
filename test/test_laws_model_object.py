"""The model-based laws (DB-IC, PB-IC, IM-IC) on an arm given as a model object (core/laws/
model_based.py): eq. (5) in n-D through the model's M and h, on the Panda (pinocchio, fingers
locked) and on the planar arm's `PlanarArm`, against the closed form's path and the physics.
The planar closed form's own runs are pinned elsewhere (test_laws.py, test_compiled.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from imcic_ros.core.controller import ImpedanceController
from imcic_ros.core.impedance import Impedance
from imcic_ros.core.laws import DbIc, ImIc, LawConfig, PbIc
from imcic_ros.core.laws.base import ArmState
from imcic_ros.core.laws.model_based import ModelBasedLaw
from imcic_ros.core.profiles import PAPER_CONTROLLER
from imcic_ros.core.robot.tasks import PANDA
from imcic_ros.core.robot.urdf_arm import UrdfArm
from imcic_ros.core.task_space import PlanarArm
from imcic_ros.core.trajectory import ReferencePoint
from imcic_ros.errors import ParameterError
from imcic_ros.sim.urdf.task_run import TaskRunSettings, run_task, task_metrics

URDF = Path(__file__).resolve().parents[1] / "urdf"
PERIOD = 1e-3
IMPEDANCE_3D = Impedance((20.0,) * 3, (900.0,) * 3, (400.0,) * 3)
LAWS_3 = (DbIc, PbIc, ImIc)


@pytest.fixture(scope="module")
def panda() -> UrdfArm:
    return UrdfArm(URDF / PANDA.urdf, base_frame=PANDA.base_frame, tool_frame=PANDA.tool_frame,
                   locked_joints=PANDA.locked_joints, gravity=(0.0, 0.0, -9.81))


def _gains(axes: int) -> dict[str, object]:
    gains = dict(ImpedanceController(PAPER_CONTROLLER).settings.law_config.gains)
    for name in ("pb_ic.kp", "pb_ic.kv", "im_ic.kp", "im_ic.kv"):
        gains[name] = [gains[name][0]] * axes  # type: ignore[index]
    return gains


def _panda_state(arm: UrdfArm, rng: np.random.Generator, t: float = 0.0) -> ArmState:
    q = np.array(PANDA.ready) + rng.uniform(-0.3, 0.3, arm.dof)
    dq = rng.uniform(-0.5, 0.5, arm.dof)
    tool = arm.tool_state(q, dq)
    f = rng.uniform(-20.0, 20.0, 3)
    return ArmState(t, tuple(q), tuple(dq), tuple(f), tuple(tool.position), tuple(tool.velocity[:3]),
                    tuple(map(tuple, tool.jacobian[:3])), tuple(tool.jacobian_dot_qdot[:3]))


def _tool_acceleration(arm: UrdfArm, state: ArmState, tau: np.ndarray) -> np.ndarray:
    """ẍ = J q̈ + J̇q̇ with q̈ from ABA under τ and the contact's −Jᵀ F_e (eq. (3))."""
    q, dq, jac = np.array(state.q), np.array(state.dq), np.array(state.jac)
    qdd = arm.forward_dynamics(q, dq, tau - jac.T @ np.array(state.f_ext))
    return jac @ qdd + np.array(state.jdot_qdot)


@pytest.mark.parametrize("cls", LAWS_3, ids=lambda c: c.name)
def test_with_a_perfect_model_the_tool_accelerates_as_the_law_commands(panda: UrdfArm, cls: type) -> None:
    """ẍ = u through the arm's true dynamics (ABA): eq. (5) in n-D inverts the arm exactly; for
    DB-IC u is (6), the target impedance Md(ẍ − ẍ_d) + Bd(ẋ − ẋ_d) + Kd(x − x_d) = −F_e."""
    rng = np.random.default_rng(3)
    law: ModelBasedLaw = cls(LawConfig(IMPEDANCE_3D, panda, PERIOD, (1.0, 8.0), _gains(3)))
    state = _panda_state(panda, rng)
    law.reset(state, (0.0,) * panda.dof)
    for k in range(3):
        state = _panda_state(panda, rng, t=k * PERIOD)
        ref = ReferencePoint(*(tuple(rng.uniform(-0.5, 0.5, 3)) for _ in range(3)))
        tau = np.array(law.update(state, ref))
        assert tau.shape == (panda.dof,)
        ddx = _tool_acceleration(panda, state, tau)
        np.testing.assert_allclose(ddx, law.u, rtol=1e-9, atol=1e-9)
        if cls is DbIc:
            imp = IMPEDANCE_3D
            e, de, dde = (np.array(a) - np.array(b) for a, b in ((state.x, ref.x), (state.dx, ref.dx), (ddx, ref.ddx)))
            residual = imp.mass * dde + imp.damping * de + imp.stiffness * e + np.array(state.f_ext)
            np.testing.assert_allclose(residual, 0.0, atol=1e-7)


@pytest.mark.parametrize("cls", LAWS_3, ids=lambda c: c.name)
def test_on_the_planar_arm_the_model_object_path_is_the_closed_form_to_rounding(cls: type) -> None:
    """The same law on the paper's arm through `PlanarArm` (n-D, numpy) and through the closed
    form (the kernel the sweeps compile): the same torques over a stretch of steps, PB-IC's
    reference model and bumpless start included."""
    base = ImpedanceController(PAPER_CONTROLLER).settings.law_config
    closed = cls(base)
    nd = cls(LawConfig(base.impedance, PlanarArm(base.planar_model), base.period, base.operational_inertia,
                       base.gains))
    rng = np.random.default_rng(11)
    model = base.planar_model
    for k in range(40):
        q, dq = np.array([0.6, 1.2]) + 0.01 * k, rng.uniform(-0.5, 0.5, 2)
        state = ArmState.measure(model, k * PERIOD, q, dq, rng.uniform(-5.0, 5.0, 2))
        if k == 0:
            closed.reset(state, (3.0, -2.0))
            nd.reset(state, (3.0, -2.0))
        ref = ReferencePoint((0.9, 0.4), (0.1, -0.05), (0.2, 0.3))
        np.testing.assert_allclose(nd.update(state, ref), closed.update(state, ref), rtol=1e-9, atol=1e-9)


def test_a_model_based_law_refuses_a_task_it_has_no_model_for() -> None:
    with pytest.raises(ParameterError, match=r"LawConfig\.model is None.*imc_tde"):
        DbIc(LawConfig(IMPEDANCE_3D, None, PERIOD, (1.0, 8.0), _gains(3)))
    base = ImpedanceController(PAPER_CONTROLLER).settings.law_config
    with pytest.raises(ParameterError, match=r"planar arm's 2 task axes, not 3: give the arm as a model object"):
        PbIc(LawConfig(IMPEDANCE_3D, base.model, PERIOD, (1.0, 8.0), _gains(3)))
    with pytest.raises(ParameterError, match=r"pb_ic\.kp"):  # one inner-loop gain per task axis
        PbIc(LawConfig(IMPEDANCE_3D, PlanarArm(base.planar_model), PERIOD, (1.0, 8.0), _gains(2)))


def test_db_ic_with_a_perfect_model_realises_the_impedance_on_the_panda_in_free_space() -> None:
    """The in-process Panda (pinocchio's ABA, no joint friction), DB-IC with the true model: the
    tool tracks x_d to a micrometre through the free motion (what is left is the torque held
    over L); PB-IC's inner loop tracks as closely on the same arm."""
    perfect = TaskRunSettings(law="db_ic", mass_scale=1.0, joint_coulomb=0.0, joint_viscous=0.0, duration=3.0)
    run = run_task(PANDA, URDF, perfect)
    deviation = np.linalg.norm(run.x - run.xd, axis=1)
    print(f"\nDB-IC, perfect model: max |x − x_d| {1e6 * deviation.max():.3f} µm over 3 s")
    assert deviation.max() < 1.5e-6
    pb = task_metrics(run_task(PANDA, URDF, TaskRunSettings(**{**perfect.__dict__, "law": "pb_ic"})), PANDA)
    assert pb.free_deviation_mm < 2e-3
