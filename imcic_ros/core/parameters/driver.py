"""The simulator's parameters for standing in for a real arm's driver (a ros2_control
joint_state_broadcaster and a force_torque_sensor_broadcaster): its clock, the joints' names
and order, what JointState's effort is, and the F/T sensor's bias, frame and clock. Their
defaults keep the simulator's runs as they are.

`check_driver_values` holds the one rule between parameters: the wall clock paces in
realtime only (a lockstep run's time is the steps', not the wall's).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from imcic_ros.core.force_sensor import WRENCH_FRAMES
from imcic_ros.core.paramspec import ParamSpec
from imcic_ros.errors import ParameterError
from imcic_ros.interface import JOINT_NAMES, TOOL_FRAME

__all__ = ["CLOCKS", "DRIVER_PARAMS", "EFFORT_SENSORS", "JOINT_ORDERS", "check_driver_values"]

#: `clock` values.
CLOCKS: tuple[str, ...] = ("sim", "wall")
#: `sensors.effort` values.
EFFORT_SENSORS: tuple[str, ...] = ("applied", "measured")
#: `sensors.joint_order` values.
JOINT_ORDERS: tuple[str, ...] = ("model", "reversed")

DRIVER_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec(
        name="clock",
        kind="string",
        default="sim",
        unit="-",
        description="sim: every stamp is sim time t_k = k*L and /clock is published; wall (mode realtime "
        "only): every stamp is the system time at publication, as a driver stamps, and no /clock",
        choices=CLOCKS,
        read_only=True,
    ),
    ParamSpec(
        name="joints",
        kind="string_array",
        default=list(JOINT_NAMES),
        unit="-",
        description="the JointState names of the shoulder and the elbow, in the model's order",
        length=2,
        read_only=True,
    ),
    ParamSpec(
        name="sensors.joint_order",
        kind="string",
        default="model",
        unit="-",
        description="the order of the joints in /joint_states: model (shoulder first) or reversed (elbow "
        "first, as some drivers list them)",
        choices=JOINT_ORDERS,
        read_only=True,
    ),
    ParamSpec(
        name="sensors.effort",
        kind="string",
        default="applied",
        unit="-",
        description="JointState's effort: applied (the torque applied over the last period) or measured "
        "(a driver's reading: that torque plus noise.effort)",
        choices=EFFORT_SENSORS,
        read_only=True,
    ),
    ParamSpec(
        name="noise.effort",
        kind="double",
        default=0.0,
        unit="N*m",
        description="std of the Gaussian noise on the effort reading, each joint (sensors.effort = measured only)",
        minimum=0.0,
        maximum=1e3,
        read_only=True,
    ),
    ParamSpec(
        name="sensors.force_bias",
        kind="double_array",
        default=[0.0, 0.0],
        unit="N",
        description="the F/T sensor's bias [x, y] in its own frame, added to the published force "
        "(changeable while running: a drifting bias for ~/tare); on a URDF arm [fx, fy, fz] or "
        "[fx, fy, fz, mx, my, mz] (N, N·m; the rest 0)",
        minimum=-1e4,
        maximum=1e4,
        length=2,
    ),
    ParamSpec(
        name="sensors.wrench_frame",
        kind="string",
        default="base",
        unit="-",
        description=f"frame of the published force: base (base_link) or tool ({TOOL_FRAME}, x along link 2: "
        "F_e rotated by -(q1 + q2))",
        choices=WRENCH_FRAMES,
        read_only=True,
    ),
    ParamSpec(
        name="sensors.wrench_stamp_offset",
        kind="double",
        default=0.0,
        unit="s",
        description="the wrench's stamp minus the state's (an F/T driver on its own clock; a stamp before 0 "
        "is 0); the values are those of the step",
        minimum=-1.0,
        maximum=1.0,
    ),
)


def check_driver_values(values: Mapping[str, Any]) -> None:
    """Raise ParameterError, saying why, for validated simulator values that cannot go together."""
    if values["clock"] == "wall" and values["mode"] != "realtime":
        raise ParameterError(
            f"clock = wall needs mode = realtime, got mode = {values['mode']}: a lockstep step waits for its "
            "command, so its time is the steps' (clock = sim), not the wall's"
        )
