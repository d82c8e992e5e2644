"""imcic_ros: IMC + time-delay-estimation impedance control, and the laws it is compared with.

The maths (arm model, trajectory, laws, σ analysis) imports numpy and the standard library
only; the ROS nodes are thin adapters around it. See README.md for the map of the tree.
"""

from __future__ import annotations

__version__ = "0.1.0"
