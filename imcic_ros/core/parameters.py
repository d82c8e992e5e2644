"""One declaration per parameter: name, type, default, unit, range, description.

The ROS nodes build their ParameterDescriptors from these, `validate` (`paramspec.py`)
enforces them, `config/scenario.yaml` is generated from them (`imcic params --write`), and the
in-process runner reads the same values, so nothing repeats a default or a bound. A law's own
gains are declared on its class (`ControlLaw.parameters`) and join the controller's here, in
registry order. Defaults are SCENARIO.md's; those the paper does not give are marked *assumed*.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from imcic_ros.core.arm_contract_params import ARM_CONTRACT_PARAMS
from imcic_ros.core.driver_params import DRIVER_PARAMS
from imcic_ros.core.laws import LAWS, ControlLaw
from imcic_ros.core.paramspec import ParamSpec, validate
from imcic_ros.core.paramspec import double as _d
from imcic_ros.core.paramspec import double_array as _a
from imcic_ros.errors import ParameterError, UnknownLawError
from imcic_ros.interface import CONTROLLER_NODE, RECORDED_TOPICS, RECORDER_NODE, SIM_NODE

__all__ = [
    "CONTROLLER_NODE",
    "CONTROLLER_PARAMS",
    "RECORDER_NODE",
    "RECORDER_PARAMS",
    "SIM_NODE",
    "SIM_PARAMS",
    "ParamSpec",
    "controller_params",
    "defaults",
    "merge",
    "runtime_names",
    "spec_table",
    "validate",
]


def _thread_priority(what: str) -> ParamSpec:
    """`thread_priority` of a node (imcic_ros.nodes.scheduling): 0 = the normal scheduler."""
    return ParamSpec(
        "thread_priority",
        "integer",
        0,
        "-",
        "0: the normal scheduler; 1-99: every thread of the process under SCHED_FIFO at this priority, "
        f"set at start-up ({what}); needs root, CAP_SYS_NICE or an rtprio limit, else a warning and "
        "the normal scheduler",
        0,
        99,
        read_only=True,
    )


def _cpu_dma_latency(what: str) -> ParamSpec:
    """`cpu_dma_latency` of a node (imcic_ros.nodes.scheduling): -1 = leave the machine's power
    management alone."""
    return ParamSpec(
        "cpu_dma_latency",
        "integer",
        -1,
        "us",
        "-1: the machine's CPU power management as it is; 0-10000: while the process runs, a PM QoS "
        "request on /dev/cpu_dma_latency keeps idle CPUs out of states slower to wake than this "
        f"(0: idle CPUs poll instead of halting, as cyclictest does; {what}); set at start-up; needs "
        "write access to the device (root), else a warning and nothing changed",
        -1,
        10000,
        read_only=True,
    )


#: The controller's parameters before the laws' own: the control period and the impedance.
_CONTROLLER_HEAD: tuple[ParamSpec, ...] = (
    _d("control_period", 0.001, "s", "control period L; must match the simulator's 1/rate_hz", 0.0, 0.1, True),
    _a("impedance.mass", (20.0, 20.0), "kg", "desired mass Md, diagonal [x, y] (Section IV-B)", 0.0, 1e4, True),
    _a("impedance.damping", (900.0, 900.0), "N*s/m", "desired damping Bd, diagonal [x, y]", 0.0, 1e6),
    _a("impedance.stiffness", (400.0, 400.0), "N/m", "desired stiffness Kd, diagonal [x, y]", 0.0, 1e7),
)

#: The controller's parameters after the laws' own: the model, the limits and the task.
_CONTROLLER_TAIL: tuple[ParamSpec, ...] = (
    _a(
        "model.link_masses",
        (10.05, 6.14),
        "kg",
        "link masses of the controller's model (10 % below the plant's)",
        0.0,
        1e3,
        True,
    ),
    _a(
        "model.link_lengths",
        (0.35, 0.294),
        "m",
        "link lengths of the controller's model (the kinematics)",
        0.0,
        10.0,
        True,
    ),
    _d(
        "model.gravity",
        0.0,
        "m/s^2",
        "gravity of the controller's model, along -y (assumed 0: horizontal arm)",
        -20.0,
        20.0,
    ),
    _d("effort_limit", 300.0, "N*m", "joint torque saturation, both joints (assumed)", 0.0, 1e4, True),
    _d("state_timeout", 0.05, "s", "no command is sent from a state older than this (sim time)", 0.0, 10.0, True),
    _thread_priority("for a realtime simulator: in lockstep it only takes turns from a recorder"),
    _cpu_dma_latency("machine-wide: either node's request serves both"),
    ParamSpec(
        "wait_for_subscribers",
        "integer",
        0,
        "-",
        "subscribe to no state until /effort_controller/commands, /imcic/reference and "
        "/imcic/impedance_error have this many readers matched in all (4: the simulator's of the "
        "commands and a recorder's of all three): a simulator that waits for its own subscribers "
        "then starts only once none of the answers can be missed",
        0,
        300,
        read_only=True,
    ),
    _a(
        "trajectory.times",
        (0.0, 1.0, 5.0, 6.0, 15.0, 16.0, 19.0, 20.0),
        "s",
        "knot times of the minimum-jerk task (assumed, SCENARIO.md)",
        0.0,
        1e5,
        length=None,
    ),
    _a(
        "trajectory.x",
        (0.30, 0.30, 0.30, 0.30, -0.10, -0.10, -0.10, -0.10),
        "m",
        "knot x positions",
        -10.0,
        10.0,
        length=None,
    ),
    _a(
        "trajectory.y",
        (0.25, 0.25, 0.48, 0.48, 0.48, 0.48, 0.25, 0.25),
        "m",
        "knot y positions",
        -10.0,
        10.0,
        length=None,
    ),
)


def controller_params(laws: Mapping[str, type[ControlLaw]] = LAWS) -> tuple[ParamSpec, ...]:
    """The controller node's parameters for the registry `laws`: `law` (one of its names), the
    period and the impedance, every law's own `parameters` in registry order, then the model,
    the limits and the task, all changeable at runtime but `thread_priority` (set at start-up)."""
    law = ParamSpec(
        "law", "string", "imc_tde", "-", "the impedance control law", choices=tuple(laws), choice_error=UnknownLawError
    )
    own = tuple(spec for cls in laws.values() for spec in cls.parameters)
    return (law, *_CONTROLLER_HEAD, *own, *_CONTROLLER_TAIL, *ARM_CONTRACT_PARAMS)


#: Parameters of the controller node, from the law registry `LAWS`.
CONTROLLER_PARAMS: tuple[ParamSpec, ...] = controller_params()

#: Parameters of the simulator node.
SIM_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec(
        "mode",
        "string",
        "lockstep",
        "-",
        "lockstep: step k+1 waits for the command answering step k; "
        "realtime: 1 kHz wall-clock loop with zero-order hold",
        choices=("lockstep", "realtime"),
        read_only=True,
    ),
    _d("rate_hz", 1000.0, "Hz", "simulation and publication rate 1/L (L <= 0.1 s)", 10.0, 20000.0, read_only=True),
    _d(
        "duration",
        20.0,
        "s",
        "sim time after which the simulator stops; 0 = run until stopped",
        0.0,
        1e6,
        read_only=True,
    ),
    _d("payload_mass", 0.0, "kg", "point mass at the tip, unknown to the controller (6 kg in the paper)", 0.0, 100.0),
    _a("arm.link_lengths", (0.35, 0.294), "m", "link lengths l1, l2", 0.0, 10.0, True, read_only=True),
    _a(
        "arm.link_masses",
        (11.17, 6.82),
        "kg",
        "link masses m1, m2 (uniform rods, assumed)",
        0.0,
        1e3,
        True,
        read_only=True,
    ),
    _d("gravity", 0.0, "m/s^2", "gravity along -y (assumed 0: horizontal arm)", -20.0, 20.0, read_only=True),
    _d("wall.y", 0.45, "m", "the wall is the line y = wall.y (assumed)", -10.0, 10.0, read_only=True),
    _d("wall.stiffness", 1.5e5, "N/m", "wall stiffness Ke", 0.0, 1e9, read_only=True),
    _d("wall.damping", 0.0, "N*s/m", "wall damping (0 in the paper)", 0.0, 1e7, read_only=True),
    _a(
        "friction.coulomb",
        (2.0, 3.08),
        "N*m",
        "Coulomb friction c per joint (also the stiction limit)",
        0.0,
        1e3,
        read_only=True,
    ),
    _a("friction.viscous", (0.614, 0.614), "N*m*s/rad", "viscous friction b per joint", 0.0, 1e3, read_only=True),
    ParamSpec(
        "friction.model",
        "string",
        "stick_slip",
        "-",
        "stick_slip: Coulomb friction with stiction, event-located (a joint at rest stays at rest "
        "until the torque on it exceeds c); tanh: smoothed as c*tanh(qdot/v_s)",
        choices=("stick_slip", "tanh"),
        read_only=True,
    ),
    _d(
        "friction.smoothing_velocity",
        1e-3,
        "rad/s",
        "v_s of friction.model tanh (results converge only for v_s <= 1e-3)",
        0.0,
        10.0,
        True,
        read_only=True,
    ),
    ParamSpec(
        "integrator.substeps",
        "integer",
        0,
        "-",
        "RK4 steps per control period; 0 = chosen from the stiffest time constant; "
        "a number outside RK4's stability region is refused",
        0,
        100_000,
        read_only=True,
    ),
    _a(
        "initial_position",
        (0.30, 0.25),
        "m",
        "tip position at rest at t = 0 (inverse kinematics, q2 > 0)",
        -10.0,
        10.0,
        read_only=True,
    ),
    _d(
        "command_timeout",
        0.1,
        "s",
        "wall-clock time without a command after which zero torque is applied",
        0.0,
        100.0,
        True,
        read_only=True,
    ),
    ParamSpec(
        "sensors.encoder_resolution",
        "integer",
        0,
        "counts/rev",
        "joint encoders: counts per revolution, angles reported as floor(q/step)*step; 0 = ideal",
        0,
        2**40,
        read_only=True,
    ),
    ParamSpec(
        "sensors.velocity",
        "string",
        "ideal",
        "-",
        "joint velocity: ideal (true, plus noise.velocity), difference (of the reported angles over L), "
        "filtered (that difference through a first-order low-pass at sensors.velocity_cutoff)",
        choices=("ideal", "difference", "filtered"),
        read_only=True,
    ),
    _d(
        "sensors.velocity_cutoff",
        100.0,
        "Hz",
        "cut-off of the velocity low-pass (sensors.velocity = filtered)",
        0.0,
        1e5,
        True,
        read_only=True,
    ),
    _d("noise.position", 0.0, "rad", "std of the joint-angle noise (before the encoder)", 0.0, 1.0, read_only=True),
    _d(
        "noise.velocity",
        0.0,
        "rad/s",
        "std of the joint-velocity noise (sensors.velocity = ideal only)",
        0.0,
        100.0,
        read_only=True,
    ),
    _d("noise.force", 0.0, "N", "std of the force-sensor noise, each axis", 0.0, 1e4, read_only=True),
    _d(
        "sensors.force_resolution",
        0.0,
        "N",
        "force-sensor resolution: F_e reported rounded to this step; 0 = ideal",
        0.0,
        1e3,
        read_only=True,
    ),
    ParamSpec(
        "sensors.delay_steps",
        "integer",
        0,
        "periods",
        "measurements are published this many periods after they were taken (stamped when published)",
        0,
        1000,
        read_only=True,
    ),
    ParamSpec(
        "actuator.delay_steps",
        "integer",
        0,
        "periods",
        "commands are applied this many periods after the state they answer",
        0,
        1000,
        read_only=True,
    ),
    ParamSpec("noise.seed", "integer", 0, "-", "seed of the noise generator", 0, 2**31 - 1, read_only=True),
    ParamSpec(
        "wait_for_subscribers",
        "integer",
        1,
        "-",
        "publish nothing until /joint_states and /ft_sensor/wrench each have this many "
        "subscribers (the controller, a recorder): none of the run is missed",
        0,
        100,
        read_only=True,
    ),
    ParamSpec(
        "command_source",
        "string",
        CONTROLLER_NODE,
        "-",
        "the node whose commands are applied (resolved in the simulator's namespace); commands of any "
        "other publisher are refused and counted (foreign_commands); empty: every publisher's",
        read_only=True,
    ),
    ParamSpec(
        "hold_at_end",
        "bool",
        False,
        "-",
        "at the end of `duration`: false exits; true holds the last state (no step, services and "
        "parameters answer) until ~/reset starts the next run, which waits for wait_for_subscribers again",
        read_only=True,
    ),
    ParamSpec(
        "stats_file",
        "string",
        "",
        "-",
        "if set, the counters of each run are written here as JSON at its end (and at exit)",
        read_only=True,
    ),
    _thread_priority("in realtime mode only: a lockstep run waits for its controller anyway"),
    _cpu_dma_latency("machine-wide: either node's request serves both"),
    *DRIVER_PARAMS,
)

#: Parameters of the recorder node. `topics` default: every topic of INTERFACE.md plus the
#: parameter events and the log.
RECORDER_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec(
        "output",
        "string",
        "",
        "-",
        "the bag folder to create (must not exist); set while running, the current bag is closed and "
        "the next one started there ('' closes it and records nothing until the next output)",
    ),
    ParamSpec("topics", "string_array", list(RECORDED_TOPICS), "-", "the topics to record", read_only=True),
    _d(
        "flush_period",
        0.5,
        "s",
        "wall-clock period of handing the data to the OS: what a SIGKILL can lose at most",
        0.01,
        10.0,
        read_only=True,
    ),
)

_BY_NODE: dict[str, tuple[ParamSpec, ...]] = {
    CONTROLLER_NODE: CONTROLLER_PARAMS,
    SIM_NODE: SIM_PARAMS,
    RECORDER_NODE: RECORDER_PARAMS,
}


def runtime_names(node: str) -> frozenset[str]:
    """The parameters of `node` that may change while it runs: those not `read_only`. This is
    the one runtime rule: both nodes enforce it, `ros2 param describe` shows it, the
    in-process runner and `run_experiment` check scheduled changes against it."""
    return frozenset(s.name for s in _BY_NODE[node] if not s.read_only)


def specs(node: str) -> dict[str, ParamSpec]:
    """name → spec for `node` (CONTROLLER_NODE, SIM_NODE or RECORDER_NODE)."""
    try:
        return {s.name: s for s in _BY_NODE[node]}
    except KeyError:
        raise ParameterError(f"unknown node {node!r}; known: {', '.join(_BY_NODE)}") from None


def defaults(node: str) -> dict[str, Any]:
    """name → default value for `node`."""
    return {s.name: (list(s.default) if isinstance(s.default, list) else s.default) for s in _BY_NODE[node]}


def merge(node: str, base: Mapping[str, Any], changes: Mapping[str, Any]) -> dict[str, Any]:
    """`base` with `changes` applied, every change validated; unknown names are an error."""
    table = specs(node)
    out = dict(base)
    for name, value in changes.items():
        if name not in table:
            raise ParameterError(f"{node} has no parameter {name!r}; known: {', '.join(sorted(table))}")
        out[name] = validate(table[name], value)
    return out


def spec_table(node: str) -> str:
    """A Markdown table of `node`'s parameters, for the docs."""
    rows = ["| parameter | default | unit | allowed | description |", "| --- | --- | --- | --- | --- |"]
    for s in _BY_NODE[node]:
        rows.append(f"| `{s.name}` | `{s.default}` | {s.unit} | {s.range_text()} | {s.description} |")
    return "\n".join(rows)
