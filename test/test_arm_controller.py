"""The nodes' cores on a URDF arm, without ROS: the arm from the parameters (core/robot/arm_setup.py),
the controller's settings and core (arm_settings.py, arm_controller.py) and the simulator's world
(sim/urdf/world.py)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from imcic_ros.core.controller import ImpedanceController
from imcic_ros.core.parameters import CONTROLLER_NODE, SIM_NODE, defaults, specs
from imcic_ros.core.robot.arm_controller import ArmController, controller_for
from imcic_ros.core.robot.arm_settings import KnotTrajectory
from imcic_ros.core.robot.arm_setup import locked_joints, spread, urdf_source
from imcic_ros.core.robot.tasks import PANDA, default_urdf_dir, task_joints
from imcic_ros.core.trajectory import MinimumJerkTrajectory
from imcic_ros.errors import ParameterError
from imcic_ros.sim.urdf.task_run import TaskRunSettings, set_up_task
from imcic_ros.sim.urdf.world import arm_world_from_parameters

PANDA_FILE = str(default_urdf_dir() / "panda.urdf")
FINGERS = ["panda_finger_joint1:0.02", "panda_finger_joint2:0.02"]
CHAIN = {"robot_description_file": PANDA_FILE, "tool_frame": "panda_link8", "locked_joints": FINGERS}


@pytest.fixture(scope="module")
def panda_values() -> dict[str, Any]:
    """The controller's parameters of the Panda's task (what run_task and the nodes run)."""
    return set_up_task(PANDA, default_urdf_dir(), TaskRunSettings(duration=0.01)).values


def test_locked_joints_are_name_colon_position_strings() -> None:
    assert locked_joints(["a:0.02", "b:-1e-3", "ns:c:1"]) == {"a": 0.02, "b": -1e-3, "ns:c": 1.0}
    for bad in (["a=0.02"], ["a:"], [":1"], ["a:nan"], ["a:1", "a:2"]):
        with pytest.raises(ParameterError, match="locked_joints"):
            locked_joints(bad)


def test_no_urdf_is_the_planar_arm_and_two_urdfs_are_refused() -> None:
    assert urdf_source(defaults(CONTROLLER_NODE)) is None
    assert isinstance(controller_for({}), ImpedanceController)
    with pytest.raises(ParameterError, match="both set"):
        urdf_source({"robot_description": "<robot/>", "robot_description_file": PANDA_FILE})
    with pytest.raises(ParameterError, match="cannot read"):
        urdf_source({"robot_description_file": "/no/such.urdf"})
    with pytest.raises(ParameterError, match="needs a URDF arm"):
        ImpedanceController({"task.space": "position"})


def test_a_value_per_axis_or_joint_spreads_one_value_or_a_uniform_default() -> None:
    table = specs(CONTROLLER_NODE)
    assert spread({"impedance.mass": [20.0, 20.0]}, table, "impedance.mass", 3, "task axis") == [20.0] * 3
    assert spread({"impedance.mass": [5.0]}, table, "impedance.mass", 3, "task axis") == [5.0] * 3
    assert spread({"impedance.mass": [1.0, 2.0, 3.0]}, table, "impedance.mass", 3, "task axis") == [1.0, 2.0, 3.0]
    with pytest.raises(ParameterError, match=r"impedance\.mass has 2 values: give one, or one per task axis"):
        spread({"impedance.mass": [5.0, 6.0]}, table, "impedance.mass", 3, "task axis")


def test_the_knots_on_three_axes_are_the_planar_profile_axis_by_axis() -> None:
    times, xs, ys, zs = [0.0, 1.0, 3.0], [0.1, 0.3, 0.3], [0.2, 0.2, -0.1], [0.5, 0.4, 0.4]
    knots, xy, zz = KnotTrajectory(times, xs, ys, zs), MinimumJerkTrajectory(times, xs, ys), \
        MinimumJerkTrajectory(times, zs, zs)
    for t in np.linspace(-0.5, 3.5, 41):
        r, a, b = knots(float(t)), xy(float(t)), zz(float(t))
        assert r.x == (*a.x, b.x[0]) and r.dx == (*a.dx, b.dx[0]) and r.ddx == (*a.ddx, b.ddx[0])
    with pytest.raises(ParameterError, match=r"trajectory\.z must have one value per knot"):
        KnotTrajectory(times, xs, ys, zs[:2])


@pytest.mark.parametrize(
    "change, reason",
    [
        ({"task.space": "pose"}, "impedance.mass has 3 values: give one, or one per task axis (6)"),
        ({"effort_limit": [10.0, 20.0]}, "effort_limit has 2 values: give one, or one per joint (7)"),
        ({"nullspace.posture": [0.0] * 6}, "nullspace.posture has 6 values and the arm 7 joints"),
        ({"tde.mbar": [50.0] * 3}, "cannot be stable"),
        ({"tool_frame": ""}, "tool_frame is empty"),
        ({"locked_joints": []}, "lock them with locked_joints ['name:position', ...]"),
        ({"joint_limits.lower": [-1.0, -1.0]}, "need one value per joint (7: panda_joint1"),
        ({"joint_limits.lower": [-2.8] * 7, "joint_limits.upper": [2.8] * 5 + [2.3, 2.8]},
         "which needs panda_joint6 = 2.3"),
    ],
)
def test_a_controller_setting_a_urdf_arm_cannot_take_is_refused_with_the_reason(
    panda_values: dict[str, Any], change: dict[str, Any], reason: str
) -> None:
    with pytest.raises(ParameterError) as err:
        ArmController({**panda_values, **change})
    assert reason in str(err.value)


@pytest.mark.parametrize("law", ["db_ic", "pb_ic", "im_ic"])
def test_the_model_based_laws_take_the_controllers_model_of_the_arm(panda_values: dict[str, Any], law: str) -> None:
    ctl = ArmController({**panda_values, "law": law})
    assert ctl.law.name == law and ctl.settings.law_config.model is ctl.settings.model  # eq. (5) in n-D through it


def test_joint_limits_of_the_arm_that_hold_the_task_are_taken(panda_values: dict[str, Any]) -> None:
    ArmController({**panda_values, "joint_limits.lower": [-2.9] * 7, "joint_limits.upper": [2.9] * 3 + [-0.05]
                   + [3.7] * 3})


def test_the_gains_change_while_running_and_the_arm_and_knots_only_with_a_restart(
    panda_values: dict[str, Any]
) -> None:
    core = ArmController(panda_values)
    core.set_parameters({"impedance.stiffness": [500.0, 400.0, 300.0]})
    assert list(core.settings.law_config.impedance.stiffness) == [500.0, 400.0, 300.0]
    for change in ({"trajectory.z": [0.1] * 8}, {"tool_frame": "panda_link7"}, {"model.mass_scale": 1.0}):
        with pytest.raises(ParameterError, match="read at start-up on a URDF arm"):
            core.check_parameters(change)
    with pytest.raises(ParameterError, match="cannot be stable"):
        core.set_parameters({"tde.mbar": [50.0] * 3})
    assert list(core.settings.law_config.impedance.stiffness) == [500.0, 400.0, 300.0]  # nothing changed


def test_a_step_commands_one_torque_per_joint_and_the_posture_defaults_to_the_first_measured(
    panda_values: dict[str, Any]
) -> None:
    values = {**panda_values, "nullspace.posture": []}
    core = ArmController(values)
    assert core.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8)) and core.zero == (0.0,) * 7
    q0 = np.array(panda_values["nullspace.posture"]) + 0.01
    # the wrench in the tool frame: rotated into the base frame by the model's R(q)
    state = core.measure(0.0, q0, np.zeros(7), [0.0, 0.0, 5.0, 0.0, 0.0, 0.0])
    rotation = core.settings.model.forward_kinematics(q0)[1]
    np.testing.assert_allclose(state.f_ext, rotation @ [0.0, 0.0, 5.0], atol=1e-12)
    out = core.step(state)
    assert len(out.tau) == 7 and all(np.isfinite(out.tau)) and out.breach is None
    assert core._posture is not None
    np.testing.assert_array_equal(core._posture.posture, q0)
    assert len(core.live_sigma(state, out.reference)) == 3


def test_hold_keeps_the_tools_position_at_activation_and_changes_only_while_inactive(
    panda_values: dict[str, Any]
) -> None:
    """reference.source hold (real_arm.launch.py's): x_d is the tool's position at the first step
    after activation, at rest; the Panda in the simulator's plant, under gravity with an unknown
    6 kg payload and a 10 % model error, holds it (the time-delay estimate takes up the weight),
    and a new activation takes the pose then."""
    settings = TaskRunSettings(payload_mass=6.0, gravity=(0.0, 0.0, -9.81), duration=1.0)
    setup = set_up_task(PANDA, default_urdf_dir(), settings)
    core, plant = ArmController({**setup.values, "reference.source": "hold"}), setup.plant
    assert "reference.source" in core.while_inactive and "reference.source" not in ImpedanceController.while_inactive
    held, drift = None, 0.0
    for _ in range(1000):
        reading = plant.read()
        state = core.measure(reading.t, reading.position, reading.velocity, reading.wrench)
        out = core.step(state)
        if held is None:
            held = np.array(state.x)
        np.testing.assert_array_equal(out.reference.x, held)
        assert out.reference.dx == (0.0, 0.0, 0.0) and out.reference.ddx == (0.0, 0.0, 0.0)
        drift = max(drift, float(np.linalg.norm(np.array(state.x) - held)))
        plant.step(out.tau)
    assert held is not None and core.faults == 0 and core.breach is None
    assert drift < 2e-4, f"the tool sagged {drift * 1e3:.3f} mm from the held position"  # 0.053 mm here
    assert float(np.linalg.norm(np.array(state.x) - held)) < 1e-5, "and came back to it"
    core.activate()  # a new activation holds where the tool is then
    moved = core.measure(1.0, np.array(state.q) + 0.01, np.zeros(7), [0.0] * 6)
    assert np.array(core.step(moved).reference.x) == pytest.approx(np.array(moved.x), abs=0.0)


def test_a_tare_on_the_panda_takes_the_sensors_bias_and_the_hold_comes_back_to_its_pose() -> None:
    """An F/T bias of 5 N along the tool's z (the simulator's `sensors.force_bias`) pushes a
    400 N/m hold 12.5 mm off; the tare at rest takes the bias (six values, through the
    parameter, as ~/tare sets it) and the tool comes back within 0.5 mm in 1.5 s (B/K 0.5 s)."""
    setup = set_up_task(PANDA, default_urdf_dir(), TaskRunSettings(duration=1.0))
    core = ArmController({**setup.values, "reference.source": "hold", "impedance.damping": [200.0]})
    plant = setup.plant
    bias = (0.0, 0.0, 5.0, 0.0, 0.0, 0.0)
    plant.set_wrench_bias(bias)
    held: np.ndarray | None = None

    def run(steps: int) -> float:
        nonlocal held
        for _ in range(steps):
            reading = plant.read()
            state = core.measure(reading.t, reading.position, reading.velocity, reading.wrench)
            if held is None:
                held = np.array(state.x)
            plant.step(core.step(state).tau)
        return float(np.linalg.norm(np.array(state.x) - held))

    drift = run(2000)
    assert drift == pytest.approx(5.0 / 400.0, rel=0.03), drift  # 4 time constants: 98 % of the way
    offset = core.force.tare(float(core.values["ft.tare_max_force"]))
    np.testing.assert_allclose(offset, bias, atol=1e-9)
    core.set_parameters({"ft.offset": list(offset)})
    assert core.values["ft.offset"] == list(offset) and core.force.offset == bias
    assert run(1500) < 5e-4 and core.faults == 0 and core.breach is None  # 0.32 mm here


def test_a_urdf_arm_low_passes_its_force_with_ft_filter_cutoff_and_refuses_one_above_nyquist(
    panda_values: dict[str, Any]
) -> None:
    from imcic_ros.core.force_sensor import LowPass2

    core = ArmController({**panda_values, "ft.filter_cutoff": 30.0})
    reference = LowPass2(30.0, float(panda_values["control_period"]))
    q = np.array(panda_values["nullspace.posture"])
    rotation = core.settings.model.forward_kinematics(q)[1]
    for k in range(50):
        wrench = [0.0, 0.0, 5.0 if k >= 10 else 0.0, 0.0, 0.0, 0.0]
        state = core.measure(k * 1e-3, q, np.zeros(7), wrench)
        np.testing.assert_allclose(state.f_ext, reference((rotation @ wrench[:3]).tolist()), atol=1e-12)
        if k == 12:  # 2 ms after a 5 N step: on its way, not there
            assert 0.0 < np.linalg.norm(state.f_ext) < 1.0, state.f_ext
    with pytest.raises(ParameterError, match="Nyquist"):
        core.set_parameters({"ft.filter_cutoff": 600.0})
    assert core.force.filter is not None and core.force.filter.b == reference.b  # nothing changed


@pytest.mark.parametrize("offset, reason", [([1.0, 2.0, 3.0, 4.0], "ft.offset has 4 values"),
                                            ([1.0, "x"], "ft.offset"), ([float("nan")] * 3, "ft.offset")])
def test_an_offset_a_urdf_arm_cannot_take_is_refused_and_changes_nothing(
    panda_values: dict[str, Any], offset: list[Any], reason: str
) -> None:
    core = ArmController({**panda_values, "ft.offset": [0.5, 0.0, 0.0]})
    chain = core.force
    with pytest.raises(ParameterError, match=reason):
        core.set_parameters({"ft.offset": offset})
    assert core.force is chain and core.values["ft.offset"] == [0.5, 0.0, 0.0]


def test_a_hold_pose_outside_the_laws_stability_window_is_a_breach_before_any_torque(
    panda_values: dict[str, Any]
) -> None:
    """The TDE window is checked along the task at start-up; a hold pose is checked at the first
    step after activation, with the operational inertia there: at a pose where the task's g·M̄x
    has no stable window the step commands zero and says why, as the planar arm's hold does."""
    core = ArmController({**panda_values, "reference.source": "hold"})
    # The Panda stretched out and twisted: its smallest operational inertia is far below the
    # task's 2.34 kg, so the task's g·M̄x (0.95 of the window's top) cannot be stable there.
    away = np.array([0.086, 0.93, -0.405, -0.608, -0.587, 2.63, 1.466])
    out = core.step(core.measure(0.0, away, np.zeros(7), [0.0] * 6))
    assert out.tau == (0.0,) * 7 and out.breach is not None and core.breach is out.breach
    assert out.breach.limit == "reference" and out.breach.text.startswith("the hold pose: tde.mbar")
    assert "cannot be stable" in out.breach.text, out.breach.text
    assert core.step(core.measure(0.001, away, np.zeros(7), [0.0] * 6)).tau == (0.0,) * 7  # until activated
    first = np.array(task_joints(PANDA, PANDA.arm(default_urdf_dir()))[0])
    core.activate()  # at the task's first knot the same gains hold: no breach
    out = core.step(core.measure(0.002, first, np.zeros(7), [0.0] * 6))
    assert out.breach is None and core.breach is None


