"""The controller's parameters for running beside a real arm's driver (ros2_control's
joint_state_broadcaster, force_torque_sensor_broadcaster and an effort forward controller):
activation, where the reference comes from, the F/T chain and how the measurements are read.
Their defaults keep the simulator's runs as they are."""

from __future__ import annotations

from imcic_ros.core.force_sensor import WRENCH_FRAMES
from imcic_ros.core.paramspec import ParamSpec
from imcic_ros.core.reference import REFERENCE_SOURCES
from imcic_ros.interface import JOINT_NAMES

__all__ = ["EFFORT_FEEDBACK", "REAL_ARM_PARAMS", "WRENCH_PAIRINGS"]

#: `wrench.pairing` values.
WRENCH_PAIRINGS: tuple[str, ...] = ("stamp", "latest")
#: `effort_feedback` values.
EFFORT_FEEDBACK: tuple[str, ...] = ("applied", "measured")

REAL_ARM_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec(
        name="autostart",
        kind="bool",
        default=True,
        unit="-",
        description="configure and activate the (lifecycle) node at start-up; false: it waits, unconfigured, "
        "for `ros2 lifecycle set /imcic_controller configure` and `activate`",
        read_only=True,
    ),
    ParamSpec(
        name="joints",
        kind="string_array",
        default=list(JOINT_NAMES),
        unit="-",
        description="the JointState names of the shoulder and the elbow, in the model's order; matched by "
        "name in any order, other joints ignored",
        length=2,
        read_only=True,
    ),
    ParamSpec(
        name="reference.source",
        kind="string",
        default="task",
        unit="-",
        description="task: the scripted knots from activation (after an approach when the tip starts away "
        "from the first knot); hold: the pose at activation; target: follow ~/target",
        choices=REFERENCE_SOURCES,
    ),
    ParamSpec(
        name="reference.approach_time",
        kind="double",
        default=3.0,
        unit="s",
        description="shortest duration of the minimum-jerk move from the measured tip to the task's first knot "
        "(longer where reference.max_speed asks)",
        minimum=0.0,
        maximum=600.0,
        minimum_exclusive=True,
    ),
    ParamSpec(
        name="reference.approach_tolerance",
        kind="double",
        default=0.005,
        unit="m",
        description="no approach when the tip is at most this far from the task's first knot at activation",
        minimum=0.0,
        maximum=10.0,
    ),
    ParamSpec(
        name="reference.max_speed",
        kind="double",
        default=0.1,
        unit="m/s",
        description="peak tip speed of a minimum-jerk move: the approach to the task's first knot (which takes "
        "longer than reference.approach_time where needed) and the move to a ~/target",
        minimum=0.0,
        maximum=10.0,
        minimum_exclusive=True,
    ),
    ParamSpec(
        name="wrench.frame",
        kind="string",
        default="base",
        unit="-",
        description="frame of the measured force: base (base_link) or tool (x along link 2: rotated by q1 + q2 "
        "into base_link)",
        choices=WRENCH_FRAMES,
    ),
    ParamSpec(
        name="wrench.pairing",
        kind="string",
        default="stamp",
        unit="-",
        description="stamp: a state is commanded with the wrench of the same stamp (lockstep); latest: with "
        "the newest wrench no older than wrench.max_age (a stand-alone F/T driver)",
        choices=WRENCH_PAIRINGS,
    ),
    ParamSpec(
        name="wrench.max_age",
        kind="double",
        default=0.01,
        unit="s",
        description="with wrench.pairing latest: the oldest wrench (by stamp, against the state's) still used",
        minimum=0.0,
        maximum=10.0,
    ),
    ParamSpec(
        name="effort_feedback",
        kind="string",
        default="applied",
        unit="-",
        description="what JointState's effort is: applied (the torque the arm got, as the simulator "
        "publishes: the law restarts from it after steps it did not command) or measured (a driver's "
        "reading: never taken as the torque applied)",
        choices=EFFORT_FEEDBACK,
    ),
    ParamSpec(
        name="ft.offset",
        kind="double_array",
        default=[0.0, 0.0],
        unit="N",
        description="the F/T sensor's bias [x, y] in its own frame, subtracted from the measured force "
        "(~/tare sets it); on a URDF arm [fx, fy, fz] or [fx, fy, fz, mx, my, mz] (N, N·m; the rest 0)",
        minimum=-1e4,
        maximum=1e4,
        length=2,
    ),
    ParamSpec(
        name="ft.tare_samples",
        kind="integer",
        default=200,
        unit="-",
        description="how many of the latest force samples ~/tare averages",
        minimum=1,
        maximum=100_000,
    ),
    ParamSpec(
        name="ft.tare_max_force",
        kind="double",
        default=10.0,
        unit="N",
        description="~/tare is refused when the force left after ft.offset is above this: the tip is in contact",
        minimum=0.0,
        maximum=1e4,
        minimum_exclusive=True,
    ),
    ParamSpec(
        name="ft.filter_cutoff",
        kind="double",
        default=0.0,
        unit="Hz",
        description="cutoff of the second-order Butterworth low-pass on the force the law reads (0: off); "
        "below the Nyquist frequency of control_period",
        minimum=0.0,
        maximum=1e5,
    ),
)
