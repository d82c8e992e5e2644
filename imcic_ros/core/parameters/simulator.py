"""The simulator node's parameters: the stepping, the arm, the wall, friction, the integrator,
the run's start, the sensors and actuator (`sensors`), the run's end, and the process
scheduling (`scheduling`)."""

from __future__ import annotations

from imcic_ros.core.parameters.arm import ARM_PARAMS, SIM_ARM_PARAMS
from imcic_ros.core.parameters.driver import DRIVER_PARAMS
from imcic_ros.core.parameters.scheduling import cpu_dma_latency, thread_priority
from imcic_ros.core.parameters.sensors import SENSOR_PARAMS
from imcic_ros.core.paramspec import ParamSpec, double, double_array
from imcic_ros.interface import CONTROLLER_NODE

__all__ = ["SIM_PARAMS"]

#: Parameters of the simulator node.
SIM_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec(
        name="mode",
        kind="string",
        default="lockstep",
        unit="-",
        choices=("lockstep", "realtime"),
        read_only=True,
        description=(
            "lockstep: step k+1 waits for the command answering step k; "
            "realtime: 1 kHz wall-clock loop with zero-order hold"
        ),
    ),
    double(
        name="rate_hz",
        default=1000.0,
        unit="Hz",
        minimum=10.0,
        maximum=20000.0,
        read_only=True,
        description="simulation and publication rate 1/L (L <= 0.1 s)",
    ),
    double(
        name="duration",
        default=20.0,
        unit="s",
        minimum=0.0,
        maximum=1e6,
        read_only=True,
        description="sim time after which the simulator stops; 0 = run until stopped",
    ),
    double(
        name="payload_mass",
        default=0.0,
        unit="kg",
        minimum=0.0,
        maximum=100.0,
        description="point mass at the tip, unknown to the controller (6 kg in the paper)",
    ),
    double_array(
        name="arm.link_lengths",
        default=(0.35, 0.294),
        unit="m",
        minimum=0.0,
        maximum=10.0,
        minimum_exclusive=True,
        read_only=True,
        description="link lengths l1, l2",
    ),
    double_array(
        name="arm.link_masses",
        default=(11.17, 6.82),
        unit="kg",
        minimum=0.0,
        maximum=1e3,
        minimum_exclusive=True,
        read_only=True,
        description="link masses m1, m2 (uniform rods, assumed)",
    ),
    double(
        name="gravity",
        default=0.0,
        unit="m/s^2",
        minimum=-20.0,
        maximum=20.0,
        read_only=True,
        description="gravity along -y (assumed 0: horizontal arm)",
    ),
    double(
        name="wall.y",
        default=0.45,
        unit="m",
        minimum=-10.0,
        maximum=10.0,
        read_only=True,
        description="the wall is the line y = wall.y (assumed)",
    ),
    double(
        name="wall.stiffness",
        default=1.5e5,
        unit="N/m",
        minimum=0.0,
        maximum=1e9,
        read_only=True,
        description="wall stiffness Ke",
    ),
    double(
        name="wall.damping",
        default=0.0,
        unit="N*s/m",
        minimum=0.0,
        maximum=1e7,
        read_only=True,
        description="wall damping (0 in the paper)",
    ),
    double_array(
        name="friction.coulomb",
        default=(2.0, 3.08),
        unit="N*m",
        minimum=0.0,
        maximum=1e3,
        read_only=True,
        description="Coulomb friction c per joint (also the stiction limit); a URDF arm: the friction of "
        "the URDF's dynamics tags unless one value, or one per joint, is given",
    ),
    double_array(
        name="friction.viscous",
        default=(0.614, 0.614),
        unit="N*m*s/rad",
        minimum=0.0,
        maximum=1e3,
        read_only=True,
        description="viscous friction b per joint; a URDF arm: the damping of the URDF's dynamics tags unless given",
    ),
    ParamSpec(
        name="friction.model",
        kind="string",
        default="stick_slip",
        unit="-",
        choices=("stick_slip", "tanh"),
        read_only=True,
        description=(
            "stick_slip: Coulomb friction with stiction, event-located (a joint at rest stays at rest "
            "until the torque on it exceeds c); tanh: smoothed as c*tanh(qdot/v_s)"
        ),
    ),
    double(
        name="friction.smoothing_velocity",
        default=1e-3,
        unit="rad/s",
        minimum=0.0,
        maximum=10.0,
        minimum_exclusive=True,
        read_only=True,
        description="v_s of friction.model tanh (results converge only for v_s <= 1e-3)",
    ),
    ParamSpec(
        name="integrator.substeps",
        kind="integer",
        default=0,
        unit="-",
        minimum=0,
        maximum=100_000,
        read_only=True,
        description=(
            "RK4 steps per control period; 0 = chosen from the stiffest time constant; "
            "a number outside RK4's stability region is refused"
        ),
    ),
    double_array(
        name="initial_position",
        default=(0.30, 0.25),
        unit="m",
        minimum=-10.0,
        maximum=10.0,
        read_only=True,
        description="tip position at rest at t = 0 (inverse kinematics, q2 > 0)",
    ),
    double(
        name="command_timeout",
        default=0.1,
        unit="s",
        minimum=0.0,
        maximum=100.0,
        minimum_exclusive=True,
        read_only=True,
        description="wall-clock time without a command after which zero torque is applied",
    ),
    *SENSOR_PARAMS,
    ParamSpec(
        name="wait_for_subscribers",
        kind="integer",
        default=1,
        unit="-",
        minimum=0,
        maximum=100,
        read_only=True,
        description=(
            "publish nothing until /joint_states and /ft_sensor/wrench each have this many "
            "subscribers (the controller, a recorder): none of the run is missed"
        ),
    ),
    ParamSpec(
        name="command_source",
        kind="string",
        default=CONTROLLER_NODE,
        unit="-",
        read_only=True,
        description=(
            "the node whose commands are applied (resolved in the simulator's namespace); commands of any "
            "other publisher are refused and counted (foreign_commands); empty: every publisher's"
        ),
    ),
    ParamSpec(
        name="hold_at_end",
        kind="bool",
        default=False,
        unit="-",
        read_only=True,
        description=(
            "at the end of `duration`: false exits; true holds the last state (no step, services and "
            "parameters answer) until ~/reset starts the next run, which waits for wait_for_subscribers again"
        ),
    ),
    ParamSpec(
        name="stats_file",
        kind="string",
        default="",
        unit="-",
        read_only=True,
        description="if set, the counters of each run are written here as JSON at its end (and at exit)",
    ),
    thread_priority("in realtime mode only: a lockstep run waits for its controller anyway"),
    cpu_dma_latency("machine-wide: either node's request serves both"),
    *DRIVER_PARAMS,
    *ARM_PARAMS,
    *SIM_ARM_PARAMS,
)
