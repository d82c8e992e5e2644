"""The limits, the guard and the pose checks of core/safety.py, and what the controller core does
with them: defaults that hold, a guard that stops a law that runs away, a torque that cannot
step, a reference that never jumps, poses the arm can take."""

from __future__ import annotations

import math

import numpy as np
import pytest

from imcic_ros.core.controller import ImpedanceController
from imcic_ros.core.parameters import CONTROLLER_NODE, SIM_NODE, defaults, specs, validate
from imcic_ros.core.profiles import PAPER_CONTROLLER, PROFILES
from imcic_ros.core.reference import HoldReference, TaskReference, continue_source
from imcic_ros.core.safety import Guard, Limits
from imcic_ros.core.trajectory import MinimumJerkTrajectory
from imcic_ros.errors import ParameterError, UnstableGainError, WorkspaceError
from imcic_ros.sim.simulation import Event, simulate

CTL = defaults(CONTROLLER_NODE)
REALISTIC = dict(PROFILES["realistic"].sim)


def _tip_error(run: object) -> np.ndarray:
    s = run.samples  # type: ignore[attr-defined]
    return np.hypot(*(s.x - s.xd).T)


# ---- the defaults ------------------------------------------------------------------------


@pytest.mark.parametrize("payload", [0.0, 6.0])
@pytest.mark.parametrize("sim", ["paper", "realistic"], ids=["ideal_sensors", "one_period_of_delay"])
def test_the_default_controller_holds_the_task_under_ideal_and_real_sensors(sim: str, payload: float) -> None:
    # The controller's defaults, in the simulator's own world (ideal sensors) and with a real
    # arm's sensors and one period of actuation delay: the whole task, no guard stop, no
    # saturation, the torque far below the limit, the contact kept.
    run = simulate({}, {**PROFILES[sim].sim, "payload_mass": payload}, duration=20.0)
    s = run.samples
    assert run.controller.breach is None
    assert run.controller.saturated_steps == 0
    assert np.abs(s.tau).max() < 30.0
    contact = (s.t > 6.0) & (s.t < 15.0)
    lost = np.count_nonzero(s.f_true[contact, 1] <= 0.0) * 1e-3
    assert lost < 0.05, f"the contact is lost for {lost:.3f} s in the slide"  # 9-18 ms of bounces seen
    assert _tip_error(run)[s.t < 3.0].max() < 1e-3, "the free motion deviates by a millimetre"


def test_the_paper_profile_names_every_paper_setting_that_the_defaults_changed() -> None:
    # Before the defaults were made safe beside a driver they were the paper's study: the
    # profile carries each of those values, so the paper's runs are what they were.
    paper = PROFILES["paper"].values(CONTROLLER_NODE)
    assert paper["tde.estimator"] == "paper" and paper["tde.mbar"] == [2.485, 2.485]
    assert paper["pb_ic.kp"] == [360000.0, 360000.0] and paper["effort_limit"] == [300.0, 300.0]
    assert paper["effort_rate_limit"] == 0.0
    assert all(paper[k] == 0.0 for k in ("safety.max_tracking_error", "safety.max_saturated_time", "safety.max_speed"))
    changed = {k for k in PAPER_CONTROLLER if PAPER_CONTROLLER[k] != CTL[k]}
    assert changed == set(PAPER_CONTROLLER), "a PAPER_CONTROLLER entry equals the default: it says nothing"
    assert CTL["tde.estimator"] == "observer" and CTL["safety.max_tracking_error"] > 0.0


# ---- the guard ---------------------------------------------------------------------------


def test_the_paper_estimator_with_a_period_of_delay_is_stopped_by_the_guard_and_stays_stopped() -> None:
    # The published estimate beside one period of delay diverges (the realistic profile's own
    # result). With the guard on it is stopped at the first breach, and zero torque follows.
    ctl = {k: PAPER_CONTROLLER[k] for k in ("tde.estimator", "tde.delay_steps", "tde.mbar", "tde.velocity_model")}
    run = simulate(ctl, REALISTIC, duration=6.0)
    breach = run.controller.breach
    assert breach is not None and breach.limit.startswith("safety.")
    s = run.samples
    k = int(np.searchsorted(s.t, breach.t))
    assert np.all(s.tau[k:] == 0.0), "torque after the breach"
    assert breach.value > breach.threshold
    unguarded = simulate({**ctl, "safety.max_tracking_error": 0.0, "safety.max_saturated_time": 0.0,
                          "safety.max_speed": 0.0}, REALISTIC, duration=6.0)
    assert np.abs(unguarded.samples.tau).max() >= 99.0, "the unguarded law did not run away: the guard proved nothing"


