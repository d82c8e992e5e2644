"""The arm from its URDF: the parameters both nodes take (`ARM_PARAMS`), the controller's own
(`CONTROLLER_ARM_PARAMS`) and the simulator's (`SIM_ARM_PARAMS`).

Empty `robot_description` and `robot_description_file` keep the paper's planar 2-DOF arm and
its closed form, and every parameter here is then unused. All are read at start-up: a URDF,
its frames or its task space change with a restart of the node.
"""

from __future__ import annotations

from imcic_ros.core.paramspec import ParamSpec, double, double_array

__all__ = ["ARM_PARAMS", "CONTROLLER_ARM_PARAMS", "SIM_ARM_PARAMS", "TASK_SPACE_CHOICES"]

#: The values of `task.space` (core/task_space's kinds).
TASK_SPACE_CHOICES = ("planar", "position", "pose")


def _text(name: str, description: str) -> ParamSpec:
    return ParamSpec(name=name, kind="string", default="", unit="-", read_only=True, description=description)


#: Both nodes: which arm, which chain of it, which task space.
ARM_PARAMS: tuple[ParamSpec, ...] = (
    _text(
        "robot_description",
        "the arm's URDF text, as robot_state_publisher and ros2_control take it; empty (and no "
        "robot_description_file): the paper's planar 2-DOF arm. Read at start-up: a new URDF needs a restart",
    ),
    _text(
        "robot_description_file",
        "the same from a file (urdf/panda.urdf, urdf/ur5.urdf, any other); give one of the two, not both",
    ),
    _text("base_frame", "URDF arm: the chain's base, the frame of every Cartesian value (empty: the URDF's root link)"),
    _text("tool_frame", "URDF arm: the chain's end, the controlled point and the F/T sensor's frame (required)"),
    ParamSpec(
        name="locked_joints",
        kind="string_array",
        default=[],
        unit="-",
        read_only=True,
        allow_empty=True,
        description=(
            "URDF arm: movable joints held fixed off the chain, each 'name:position' (rad, or m for a "
            "prismatic joint), e.g. ['panda_finger_joint1:0.02', 'panda_finger_joint2:0.02']"
        ),
    ),
    ParamSpec(
        name="task.space",
        kind="string",
        default="planar",
        unit="-",
        read_only=True,
        choices=TASK_SPACE_CHOICES,
        description=(
            "URDF arm: the task coordinates, planar (x, y of the tool), position (x, y, z) or pose (x, y, z and "
            "the orientation error rx, ry, rz about the orientation at activation, whose F_e is the F/T sensor's "
            "moment); the impedance, tde.mbar and the laws' gains take one value per task axis (a pose's "
            "rotational ones in kg*m^2, N*m*s/rad, N*m/rad)"
        ),
    ),
)

def _gain(name: str, default: float, unit: str, description: str) -> ParamSpec:
    """A gain of the null-space posture: one value, or one per joint."""
    return double_array(name=name, default=(default,), unit=unit, minimum=0.0, maximum=1e5, length=None,
                        description=description)


#: The controller's: its model, the null-space posture of a redundant arm, the task's z.
CONTROLLER_ARM_PARAMS: tuple[ParamSpec, ...] = (
    double(
        name="model.mass_scale",
        default=1.0,
        unit="-",
        minimum=0.0,
        maximum=10.0,
        minimum_exclusive=True,
        read_only=True,
        description="URDF arm: every link's mass and inertia in the controller's model times this (a model "
        "error, e.g. 0.9; the paper's arm: model.link_masses)",
    ),
    _gain("nullspace.stiffness", 50.0, "N*m/rad",
          "URDF arm, redundant (more joints than task axes): the posture's stiffness K_n, one value or one per "
          "joint, through the dynamically consistent projector (no task force); 0 with nullspace.damping 0: no "
          "posture term"),
    _gain("nullspace.damping", 10.0, "N*m*s/rad", "URDF arm, redundant: the posture's damping B_n, one value or "
          "one per joint"),
    double_array(
        name="nullspace.posture",
        default=(),
        unit="rad",
        minimum=-100.0,
        maximum=100.0,
        length=None,
        allow_empty=True,
        description="URDF arm, redundant: the posture q_n, one value per joint (empty: the posture measured "
        "at activation); the stability check solves the task's path from it, the tool's orientation held",
    ),
    double_array(
        name="trajectory.z",
        default=(0.0,) * 8,
        unit="m",
        minimum=-10.0,
        maximum=10.0,
        length=None,
        description="knot z positions (task.space position and pose; the planar task has none)",
    ),
)


def _unset(name: str, unit: str, bound: float, length: int | None, description: str) -> ParamSpec:
    """A read-only array of the simulator's URDF arm, empty when not given."""
    return double_array(name=name, default=(), unit=unit, minimum=-bound, maximum=bound, length=length,
                        allow_empty=True, read_only=True, description=description)


#: The simulator's: the wall as a plane, the posture at start, gravity.
SIM_ARM_PARAMS: tuple[ParamSpec, ...] = (
    _unset("wall.point", "m", 10.0, 3,
           "URDF arm: a point [x, y, z] of the wall's plane, base frame (empty: the task's wall for the Panda and "
           "the UR5 of urdf/, else no wall); the paper's arm: wall.y"),
    _unset("wall.normal", "-", 1e3, 3,
           "URDF arm: the wall's normal [x, y, z] out of the wall towards the arm (normalised; given with "
           "wall.point)"),
    _unset("initial_positions", "rad", 100.0, None,
           "URDF arm: the joints at rest at t = 0, one per joint (empty: the paper's task's first knot by inverse "
           "kinematics, for the Panda and the UR5 of urdf/); the paper's arm: initial_position"),
    double_array(
        name="arm.gravity",
        default=(0.0, 0.0, 0.0),
        unit="m/s^2",
        minimum=-20.0,
        maximum=20.0,
        length=3,
        read_only=True,
        description="URDF arm: gravity [x, y, z] in the base frame (assumed 0, as the paper's horizontal arm; "
        "a table-top arm: [0, 0, -9.81]); the paper's arm: gravity",
    ),
)
