"""The plant of a URDF arm (imcic_ros/core/robot): the wall plane against the planar wall."""

from __future__ import annotations

import math

import numpy as np
import pytest

from imcic_ros.core.robot import WallPlane
from imcic_ros.errors import ParameterError
from sim_node.wall import Wall


# ---- the wall plane -----------------------------------------------------------------------
@pytest.mark.parametrize("damping", [0.0, 300.0])
def test_the_plane_with_the_planar_normal_is_the_planar_wall_on_every_tip_state(damping: float) -> None:
    wall = Wall(0.45, 1.5e5, damping)
    plane = WallPlane(point=(0.0, 0.45, 0.0), normal=(0.0, -1.0, 0.0), stiffness=1.5e5, damping=damping)
    rng = np.random.default_rng(0)
    for _ in range(2000):
        x, y = rng.uniform(-0.5, 0.5), rng.uniform(0.44, 0.46)
        dx, dy = rng.uniform(-1.0, 1.0, 2)
        f = plane.force(np.array([x, y, 0.0]), np.array([dx, dy, 0.0]))
        assert (f[0], f[1], f[2]) == (0.0, wall.normal_force(y, dy), 0.0)
        assert plane.potential_energy(np.array([x, y, 0.0])) == wall.potential_energy(y)


def test_the_plane_pushes_along_its_normal_only_in_contact_and_its_friction_opposes_sliding() -> None:
    n = np.array([1.0, 2.0, 2.0]) / 3.0
    plane = WallPlane(point=(0.1, 0.2, 0.3), normal=(1.0, 2.0, 2.0), stiffness=1e4, friction=0.5,
                      friction_velocity=1e-3)
    np.testing.assert_allclose(plane.normal, n, rtol=0, atol=1e-15)
    a = np.array(plane.point)
    tangent = np.array([2.0, -1.0, 0.0]) / math.sqrt(5.0)
    assert not plane.force(a + 1e-3 * n, -n).any()  # outside, moving in: no force yet
    f = plane.force(a - 1e-3 * n, np.zeros(3))
    np.testing.assert_allclose(f, -10.0 * n, rtol=1e-12)  # the tool pushes into the wall
    f = plane.force(a - 1e-3 * n, 0.2 * tangent)
    np.testing.assert_allclose(f @ n, -10.0, rtol=1e-12)
    np.testing.assert_allclose(f - (f @ n) * n, 0.5 * 10.0 * math.tanh(0.2 / 1e-3) * tangent, rtol=1e-12)


def test_a_plane_without_a_normal_or_with_bad_values_is_refused() -> None:
    with pytest.raises(ParameterError, match="no direction"):
        WallPlane(normal=(0.0, 0.0, 0.0))
    for bad in ({"point": (0.0, 1.0)}, {"stiffness": -1.0}, {"friction": math.nan}, {"friction_velocity": 0.0}):
        with pytest.raises(ParameterError):
            WallPlane(**bad)  # type: ignore[arg-type]
