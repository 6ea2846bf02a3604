"""The ray cast that locates patch centres in the true terrain."""

from __future__ import annotations

import numpy as np

from uavterrain.sim.world.world import flat_world
from uavterrain.simcheck.patch_geometry import cast_to_ground


def test_rays_meet_flat_ground_where_the_line_does() -> None:
    world = flat_world(20.0, 0.05)
    origins = np.array([[0.0, 0.0, 0.8], [1.0, -2.0, 10.0], [0.0, 0.0, 0.8]])
    directions = np.array([[4.0, 0.0, -0.8], [0.3, 0.2, -1.0], [1.0, 0.0, 0.1]])
    hit = cast_to_ground(origins, directions, world)
    assert np.allclose(hit[0], [4.0, 0.0], atol=1e-3)
    assert np.allclose(hit[1], [1.0 + 3.0, -2.0 + 2.0], atol=1e-3)
    assert np.all(np.isnan(hit[2]))  # a ray going up never meets the ground


def test_rays_stop_on_a_step_before_the_plane_behind_it() -> None:
    world = flat_world(20.0, 0.02)
    x = world.origin_xy_m[0] + np.arange(world.shape[1]) * world.resolution_m
    world.height_m[:, x >= 3.0] = 0.3  # a 30 cm step 3 m ahead
    hit = cast_to_ground(np.array([[0.0, 0.0, 0.8]]), np.array([[6.0, 0.0, -0.8]]), world)
    # the ray would reach z = 0 at 6 m, but crosses z = 0.3 at 3.75 m, on top of the step
    assert abs(hit[0, 0] - 3.75) < 0.03
