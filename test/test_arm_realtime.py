"""The Panda's realtime set-up (imcic_ros/sim/urdf/task_realtime.py), in process and without
timing: the controller's core fed the states that a loaded 1 kHz loop gives it (commands one
period late, late answers, skipped states and the resyncs they bring, a stall that the
watchdog answers with zero torque and the restart from it) commands finite torque within each
joint's URDF limit; and a non-finite torque is never commanded."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from imcic_ros.core.robot.arm_controller import ArmController
from imcic_ros.core.robot.tasks import PANDA, default_urdf_dir
from imcic_ros.paper.robots import ROBOT_GAINS
from imcic_ros.sim.urdf.task_realtime import realtime_values
from imcic_ros.sim.urdf.task_run import TaskRunSettings, set_up_task

SETTINGS = TaskRunSettings(payload_mass=6.0, **ROBOT_GAINS["panda"])
PANDA_EFFORT = (87.0,) * 4 + (12.0,) * 3  # urdf/panda.urdf's <limit effort>, N·m
WATCHDOG_STEPS = 50  # state_timeout 0.05 s at 1 kHz: the controller then commands zero


@pytest.fixture(scope="module")
def values() -> dict[str, Any]:
    return realtime_values(PANDA, default_urdf_dir(), SETTINGS)[0]


def _loaded_loop(controller: ArmController, steps: int, stall: range) -> tuple[np.ndarray, int]:
    """The realtime loop in lockstep of the program, not the clock: the simulator publishes state
    k, then integrates [t_k, t_k+1] with the latest command arrived (a zero-order hold); an answer
    in time arrives for the next period, a late one (every 7th state) a period later, a skipped
    state (every 11th) has none, and through `stall` no state is answered (after WATCHDOG_STEPS
    the controller's watchdog commands zero). The controller resyncs as the node does (a skipped
    state: from the torque applied; after the watchdog: from zero). The commands (k, n), and the
    steps with a resync. The arm starts 0.03 rad off the task's first pose on every joint (the
    tool a few cm off its reference): the law pulls it back while the states come late."""
    plant = set_up_task(PANDA, default_urdf_dir(), SETTINGS).plant
    plant.reset(plant.q + 0.03)
    zero = np.zeros(plant.arm.dof)
    held, in_flight, commands = zero, [], []
    last, lost, resyncs = None, False, 0
    for k in range(steps):
        held = next((tau for at, tau in reversed(in_flight) if at <= k), held)
        in_flight = [(at, tau) for at, tau in in_flight if at > k]
        reading, applied = plant.read(), plant.state().tau  # the state's effort: τ of the last period
        if k in stall:
            if k - stall.start == WATCHDOG_STEPS:
                held, lost = zero, True
        elif k % 11 != 5:
            if last is not None and k - last > 1 and tuple(applied) != controller.tau_prev:
                controller.resync(applied)  # the node's `_missed`
                resyncs += 1
            if lost:
                controller.resync(controller.zero)  # the node's `_control` after the watchdog
                lost, resyncs = False, resyncs + 1
            out = controller.step(controller.measure(reading.t, reading.position, reading.velocity, reading.wrench))
            assert out.breach is None, out.breach.stop_line()
            commands.append(out.tau)
            in_flight.append((k + (2 if k % 7 == 3 else 1), np.array(out.tau)))
            last = k
        plant.step(held)
        assert np.all(np.isfinite(plant.q)) and np.all(np.isfinite(plant.dq))
    return np.array(commands), resyncs


def test_the_realtime_set_up_is_an_arm_beside_its_driver(values: dict[str, Any]) -> None:
    assert values["law"] == "pb_ic" and values["pb_ic.kp"] == [4900.0] and values["pb_ic.kv"] == [98.0]
    assert tuple(values["effort_limit"]) == PANDA_EFFORT
    assert values["safety.max_tracking_error"] > 0.0 and values["safety.max_speed"] > 0.0
    assert values["safety.max_saturated_time"] > 0.0 and values["effort_rate_limit"] > 0.0


def test_late_and_skipped_states_and_a_stall_give_finite_torque_within_the_joints_limits(
    values: dict[str, Any],
) -> None:
    # No approach (a tolerance beyond the 0.03 rad offset's few cm): x_d is the first knot at once,
    # and the law pulls the tool back to it while the states come late.
    controller = ArmController({**values, "reference.approach_tolerance": 0.2})
    tau, resyncs = _loaded_loop(controller, 700, stall=range(200, 265))
    assert resyncs > 5 and controller.faults == 0
    assert np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= np.array(PANDA_EFFORT) + 1e-9)
    assert np.abs(tau).max() > 1.0, "the arm was driven"


@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")  # the NaN's own arithmetic
def test_a_non_finite_torque_is_never_commanded(values: dict[str, Any]) -> None:
    controller = ArmController(values)
    q = np.array(values["nullspace.posture"])
    first = controller.step(controller.measure(0.0, q, np.zeros(7), np.zeros(6)))
    assert all(math.isfinite(v) for v in first.tau)
    bad = controller.measure(0.001, q, np.full(7, math.inf), np.zeros(6))  # an overflowed velocity
    out = controller.step(bad)
    assert out.tau == controller.zero and controller.faults == 1
    again = controller.step(controller.measure(0.002, q, np.zeros(7), np.zeros(6)))
    assert all(math.isfinite(v) for v in again.tau) and controller.faults == 1  # the law starts again
