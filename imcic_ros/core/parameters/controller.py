"""The controller node's parameters: the law, the period and the impedance, every law's own
gains (declared on its class, `ControlLaw.parameters`, joined here in registry order), then the
model, the process scheduling and the task, the real-arm settings and the limits and guard."""

from __future__ import annotations

from collections.abc import Mapping

from imcic_ros.core.laws import LAWS, ControlLaw
from imcic_ros.core.parameters.arm import ARM_PARAMS, CONTROLLER_ARM_PARAMS
from imcic_ros.core.parameters.real_arm import REAL_ARM_PARAMS
from imcic_ros.core.parameters.safety import SAFETY_PARAMS
from imcic_ros.core.parameters.scheduling import cpu_dma_latency, thread_priority
from imcic_ros.core.paramspec import ParamSpec, double, double_array
from imcic_ros.errors import UnknownLawError

__all__ = ["CONTROLLER_PARAMS", "controller_params"]

#: The controller's parameters before the laws' own: the control period and the impedance.
_HEAD: tuple[ParamSpec, ...] = (
    double(
        name="control_period",
        default=0.001,
        unit="s",
        minimum=0.0,
        maximum=0.1,
        minimum_exclusive=True,
        description="control period L; must match the simulator's 1/rate_hz",
    ),
    double_array(
        name="impedance.mass",
        default=(20.0, 20.0),
        unit="kg",
        minimum=0.0,
        maximum=1e4,
        minimum_exclusive=True,
        description="desired mass Md, diagonal [x, y] (Section IV-B); a URDF arm: one, or one per task axis",
    ),
    double_array(
        name="impedance.damping",
        default=(900.0, 900.0),
        unit="N*s/m",
        minimum=0.0,
        maximum=1e6,
        description="desired damping Bd, diagonal [x, y]; a URDF arm: one, or one per task axis",
    ),
    double_array(
        name="impedance.stiffness",
        default=(400.0, 400.0),
        unit="N/m",
        minimum=0.0,
        maximum=1e7,
        description="desired stiffness Kd, diagonal [x, y]; a URDF arm: one, or one per task axis",
    ),
)

#: The controller's parameters after the laws' own: the model, the limits and the task.
_TAIL: tuple[ParamSpec, ...] = (
    double_array(
        name="model.link_masses",
        default=(10.05, 6.14),
        unit="kg",
        minimum=0.0,
        maximum=1e3,
        minimum_exclusive=True,
        description="link masses of the controller's model (10 % below the plant's)",
    ),
    double_array(
        name="model.link_lengths",
        default=(0.35, 0.294),
        unit="m",
        minimum=0.0,
        maximum=10.0,
        minimum_exclusive=True,
        description="link lengths of the controller's model (the kinematics)",
    ),
    double(
        name="model.gravity",
        default=0.0,
        unit="m/s^2",
        minimum=-20.0,
        maximum=20.0,
        description="gravity of the controller's model, along -y (assumed 0: horizontal arm)",
    ),
    thread_priority("beside a driver or a realtime simulator; in lockstep it only takes turns"),
    cpu_dma_latency("machine-wide: either node's request serves both"),
    ParamSpec(
        name="wait_for_subscribers",
        kind="integer",
        default=0,
        unit="-",
        minimum=0,
        maximum=300,
        read_only=True,
        description=(
            "subscribe to no state until /effort_controller/commands, /imcic/reference and "
            "/imcic/impedance_error have this many readers matched in all (4: the simulator's of the "
            "commands and a recorder's of all three): a simulator that waits for its own subscribers "
            "then starts only once none of the answers can be missed"
        ),
    ),
    double_array(
        name="trajectory.times",
        default=(0.0, 1.0, 5.0, 6.0, 15.0, 16.0, 19.0, 20.0),
        unit="s",
        minimum=0.0,
        maximum=1e5,
        length=None,
        description="knot times of the minimum-jerk task (assumed, docs/scenario.md)",
    ),
    double_array(
        name="trajectory.x",
        default=(0.30, 0.30, 0.30, 0.30, -0.10, -0.10, -0.10, -0.10),
        unit="m",
        minimum=-10.0,
        maximum=10.0,
        length=None,
        description="knot x positions (base frame)",
    ),
    double_array(
        name="trajectory.y",
        default=(0.25, 0.25, 0.48, 0.48, 0.48, 0.48, 0.25, 0.25),
        unit="m",
        minimum=-10.0,
        maximum=10.0,
        length=None,
        description="knot y positions",
    ),
)


def controller_params(laws: Mapping[str, type[ControlLaw]] = LAWS) -> tuple[ParamSpec, ...]:
    """The controller node's parameters for the registry `laws`: `law` (one of its names), the
    period and the impedance, every law's own `parameters` in registry order, then the model,
    the limits and the task, all changeable at runtime but the `read_only` ones (the period, the
    masses, the limits, the scheduling: set at start-up)."""
    law = ParamSpec(
        name="law",
        kind="string",
        default="imc_tde",
        unit="-",
        choices=tuple(laws),
        choice_error=UnknownLawError,
        description="the impedance control law",
    )
    own = tuple(spec for cls in laws.values() for spec in cls.parameters)
    return (law, *_HEAD, *own, *_TAIL, *REAL_ARM_PARAMS, *SAFETY_PARAMS, *ARM_PARAMS, *CONTROLLER_ARM_PARAMS)


#: Parameters of the controller node, from the law registry `LAWS`.
CONTROLLER_PARAMS: tuple[ParamSpec, ...] = controller_params()