def test_the_simulator_world_of_the_panda_starts_at_its_tasks_first_knot() -> None:
    world = arm_world_from_parameters({**CHAIN, "task.space": "position"})
    arm = PANDA.arm(default_urdf_dir())
    np.testing.assert_array_equal(world.plant.q, task_joints(PANDA, arm)[0])
    assert world.plant.wall is not None and world.plant.wall.normal == PANDA.normal
    measured, _ = world.observe()
    assert measured.q.shape == (7,) and measured.f_ext.shape == (3,) and measured.torque.shape == (3,)
    world.step(world.zero)
    assert world.plant.steps == 1
    world.reset()
    assert world.plant.steps == 0


@pytest.mark.parametrize(
    "change, reason",
    [
        ({"wall.point": [0.5, 0.0, 0.2]}, "wall.point and wall.normal come together"),
        ({"initial_positions": [0.0] * 6}, "initial_positions has 6 values and the arm 7 joints"),
        ({"friction.coulomb": [1.0, 2.0]}, "friction.coulomb has 2 values: give one, or one per joint (7)"),
        ({"sensors.force_bias": [1.0, 0.0, 0.0, 0.0]}, "sensors.force_bias has 4 values: give the F/T sensor's bias"),
        ({"actuator.delay_steps": 2}, "actuator.delay_steps = 2: not taken on a URDF arm"),
        ({"tool_frame": "panda_link9"}, "tool_frame 'panda_link9' is not a frame of"),
    ],
)
def test_a_simulator_setting_a_urdf_arm_cannot_take_is_refused_with_the_reason(
    change: dict[str, Any], reason: str
) -> None:
    with pytest.raises(ParameterError) as err:
        arm_world_from_parameters({**CHAIN, **change})
    assert reason in str(err.value)