@pytest.mark.parametrize(
    "limit, args, breaks",
    [
        ("safety.max_tracking_error", ((0.0, 0.0), (0.0, 0.0), (0.06, 0.0), False), True),
        ("safety.max_tracking_error", ((0.0, 0.0), (0.0, 0.0), (0.04, 0.0), False), False),
        ("safety.max_speed", ((0.0, 0.0), (0.4, 0.4), (0.0, 0.0), False), True),
        ("safety.max_speed", ((0.0, 0.0), (0.3, 0.3), (0.0, 0.0), False), False),
    ],
)
def test_each_guard_limit_breaks_just_beyond_its_threshold(limit: str, args: tuple, breaks: bool) -> None:
    guard = Guard(CTL)
    got = guard.check(1.0, *args, 1e-3)
    assert (got is not None) == breaks
    if breaks:
        assert got is not None and got.limit == limit and got.value > got.threshold
        assert limit.split(".")[-1].replace("_", " ").split()[-1] in got.text.replace("_", " ")


def test_saturation_breaks_only_when_held_longer_than_max_saturated_time() -> None:
    guard = Guard(CTL)  # 0.1 s
    t = 0.0
    for _ in range(100):  # 100 saturated periods: 0.1 s, not longer
        t += 1e-3
        assert guard.check(t, (0, 0), (0, 0), (0, 0), True, 1e-3) is None
    assert guard.check(t + 1e-3, (0, 0), (0, 0), (0, 0), False, 1e-3) is None  # a break ends the run
    for _ in range(101):
        t += 1e-3
        got = guard.check(t, (0, 0), (0, 0), (0, 0), True, 1e-3)
    assert got is not None and got.limit == "safety.max_saturated_time" and got.value > 0.1


def test_activate_clears_a_breach_and_the_law_starts_again() -> None:
    ctl = ImpedanceController()
    q = np.array([-0.11483951, 1.84858254])  # the first knot
    ctl.step(ctl.measure(0.0, q, np.zeros(2), np.zeros(2)))
    out = ctl.step(ctl.measure(0.001, q, np.array([2.0, 0.0]), np.zeros(2)))  # a tip at ~0.9 m/s
    assert out.breach is not None and out.breach.limit == "safety.max_speed" and out.tau == (0.0, 0.0)
    assert ctl.step(ctl.measure(0.002, q, np.zeros(2), np.zeros(2))).tau == (0.0, 0.0)
    ctl.activate()
    assert ctl.breach is None
    assert ctl.step(ctl.measure(0.003, q, np.zeros(2), np.zeros(2))).breach is None


# ---- the torque limits -------------------------------------------------------------------


def test_effort_limit_takes_one_value_for_all_joints_or_one_per_joint_and_refuses_others() -> None:
    spec = specs(CONTROLLER_NODE)["effort_limit"]
    assert validate(spec, 80.0) == [80.0, 80.0]
    assert validate(spec, [80.0]) == [80.0, 80.0]
    assert validate(spec, [80.0, 40.0]) == [80.0, 40.0]
    for bad in ([80.0, 40.0, 1.0], [], [0.0, 10.0], math.nan, "80"):
        with pytest.raises(ParameterError):
            validate(spec, bad)
    assert ImpedanceController({"effort_limit": [80.0, 40.0]}).settings.limits.effort == (80.0, 40.0)


def test_each_joint_is_saturated_at_its_own_limit() -> None:
    limits = Limits((10.0, 5.0), 0.0)
    tau, saturated, limited = limits.apply((8.0, -7.0), (0.0, 0.0), 1e-3)
    assert tau == (8.0, -5.0) and saturated and not limited


