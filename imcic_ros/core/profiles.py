"""The named profiles: the conditions a run is made under, as parameter overrides of both nodes.

- `paper`: the paper's conditions (Section IV): ideal sensors and actuators, no delay, the
  plant's friction as Coulomb with stiction + viscous; the simulator's defaults are this
  profile's world. The controller's defaults are for an arm beside its driver (the observer
  estimate for one period of delay, PB-IC's gains tuned under real sensors, the guard on, a
  100 N·m limit and a rate limit); the profile names every controller setting of the paper's
  study that differs from them (`PAPER_CONTROLLER`: the published estimate, the gains tuned under
  ideal sensors, the guard and the rate limit off, 300 N·m), so its runs are studied to their end.
- `realistic` (*assumed*: values of a real arm of this size, each stated here):
  - joint encoders: 20-bit absolute on the joint side (2²⁰ counts/rev, 6.0 µrad, ≈ 3.8 µm at the
    tip at full reach), as on the output side of a harmonic drive;
  - joint velocity by backward difference of the encoder angles over L, as a drive without a
    velocity observer reports it (quantum Δ/L = 6.0e-3 rad/s);
  - F/T sensor: a 6-axis sensor of ±290 N in x, y (ATI Mini45 class) with a resolution of
    1/8 N and 0.1 N RMS noise at 1 kHz, unfiltered;
  - one period of delay in the loop: the command computed from the sample at t_k reaches the
    drives at t_{k+1} (`actuator.delay_steps` = 1), as in a cyclic bus (EtherCAT) that reads
    and writes once per cycle; the measurements themselves are not delayed further;
  - the controller's gains tuned under this profile (`imcic tune --profile realistic`);
  - variant `imc_tde_observer`: the proposed law with the observer estimate of
    core/laws/tde_estimators.py, matched to this arm's delay and velocity, tuned under it.
- `driver`: the simulator as a stand-in for a ros2_control arm's driver, the controller as it
  runs beside one: realtime on the wall clock (no /clock, `use_sim_time` false), the joints
  named `shoulder` and `elbow`, a measured effort with 0.05 N·m of noise (never taken as the
  torque applied), the F/T sensor's bias zero (a test sets one) in base_link, paired with the
  newest state; the `realistic` sensors and the proposed law's observer variant tuned under
  them; the arm at rest 0.2 m from the task's first knot, which the controller approaches.
  It runs until stopped, publishing from the start as a driver does. Not a condition of the
  paper's experiments (`imcic paper`, `imcic tune`, `imcic sweep` do not offer it): its runs
  are paced by the wall clock, not reproducible step for step.
`profile_values` gives the overrides; `profile_file` the full parameter file of both nodes
(config/paper.yaml, config/realistic.yaml, config/driver.yaml are generated from it:
`imcic params --profile NAME`).
"""

from __future__ import annotations

import textwrap
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import yaml

from imcic_ros.core.parameters import CONTROLLER_NODE, SIM_NODE, defaults, merge
from imcic_ros.errors import ParameterError

__all__ = [
    "EXPERIMENT_PROFILES",
    "NOT_THE_WORLD",
    "PAPER_CONTROLLER",
    "PROFILES",
    "ROS_PARAMETERS",
    "Profile",
    "experiment_profile",
    "profile",
    "profile_file",
    "profile_of",
]

#: Parameters that rclpy declares on every node, which a profile's file may set for a node
#: (`Profile.ros`) beside the node's own.
ROS_PARAMETERS = frozenset({"use_sim_time"})


@dataclass(frozen=True)
class Profile:
    """A named set of parameter overrides for the simulator and the controller."""

    name: str
    summary: str
    sim: Mapping[str, Any] = field(default_factory=dict)
    controller: Mapping[str, Any] = field(default_factory=dict)
    #: Named controller override sets tuned under this profile beside the laws' defaults, each
    #: applied on top of `controller` (e.g. the proposed law's estimator for real sensors). They
    #: are not part of the profile's parameter file: a run asks for one by its overrides.
    variants: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    #: node name → rclpy's own parameters (ROS_PARAMETERS) for it, written into the file first.
    ros: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    #: The paper's experiments run under this profile (imcic paper, tune, sweep).
    experiments: bool = True

    def __post_init__(self) -> None:
        for node, params in self.ros.items():
            if set(params) - ROS_PARAMETERS:
                raise ParameterError(
                    f"profile {self.name}: {', '.join(sorted(set(params) - ROS_PARAMETERS))} of {node} are not "
                    f"rclpy's own parameters ({', '.join(sorted(ROS_PARAMETERS))})"
                )

    def values(self, node: str) -> dict[str, Any]:
        """Every parameter of `node` under this profile (validated)."""
        overrides = self.sim if node == SIM_NODE else self.controller
        return merge(node, defaults(node), overrides)


