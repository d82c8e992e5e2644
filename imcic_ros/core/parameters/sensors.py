"""The parameters of the simulator's sensor and actuator chain (sim_node's sensor model): the
encoders, the velocity estimate, the noise of each measurement, the force sensor's resolution and
the delays of the measurements and of the commands. Part of the simulator node's table
(`simulator.SIM_PARAMS`), between its `command_timeout` and its `wait_for_subscribers`."""

from __future__ import annotations

from imcic_ros.core.paramspec import ParamSpec, double

__all__ = ["SENSOR_PARAMS"]

#: The simulator's sensor and actuator parameters, in the order of its table.
SENSOR_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec(
        name="sensors.encoder_resolution",
        kind="integer",
        default=0,
        unit="counts/rev",
        minimum=0,
        maximum=2**40,
        read_only=True,
        description="joint encoders: counts per revolution, angles reported as floor(q/step)*step; 0 = ideal",
    ),
    ParamSpec(
        name="sensors.velocity",
        kind="string",
        default="ideal",
        unit="-",
        choices=("ideal", "difference", "filtered"),
        read_only=True,
        description=(
            "joint velocity: ideal (true, plus noise.velocity), difference (of the reported angles over L), "
            "filtered (that difference through a first-order low-pass at sensors.velocity_cutoff)"
        ),
    ),
    double(
        name="sensors.velocity_cutoff",
        default=100.0,
        unit="Hz",
        minimum=0.0,
        maximum=1e5,
        minimum_exclusive=True,
        read_only=True,
        description="cut-off of the velocity low-pass (sensors.velocity = filtered)",
    ),
    double(
        name="noise.position",
        default=0.0,
        unit="rad",
        minimum=0.0,
        maximum=1.0,
        read_only=True,
        description="std of the joint-angle noise (before the encoder)",
    ),
    double(
        name="noise.velocity",
        default=0.0,
        unit="rad/s",
        minimum=0.0,
        maximum=100.0,
        read_only=True,
        description="std of the joint-velocity noise (sensors.velocity = ideal only)",
    ),
    double(
        name="noise.force",
        default=0.0,
        unit="N",
        minimum=0.0,
        maximum=1e4,
        read_only=True,
        description="std of the force-sensor noise, each axis",
    ),
    double(
        name="sensors.force_resolution",
        default=0.0,
        unit="N",
        minimum=0.0,
        maximum=1e3,
        read_only=True,
        description="force-sensor resolution: F_e reported rounded to this step; 0 = ideal",
    ),
    ParamSpec(
        name="sensors.delay_steps",
        kind="integer",
        default=0,
        unit="periods",
        minimum=0,
        maximum=1000,
        read_only=True,
        description="measurements are published this many periods after they were taken (stamped when published)",
    ),
    ParamSpec(
        name="actuator.delay_steps",
        kind="integer",
        default=0,
        unit="periods",
        minimum=0,
        maximum=1000,
        read_only=True,
        description="commands are applied this many periods after the state they answer",
    ),
    ParamSpec(
        name="noise.seed",
        kind="integer",
        default=0,
        unit="-",
        minimum=0,
        maximum=2**31 - 1,
        read_only=True,
        description="seed of the noise generator",
    ),
)