def test_every_command_is_within_the_rate_limit_of_the_one_before_through_activation_and_law_switches() -> None:
    rate = CTL["effort_rate_limit"]
    events = [Event(2.0, "controller", {"law": "pb_ic"}), Event(4.0, "controller", {"law": "db_ic"}),
              Event(6.5, "controller", {"law": "imc_tde"})]
    run = simulate({}, {**REALISTIC, "payload_mass": 6.0}, duration=8.0, events=events)
    s = run.samples
    steps = np.abs(np.diff(np.vstack([[0.0, 0.0], s.tau]), axis=0))  # from zero: the activation
    dt = np.diff(np.concatenate([[s.t[0] - 1e-3], s.t]))
    assert np.all(steps <= rate * dt[:, None] + 1e-9), steps.max()
    # The bound binds: the switch to DB-IC asks for more than the limit allows in one period.
    unlimited = simulate({"effort_rate_limit": 0.0}, {**REALISTIC, "payload_mass": 6.0}, duration=8.0, events=events)
    assert np.abs(np.diff(unlimited.samples.tau, axis=0)).max() > rate * 1e-3


# ---- the reference -----------------------------------------------------------------------


@pytest.mark.parametrize(
    "change",
    [
        {"reference.max_speed": 0.3},
        {"reference.approach_time": 1.0},
        {"trajectory.x": [0.30, 0.30, 0.30, 0.30, -0.05, -0.05, -0.05, -0.05]},
        {"reference.source": "hold"},
        {"model.link_masses": [10.5, 6.4]},
    ],
    ids=["max_speed", "approach_time", "a_knot", "hold", "model"],
)
def test_a_change_in_contact_continues_the_reference_in_use(change: dict) -> None:
    # 8 s into the task the tip slides along the wall. The change comes between two steps: x_d
    # must go on from where it was, and so must the contact force.
    run = simulate({}, REALISTIC, duration=8.3, events=[Event(8.0, "controller", change)])
    s = run.samples
    k = int(np.searchsorted(s.t, 8.0 - 1e-9))
    step = np.hypot(*(s.xd[k] - s.xd[k - 1]))
    before = np.hypot(*(s.xd[k - 1] - s.xd[k - 2]))
    assert step < max(1e-4, 2 * before), (step, before)
    f0 = s.f_ext[k - 50 : k, 1].mean()
    after = s.f_ext[k : k + 100, 1]
    assert f0 > 5.0, "not in contact"
    assert np.all(np.abs(after - f0) < 0.05 * f0 + 0.5), (f0, after.min(), after.max())


def test_task_after_hold_approaches_the_first_knot_from_the_hold_pose() -> None:
    traj = MinimumJerkTrajectory([0.0, 1.0], [0.3, 0.3], [0.25, 0.25])
    hold = HoldReference()
    hold.start(0.0, (0.1, 0.3))
    task = continue_source(hold, TaskReference(traj, 1.0, 0.005, 0.1), 5.0)
    assert task.started and isinstance(task, TaskReference) and task.approach is not None
    np.testing.assert_allclose(task(5.0).x, hold(5.0).x, atol=1e-15)
    assert task.approach.p1 == (0.3, 0.25)


def test_the_approach_takes_the_time_max_speed_asks_for() -> None:
    traj = MinimumJerkTrajectory([0.0, 1.0], [0.3, 0.3], [0.25, 0.25])
    ref = TaskReference(traj, approach_time=3.0, approach_tolerance=0.005, max_speed=0.1)
    ref.start(0.0, (0.3, -0.35))  # 0.6 m away: 3 s would peak at 0.375 m/s
    assert ref.approach is not None
    assert ref.approach.peak_speed(256) == pytest.approx(0.1, rel=0.01)
    assert ref.approach.duration == pytest.approx(1.875 * 0.6 / 0.1, rel=1e-9)
    slow = TaskReference(traj, approach_time=30.0, approach_tolerance=0.005, max_speed=0.1)
    slow.start(0.0, (0.1, 0.25))
    assert slow.approach is not None and slow.approach.duration == 30.0


def test_an_approach_from_0_6_m_peaks_at_max_speed() -> None:
    # The arm at rest 0.6 m below the first knot: the tip itself, not only x_d, peaks within
    # 5 % of reference.max_speed.
    run = simulate({}, {**REALISTIC, "initial_position": [0.3, -0.35]}, duration=12.5)
    s = run.samples
    assert run.controller.breach is None
    speed = np.hypot(*s.dx_true.T)
    assert speed.max() == pytest.approx(CTL["reference.max_speed"], rel=0.05)
    assert np.hypot(*(s.x_true[-1] - (0.3, 0.25))) < 0.005