#: The controller settings of the paper's study where they differ from the defaults (which are
#: for an arm beside its driver): the published estimate (24), (45), M̄x and PB-IC's gains tuned
#: under ideal sensors (`imcic tune`), the joint torque at 300 N·m with neither a rate limit
#: nor the guard, so that a diverging law is studied to its end.
PAPER_CONTROLLER: Mapping[str, Any] = MappingProxyType(
    {
        "pb_ic.kp": [360000.0, 360000.0],
        "pb_ic.kv": [1800.0, 1800.0],
        "tde.mbar": [2.485, 2.485],
        "tde.estimator": "paper",
        "tde.delay_steps": 0,
        "tde.velocity_model": "sampled",
        "tde.observer_cutoff": 0.0,
        "tde.imc_cutoff": 0.0,
        "effort_limit": [300.0, 300.0],
        "effort_rate_limit": 0.0,
        "safety.max_tracking_error": 0.0,
        "safety.max_saturated_time": 0.0,
        "safety.max_speed": 0.0,
    }
)
#: The `realistic` profile's sensors and actuators, which the `driver` profile shares.
_REALISTIC_SIM: Mapping[str, Any] = MappingProxyType(
    {
        "sensors.encoder_resolution": 2**20,
        "sensors.velocity": "difference",
        "noise.force": 0.1,
        "sensors.force_resolution": 0.125,
        "actuator.delay_steps": 1,
        "noise.seed": 1,
    }
)
#: The gains tuned under the `realistic` profile's sensors (see there).
_REALISTIC_GAINS: Mapping[str, Any] = MappingProxyType({"pb_ic.kp": [4900.0, 4900.0], "pb_ic.kv": [98.0, 98.0]})
#: The proposed law with the observer estimate, tuned under the `realistic` sensors (see there).
_OBSERVER_VARIANT: Mapping[str, Any] = MappingProxyType(
    {
        "tde.estimator": "observer",
        "tde.delay_steps": 1,
        "tde.velocity_model": "difference",
        "tde.mbar": [3.5, 3.5],
        "tde.observer_cutoff": 1.0,
        "tde.imc_cutoff": 400.0,
    }
)
#: The joint names of the `driver` profile, the simulator's and the controller's.
_DRIVER_JOINTS = ["shoulder", "elbow"]

PROFILES: Mapping[str, Profile] = MappingProxyType(
    {
        "paper": Profile(
            "paper",
            "the paper's conditions: ideal sensors, no delay, Coulomb friction with stiction; the published "
            "estimate and the gains tuned under them, the guard and the rate limit off",
            controller=PAPER_CONTROLLER,
        ),
        "realistic": Profile(
            "realistic",
            "a real arm's sensors: 20-bit encoders, velocity by differencing, a 1/8 N F/T sensor "
            "with 0.1 N noise, one period of actuation delay; gains tuned under it",
            sim=_REALISTIC_SIM,
            # `imcic tune --profile realistic`: PB-IC ωn = 70 rad/s, ζ = 0.7; IM-IC as in `paper`;
            # no TDE gain of the grid is stable under the period of delay with the published
            # estimate, so the proposed law keeps the `paper` profile's M̄x and diverges (README,
            # "Results"); the variant below is the one that survives.
            controller={**PAPER_CONTROLLER, **_REALISTIC_GAINS},
            # The proposed law with the observer estimate of core/laws/tde_estimators.py, matched
            # to this profile's arm (one period of actuation delay, differenced velocity), its
            # gains tuned under it (`imcic tune --profile realistic --laws imc_tde`, README).
            variants={"imc_tde_observer": _OBSERVER_VARIANT},
        ),
        "driver": Profile(
            "driver",
            "the simulator as a ros2_control arm's driver (realtime on the wall clock, joints shoulder and "
            "elbow, a measured effort, the realistic sensors) and the controller beside it (no sim time, the "
            "newest wrench, the observer variant); the arm at rest 0.2 m from the task's first knot",
            sim={
                "mode": "realtime",
                "clock": "wall",
                "duration": 0.0,
                "wait_for_subscribers": 0,
                # (0.10, 0.25): 0.2 m along x from the first knot (0.30, 0.25), 0.2 m from the wall.
                "initial_position": [0.10, 0.25],
                **_REALISTIC_SIM,
                "joints": _DRIVER_JOINTS,
                "sensors.effort": "measured",
                "noise.effort": 0.05,
                "sensors.force_bias": [0.0, 0.0],
                "sensors.wrench_frame": "base",
            },
            # The controller's defaults are for this: only what the driver decides is set.
            controller={
                "joints": _DRIVER_JOINTS,
                "wrench.pairing": "latest",
                "effort_feedback": "measured",
            },
            ros={CONTROLLER_NODE: {"use_sim_time": False}},
            experiments=False,
        ),
    }
)

