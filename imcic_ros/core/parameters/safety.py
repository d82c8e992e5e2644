"""The controller's limits and its guard: what keeps a law that misbehaves from hurting an arm.

Defaults are for an arm beside its driver (the guard on, a torque that cannot step); the
`paper` profile turns the guard and the rate limit off and lifts the torque limit back to the
paper's study value, so that its ideal runs are studied to their end (core/profiles.py).
`joint_limits.*` default to urdf/imcic_arm.urdf's `<limit lower upper>`.
"""

from __future__ import annotations

from imcic_ros.core.paramspec import ParamSpec, double, double_array

__all__ = ["SAFETY_PARAMS", "WHILE_INACTIVE"]

SAFETY_PARAMS: tuple[ParamSpec, ...] = (
    double_array(
        name="effort_limit",
        default=(100.0, 100.0),
        unit="N*m",
        minimum=0.0,
        maximum=1e4,
        minimum_exclusive=True,
        scalar_ok=True,
        description="joint torque saturation per joint (one value: the same for every joint; a URDF arm: one, "
        "or one per joint of its chain, and left at this default at most the URDF's <limit effort>); "
        "changeable only while the controller is inactive",
    ),
    double(
        name="effort_rate_limit",
        default=5000.0,
        unit="N*m/s",
        minimum=0.0,
        maximum=1e7,
        description="largest change of a joint's torque between two commands, over the time between their "
        "states (activation starts from zero; a stop goes to zero at once); 0 = off",
    ),
    double(
        name="state_timeout",
        default=0.05,
        unit="s",
        minimum=0.0,
        maximum=10.0,
        minimum_exclusive=True,
        description="no command from a state older than this; while active, no command for this long "
        "(whatever the cause: no state, no wrench, unpaired or stale inputs) commands zero torque "
        "(on the node's clock)",
    ),
    double(
        name="safety.max_tracking_error",
        default=0.05,
        unit="m",
        minimum=0.0,
        maximum=10.0,
        description="the tip's largest distance from its reference; beyond it: zero torque, inactive, "
        "ERROR; 0 = off",
    ),
    double(
        name="safety.max_saturated_time",
        default=0.1,
        unit="s",
        minimum=0.0,
        maximum=60.0,
        description="the longest run of commands in which a joint's torque is at effort_limit; beyond it "
        "the same stop; 0 = off",
    ),
    double(
        name="safety.max_speed",
        default=0.5,
        unit="m/s",
        minimum=0.0,
        maximum=100.0,
        description="the tip's largest measured speed; beyond it the same stop; 0 = off",
    ),
    double_array(
        name="joint_limits.lower",
        default=(-1.5707963, 0.05),
        unit="rad",
        minimum=-100.0,
        maximum=100.0,
        description="lowest joint angles [q1, q2] a knot, the task's path, a target or a hold pose may need "
        "(inverse kinematics, elbow q2 > 0); default the URDF's",
    ),
    double_array(
        name="joint_limits.upper",
        default=(1.5707963, 3.0915927),
        unit="rad",
        minimum=-100.0,
        maximum=100.0,
        description="highest joint angles [q1, q2], as joint_limits.lower",
    ),
)

#: Parameters that may change only while the controller is inactive: a torque limit that moves
#: under a running law changes what the arm can be asked for between two of its steps.
WHILE_INACTIVE: frozenset[str] = frozenset({"effort_limit"})