# ---- the poses ---------------------------------------------------------------------------


def test_knots_beyond_the_joint_limits_are_refused_with_the_reason_and_change_nothing() -> None:
    ctl = ImpedanceController()
    before = dict(ctl.values)
    with pytest.raises(ParameterError, match=r"q1 = .* outside joint_limits"):
        ctl.set_parameters({"trajectory.x": [0.30, 0.30, 0.30, 0.30, -0.40, -0.40, -0.40, -0.40],
                            "trajectory.y": [0.25, 0.25, 0.30, 0.30, 0.30, 0.30, 0.25, 0.25]})
    assert dict(ctl.values) == before
    ctl.set_parameters({"joint_limits.upper": [2.5, 3.0915927]})  # wide enough: taken
    ctl.set_parameters({"trajectory.x": [0.30, 0.30, 0.30, 0.30, -0.40, -0.40, -0.40, -0.40],
                        "trajectory.y": [0.25, 0.25, 0.30, 0.30, 0.30, 0.30, 0.25, 0.25]})


def _target_controller() -> ImpedanceController:
    ctl = ImpedanceController({"reference.source": "target"})
    q = np.array([-0.11483951, 1.84858254])  # the first knot, (0.3, 0.25)
    ctl.step(ctl.measure(0.0, q, np.zeros(2), np.zeros(2)))
    return ctl


@pytest.mark.parametrize(
    "target, error, reason",
    [
        ((-0.4, 0.3), WorkspaceError, r"needs q1 = [\d.]+ rad, outside joint_limits \[-1.5708, 1.5708\]"),
        ((0.06, 0.0), UnstableGainError, r"the move to the target .* cannot be stable"),
    ],
    ids=["beyond_q1", "near_the_base"],
)
def test_targets_beyond_the_joint_limits_or_the_tde_window_are_refused_with_the_reason(
    target: tuple[float, float], error: type[Exception], reason: str
) -> None:
    ctl = _target_controller()
    with pytest.raises(error, match=reason):
        ctl.set_target(target)
    assert ctl.reference.target is None  # type: ignore[attr-defined]
    assert ctl.set_target((0.25, 0.3)) > 0.0  # a good one is taken


def test_a_hold_pose_outside_the_tde_window_stops_the_controller_before_any_torque() -> None:
    ctl = ImpedanceController({"reference.source": "hold"})
    model = ctl.settings.law_config.model
    q = model.inverse_kinematics(np.array([0.06, 0.0]))  # near the base: M_x up to 1.2 t, far from the task's
    out = ctl.step(ctl.measure(0.0, q, np.zeros(2), np.zeros(2)))
    assert out.tau == (0.0, 0.0) and out.breach is not None and out.breach.limit == "reference"
    assert "the hold pose" in out.breach.text


def test_the_simulator_defaults_start_where_the_default_task_does() -> None:
    sim = defaults(SIM_NODE)
    assert sim["initial_position"] == [CTL["trajectory.x"][0], CTL["trajectory.y"][0]]


def test_a_law_fault_commands_zero_at_once_not_through_the_rate_limit() -> None:
    # A sizeable command, then a singular state: DB-IC's J⁻¹ does not exist there. The zero of a
    # fault is a stop: it goes out at once, whatever the last command was.
    ctl = ImpedanceController({"law": "db_ic", "safety.max_tracking_error": 0.0})
    q = np.array([0.5, 1.5])
    t, tau = 0.0, (0.0, 0.0)
    for k in range(200):  # a growing force on the tip: the torque ramps up at the rate limit
        t = k * 1e-3
        tau = ctl.step(ctl.measure(t, q, np.zeros(2), np.array([0.0, 2.0 * k]))).tau
    assert max(abs(v) for v in tau) > 10.0, tau
    out = ctl.step(ctl.measure(t + 1e-3, np.array([0.3, 0.0]), np.zeros(2), np.zeros(2)))
    assert ctl.faults == 1 and out.tau == (0.0, 0.0)
