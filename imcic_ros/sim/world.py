"""The simulated world as the controller meets it: the plant behind its sensor and actuator
chains. The simulator node and the in-process runner both drive one of these, so a lockstep
ROS run and an in-process run see the same numbers.

Per period k: `measurement()` is what the sensors publish at t_k (computed once per period,
however often it is asked for: a simulator that re-offers state 0 while it waits for a
controller must not draw new noise), `truth()` the true state, and `step(command)` applies
the command through the actuator delay and integrates [t_k, t_k + L].
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from imcic_ros.core.arm import Pair
from imcic_ros.core.parameters import SIM_NODE, defaults, merge
from imcic_ros.sim.plant import Measurement, Plant, plant_params
from imcic_ros.sim.sensors import ActuatorDelay, SensorChain, SensorParams

__all__ = ["World", "world_from_parameters"]


class World:
    """A plant, its sensors and its actuators."""

    def __init__(self, plant: Plant, sensors: SensorChain, actuator: ActuatorDelay) -> None:
        self.plant = plant
        self.sensors = sensors
        self.actuator = actuator
        self._q0 = plant.q.copy()
        self._measured: Measurement | None = None
        self._truth: Measurement | None = None
        self._sensed_step = -1  # the plant's step that _measured and _truth are of

    @property
    def t(self) -> float:
        """Sim time of the current period, s."""
        return self.plant.t

    @property
    def period(self) -> float:
        return self.plant.params.period

    def truth(self) -> Measurement:
        """The true state at t_k."""
        return self.observe()[1]

    def measurement(self) -> Measurement:
        """What the sensors publish at t_k."""
        return self.observe()[0]

    def observe(self) -> tuple[Measurement, Measurement]:
        """(what the sensors publish, the true state) at t_k, sensed once per period."""
        if self._sensed_step != self.plant.steps:
            self._truth = self.plant.truth()
            self._measured = self.sensors.sense(self._truth)
            self._sensed_step = self.plant.steps
        assert self._measured is not None and self._truth is not None
        return self._measured, self._truth

    def step(self, command: Pair) -> None:
        """Apply `command` (N·m) through the actuator chain for one period."""
        self.observe()  # the sensors sample every period, read or not
        self.plant.step(self.actuator.apply(command))

    def set_runtime(self, values: Mapping[str, Any]) -> None:
        """The simulator's parameters that may change while it runs (`runtime_names`), from the
        next period on: the payload and the F/T sensor's bias."""
        self.plant.set_payload(float(values["payload_mass"]))
        bias = values["sensors.force_bias"]
        if tuple(bias) != self.sensors.params.force_bias:
            self.sensors.set_force_bias((float(bias[0]), float(bias[1])))

    def reset(self) -> None:
        """Back to the initial state at t = 0, sensors and actuators emptied."""
        self.plant.reset(self._q0)
        self.sensors.reset()
        self.actuator.reset()
        self._measured = self._truth = None
        self._sensed_step = -1


def world_from_parameters(values: Mapping[str, Any]) -> World:
    """The world described by the simulator's parameters (defaults for those not given), the
    arm at rest at the inverse kinematics (q2 > 0) of `initial_position`."""
    v = merge(SIM_NODE, defaults(SIM_NODE), values)
    params = plant_params(v)
    plant = Plant(params, params.arm.inverse_kinematics(np.asarray(v["initial_position"])))
    sensors = SensorChain(SensorParams.from_parameters(v), params.period)
    return World(plant, sensors, ActuatorDelay(int(v["actuator.delay_steps"])))