#: The profiles the paper's experiments run under, in order.
EXPERIMENT_PROFILES: tuple[str, ...] = tuple(name for name, p in PROFILES.items() if p.experiments)


#: Simulator parameters that say how a run is carried out or what it studies, not in what
#: world: they do not decide a run's profile.
NOT_THE_WORLD = frozenset(
    {
        "mode",
        "duration",
        "payload_mass",
        "integrator.substeps",
        "command_timeout",
        "wait_for_subscribers",
        "command_source",
        "hold_at_end",
        "stats_file",
        "clock",
        "joints",
        "sensors.joint_order",
    }
)


def profile_of(sim: Mapping[str, Any]) -> str:
    """The name of the profile whose world (every simulator parameter but NOT_THE_WORLD) the
    simulator values `sim` are, missing ones at their defaults; "custom" if none."""
    values = merge(SIM_NODE, defaults(SIM_NODE), {k: v for k, v in sim.items() if k in defaults(SIM_NODE)})
    for name, p in PROFILES.items():
        wanted = p.values(SIM_NODE)
        if all(values[k] == wanted[k] for k in wanted if k not in NOT_THE_WORLD):
            return name
    return "custom"


def profile(name: str) -> Profile:
    """The profile called `name`; ParameterError listing the known ones otherwise."""
    try:
        return PROFILES[name]
    except KeyError:
        raise ParameterError(f"unknown profile {name!r}; known: {', '.join(PROFILES)}") from None


def experiment_profile(name: str) -> Profile:
    """The profile called `name` if the paper's experiments run under it (EXPERIMENT_PROFILES);
    ParameterError saying why otherwise."""
    p = profile(name)
    if not p.experiments:
        raise ParameterError(
            f"the {name} profile is not a condition of the paper's experiments (its runs are paced by the "
            f"wall clock, not reproducible step for step); those run under: {', '.join(EXPERIMENT_PROFILES)}"
        )
    return p


def profile_file(name: str | None = None) -> str:
    """A ROS parameter file (`node_name: ros__parameters:`) of both nodes with every parameter:
    the defaults (name None, config/scenario.yaml) or the profile's values."""
    if name is None:
        header = (
            "# Generated by `imcic params --write config/scenario.yaml` from imcic_ros/core/parameters/:\n"
            "# every parameter at its docs/scenario.md default. Edit the declarations, not this file.\n"
        )
        doc = {node: {"ros__parameters": defaults(node)} for node in (SIM_NODE, CONTROLLER_NODE)}
    else:
        p = profile(name)
        summary = "".join(f"#   {line}\n" for line in textwrap.wrap(p.summary, 90))
        header = (
            f"# Generated by `imcic params --profile {name} --write config/{name}.yaml` from\n"
            f"# imcic_ros/core/profiles.py: every parameter of the `{name}` profile:\n{summary}"
            "# Edit the profile, not this file.\n"
        )
        doc = {
            node: {"ros__parameters": {**p.ros.get(node, {}), **p.values(node)}} for node in (SIM_NODE, CONTROLLER_NODE)
        }
    return header + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=100)