def test_the_simulators_f_t_bias_on_a_urdf_arm_is_in_the_tool_frame_and_changes_while_running() -> None:
    world = arm_world_from_parameters({**CHAIN, "sensors.force_bias": [0.0, 0.0, 5.0]})
    measured, truth = world.observe()  # at rest at the first knot, in free space
    np.testing.assert_array_equal(truth.f_ext, [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(measured.f_ext, [0.0, 0.0, 5.0])
    np.testing.assert_array_equal(measured.torque, [0.0, 0.0, 0.0])
    values = defaults(SIM_NODE)
    world.set_runtime({**values, "sensors.force_bias": [1.0, 2.0, 0.0, 0.1, 0.2, 0.3]})
    world.step(world.zero)
    measured, _ = world.observe()
    np.testing.assert_allclose(measured.f_ext, [1.0, 2.0, 0.0], atol=1e-6)  # the first step's contact: none
    np.testing.assert_array_equal(measured.torque, [0.1, 0.2, 0.3])
    with pytest.raises(ParameterError, match=r"sensors\.force_bias has 4 values"):
        world.set_runtime({**values, "sensors.force_bias": [1.0, 2.0, 3.0, 4.0], "payload_mass": 2.0})
    assert world.plant.arm.payload_mass == 0.0  # nothing changed


def test_an_arm_without_a_task_needs_its_initial_positions() -> None:
    ur5 = str(default_urdf_dir() / "ur5.urdf")
    with pytest.raises(ParameterError, match="initial_positions is empty: give the 6 joints' positions"):
        arm_world_from_parameters({"robot_description_file": ur5, "tool_frame": "wrist_3_link"})
    world = arm_world_from_parameters({"robot_description_file": ur5, "tool_frame": "wrist_3_link",
                                       "initial_positions": [0.1] * 6})
    assert world.plant.wall is None
    np.testing.assert_array_equal(world.plant.q, [0.1] * 6)


def test_a_wrench_in_another_frame_than_wrench_frame_names_is_dropped(panda_values: dict[str, Any]) -> None:
    from types import SimpleNamespace

    from geometry_msgs.msg import WrenchStamped
    from rclpy.serialization import serialize_message

    from imcic_ros.nodes.controller_inputs import on_wrench

    core = ArmController(panda_values)
    assert core.wrench_frame == "panda_link8"
    assert ArmController({**panda_values, "wrench.frame": "base"}).wrench_frame == "panda_link0"
    dropped: list[str] = []
    taken: list[Any] = []
    node = SimpleNamespace(
        urdf=True, core=core, trace=SimpleNamespace(enabled=False), counters={"wrenches": 0},
        health=SimpleNamespace(drop=lambda counter, key, text: dropped.append(text)),
        pairing=SimpleNamespace(add_wrench=lambda key, w: (key, w)), take=taken.append,
    )
    for frame in ("panda_link0", "panda_link8"):
        msg = WrenchStamped()
        msg.header.frame_id = frame
        msg.wrench.force.z, msg.wrench.torque.x = -3.0, 0.5
        on_wrench(node, serialize_message(msg))
    assert len(dropped) == 1 and "dropped a wrench in frame 'panda_link0'" in dropped[0]
    assert "set wrench.frame base" in dropped[0]
    assert taken == [((0, 0), (0.0, 0.0, -3.0, 0.5, 0.0, 0.0))]


def test_a_urdf_arms_default_effort_limit_is_at_most_the_urdfs_and_one_above_it_is_named(
    panda_values: dict[str, Any]
) -> None:
    """Left at its default (100 N·m), effort_limit is each joint's URDF <limit effort> where that
    is lower (the Panda's 87 and 12 N·m); one given above it is taken (the ideal law's study of
    the in-process task) and named by `above_urdf`, which the node warns of at activation."""
    values = {**panda_values, "effort_limit": defaults(CONTROLLER_NODE)["effort_limit"]}
    core = ArmController(values)
    urdf = core.settings.model.limits.effort.tolist()
    assert urdf == [87.0] * 4 + [12.0] * 3
    assert core.settings.limits.effort == tuple(urdf) and core.settings.above_urdf == ()
    wide = ArmController({**values, "effort_limit": [50.0]})
    assert wide.settings.limits.effort == (50.0,) * 7
    assert [name for name, _, _ in wide.settings.above_urdf] == ["panda_joint5", "panda_joint6", "panda_joint7"]
    assert wide.settings.above_urdf[0][1:] == (50.0, 12.0)
