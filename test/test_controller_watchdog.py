"""The controller's watchdog on what it commands, in-process: the node's own callbacks fed the
raw bytes its subscriptions would get, on the wall clock as beside a driver. Whatever keeps a
state from being commanded (a NaN wrench, no wrench, other joint names), no command for
`state_timeout` is zero torque and an ERROR that names the cause; the law starts again from
zero torque when paired inputs return."""

from __future__ import annotations

import gc
import time
from collections.abc import Iterator
from typing import Any

import pytest
from geometry_msgs.msg import WrenchStamped
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from imcic_ros.core.parameters import CONTROLLER_NODE, defaults
from imcic_ros.nodes.controller_node import ControllerNode
from imcic_ros.wire import read_labelled_float64_array

CTL = defaults(CONTROLLER_NODE)
KNOT_Q = [-0.11483951, 1.84858254]  # the task's first knot: the hold pose


def _state(t: float, names: tuple[str, str] = ("joint1", "joint2")) -> bytes:
    m = JointState()
    m.header.stamp.sec, m.header.stamp.nanosec = int(t), round((t % 1.0) * 1e9) % 1_000_000_000
    m.name, m.position, m.velocity, m.effort = list(names), KNOT_Q, [0.0, 0.0], [0.0, 0.0]
    return bytes(serialize_message(m))


def _wrench(t: float, fy: float) -> bytes:
    m = WrenchStamped()
    m.header.stamp.sec, m.header.stamp.nanosec = int(t), round((t % 1.0) * 1e9) % 1_000_000_000
    m.wrench.force.y = fy
    return bytes(serialize_message(m))


@pytest.fixture
def controller(ros_node: Any) -> Iterator[ControllerNode]:
    overrides = [Parameter("use_sim_time", value=False), Parameter("wrench.pairing", value="latest"),
                 Parameter("effort_feedback", value="measured"), Parameter("reference.source", value="hold")]
    node = ControllerNode(context=ros_node.context, parameter_overrides=overrides)
    try:
        yield node
    finally:
        node.destroy_node()
        del node
        gc.collect()  # its reference cycles go now, not in a process forked later from this one


def _last_command(node: ControllerNode) -> tuple[float, ...]:
    return read_labelled_float64_array(node._cmd)[1]


def _period(node: ControllerNode, fy: float | None, names: tuple[str, str] = ("joint1", "joint2")) -> float:
    """One 1 ms period of the driver: a wrench (NaN-free, NaN or none), then the state; then the
    watchdog's look (the node's timer does it every 10 ms). Returns the steady clock at the look."""
    now = time.time()
    if fy is not None:
        node._on_wrench(_wrench(now, fy))
    node._on_joint_state(_state(now, names))
    looked = time.monotonic()
    node.health.watch_commands()
    time.sleep(1e-3)
    return looked


def _run(node: ControllerNode, seconds: float, fy: float | None, names: tuple[str, str] = ("joint1", "joint2")) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        _period(node, fy, names)


@pytest.mark.parametrize(
    "fy, names, cause",
    [
        (float("nan"), ("joint1", "joint2"), "non-finite force"),
        (None, ("joint1", "joint2"), "states unpaired"),
        (20.0, ("a", "b"), "names"),
    ],
    ids=["nan_wrench", "no_wrench", "other_joint_names"],
)
def test_no_command_for_state_timeout_is_zero_torque_with_the_cause_then_a_bumpless_restart(
    controller: ControllerNode, fy: float | None, names: tuple[str, str], cause: str
) -> None:
    node = controller
    assert node.active
    # A 20 N push on the tip: the law commands torque (50 steps, however slow the machine).
    end = time.monotonic() + 10.0
    while node.counters["steps"] <= 50 and time.monotonic() < end:
        _period(node, 20.0, ("joint1", "joint2"))
    assert node.counters["steps"] > 50 and _last_command(node) != (0.0, 0.0)
    broke = time.monotonic()
    looks = []
    while not node.lost and time.monotonic() - broke < 1.0:
        looks.append(_period(node, fy, names))
    assert node.lost, "no stop"
    last = node.command_clock  # the steady clock at the last command (a state may still pair at first)
    assert last is not None
    # The stop came at the first look after state_timeout without a command, not before it.
    assert looks[-1] - last > CTL["state_timeout"] >= (looks[-2] - last if len(looks) > 1 else 0.0), looks[-2:]
    assert _last_command(node) == (0.0, 0.0)
    assert cause in node.lost_cause, node.lost_cause
    node.health.report()
    _run(node, 0.05, fy, names)
    assert _last_command(node) == (0.0, 0.0), "torque while the inputs do not pair"
    # Paired inputs again: the law starts from zero torque, within the rate limit of it.
    _period(node, 20.0)
    first = _last_command(node)
    assert not node.lost and first != (0.0, 0.0)
    assert max(abs(v) for v in first) <= CTL["effort_rate_limit"] * 1e-3 * 1.001 + 1e-12


def test_the_diagnostics_status_names_the_cause(controller: ControllerNode) -> None:
    node = controller
    published: list[tuple[str, str]] = []
    node.health.diagnostics.publish = lambda level, message, values: published.append((level, message))  # type: ignore[method-assign]
    _run(node, 0.1, 20.0)
    _run(node, 0.1, float("nan"))
    node.health.report()
    level, message = published[-1]
    assert level == "ERROR" and "non-finite force" in message, published[-1]


def test_states_that_never_pair_after_activation_are_an_error_that_names_them(controller: ControllerNode) -> None:
    # Joint names the controller does not know from the first state on: nothing is ever
    # commanded, and the watchdog, counting from activation, says why.
    node = controller
    _run(node, 0.1, 20.0, ("a", "b"))
    assert node.counters["steps"] == 0 and node.lost
    assert "names" in node.lost_cause, node.lost_cause
