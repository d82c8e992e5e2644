"""The simulated arm, ROS-free: the plant (the true two-link arm with its payload, friction and
stiction, the wall, the integration), the sensor and actuator chain, the world as the controller
meets it, and the in-process runner that closes the loop with core's controller. sim_node puts
it behind ROS 2 topics."""

from __future__ import annotations
