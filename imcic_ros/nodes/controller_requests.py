"""What the controller is asked while it runs: a parameter set (through the core's atomic
check; `effort_limit` only while inactive), `~/tare` (std_srvs/srv/Trigger: the mean of the
latest `ft.tare_samples` forces, on a URDF arm wrenches, becomes `ft.offset`) and `~/target`
(geometry_msgs/msg/PointStamped in base_link, or on a URDF arm in its `base_frame`, for
`reference.source` target: x, y, and on a URDF arm's `position` or `pose` task also z). A
request that cannot be met is refused with the reason and changes nothing."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from rcl_interfaces.msg import SetParametersResult
from rclpy.parameter import Parameter

from imcic_ros.core.force_sensor import TareError
from imcic_ros.core.parameters import CONTROLLER_NODE, specs
from imcic_ros.core.robot.arm_controller import ArmController
from imcic_ros.errors import ImcicError
from imcic_ros.interface import BASE_FRAME
from imcic_ros.nodes.ros_parameters import to_python

__all__ = ["follow_target", "set_parameters", "tare"]


def set_parameters(node: Any, params: Sequence[Parameter]) -> SetParametersResult:
    """The controller `node`'s parameter callback: all of `params` or none, with the reason
    (what `ros2 param set` prints)."""
    node.sim_clock.sync()  # the node's clock to the newest /clock: it stamps /parameter_events
    names = specs(CONTROLLER_NODE)
    changes = {p.name: to_python(p.value) for p in params if p.name in names}
    if not changes:
        return SetParametersResult(successful=True)
    try:
        settings = node.core.check_parameters(changes)
        frozen = [n for n in sorted(node.core.while_inactive) if settings.values[n] != node.core.values[n]]
        if frozen and node.active:
            return SetParametersResult(
                successful=False,
                reason=f"{', '.join(frozen)} can change only while the controller is inactive "
                "(ros2 lifecycle set /imcic_controller deactivate, set it, then activate)",
            )
        previous = node.core.settings.law_name
        node.core.apply(settings)
    except ImcicError as err:
        return SetParametersResult(successful=False, reason=str(err))
    node.pairing.configure(settings.values["wrench.pairing"], settings.values["wrench.max_age"])
    if settings.law_name != previous:
        node.log.info(f"law {previous} -> {settings.law_name} (bumpless, from the next measurement)")
    return SetParametersResult(successful=True)


def tare(node: Any, response: Any) -> Any:
    """Answer a `~/tare` request of the controller `node` in the Trigger `response`."""
    try:
        if not node.active:
            raise TareError("refused: the controller is not active (a tare reads the force at rest, while it holds)")
        offset = node.core.force.tare(float(node.core.values["ft.tare_max_force"]))
    except TareError as err:
        response.success, response.message = False, str(err)
        node.log.warning(f"tare {err}" if str(err).startswith("refused") else f"tare refused: {err}")
        return response
    # Through the parameter: `ros2 param get` shows it, and the recorder's /parameter_events has it.
    # The planar arm's [x, y] N; a URDF arm's [fx, fy, fz, mx, my, mz] N and N·m.
    result = node.set_parameters([Parameter("ft.offset", value=[float(v) for v in offset])])[0]
    response.success = result.successful
    text = ", ".join(f"{v:.4f}" for v in offset)
    unit = "N" if len(offset) == 2 else "N, N·m"
    response.message = f"ft.offset = [{text}] {unit}" if result.successful else result.reason
    node.log.info(f"tare: {response.message}")
    return response


def follow_target(node: Any, msg: Any) -> None:
    """Take a `~/target` PointStamped for the controller `node`, or refuse it with a warning."""
    urdf = isinstance(node.core, ArmController)
    base = node.core.settings.model.base_frame if urdf else BASE_FRAME
    p = (msg.point.x, msg.point.y, msg.point.z)[: node.core.position_axes if urdf else 2]
    frame = msg.header.frame_id
    try:
        if frame not in ("", base):
            raise ImcicError(f"its frame is {frame!r}; a target is a point in {base} (or with no frame id)")
        duration = node.core.set_target(p)
    except ImcicError as err:
        node.counters["refused_targets"] += 1
        node.log.warning(f"target ({', '.join(map(str, p))}) m refused: {err}")
        return
    node.log.info(f"target ({', '.join(f'{v:.4f}' for v in p)}) m: a move of {duration:.2f} s")
