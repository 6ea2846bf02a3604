"""The sky-view factor of the ground (ambient occlusion) against geometry solved by hand."""

import numpy as np
import pytest

from uavterrain.sim.render.renderer import Lighting, ground_irradiance, sky_view_factor
from uavterrain.sim.world.world import flat_world

RES = 0.01


def pit(radius_m: float, depth_m: float, size: int = 201) -> np.ndarray:
    """A flat raster with a round pit of ``radius_m`` and ``depth_m`` at its centre cell."""
    axis = (np.arange(size) - size // 2) * RES
    r = np.hypot(axis[None, :], axis[:, None])
    return np.where(r < radius_m - 1e-9, -depth_m, 0.0).astype(np.float32)


@pytest.mark.parametrize(("radius_m", "depth_m"), [(0.18, 0.09), (0.12, 0.12), (0.27, 0.05)])
def test_the_centre_of_a_round_pit_sees_the_rim_all_around(radius_m: float,
                                                            depth_m: float) -> None:
    """Horizon at atan(D / a) in every azimuth: a horizontal Lambertian cell keeps a² / (a² + D²)
    of a uniform sky. The radii lie on the factor's march steps along the axes (18, 12, 27 cells);
    along the diagonals the first cell past the rim is a little further, hence the tolerance."""
    factor = sky_view_factor(pit(radius_m, depth_m), RES, reach_m=0.5)
    centre = factor[100, 100]
    assert centre == pytest.approx(radius_m**2 / (radius_m**2 + depth_m**2), abs=0.02)


def test_open_ground_a_crest_and_a_plain_grade_see_the_whole_sky() -> None:
    flat = np.zeros((101, 101), np.float32)
    assert np.all(sky_view_factor(flat, RES) == 1.0)
    # a 4 % grade is the surface itself, not an occluder (interior, away from reflected edges)
    grade = (0.04 * RES * np.arange(301))[None, :].repeat(301, 0).astype(np.float32)
    assert sky_view_factor(grade, RES)[100:200, 100:200] == pytest.approx(1.0, abs=1e-3)
    # the top of a bump has nothing above it
    axis = (np.arange(101) - 50) * RES
    bump = (0.1 * np.exp(-(axis[None, :] ** 2 + axis[:, None] ** 2) / 0.02)).astype(np.float32)
    assert sky_view_factor(bump, RES)[50, 50] == pytest.approx(1.0, abs=1e-6)


def test_the_pit_floor_is_darker_under_the_sky_only() -> None:
    """Ground irradiance of a pit's centre against open ground, sun switched off: the ratio is the
    sky-view factor (both cells horizontal, no canopy)."""
    world = flat_world(size_m=2.0, resolution_m=RES)
    height = pit(0.18, 0.09, size=world.shape[0])
    world.height_m[...] = height
    dark_sun = Lighting(sun_irradiance=0.0)
    light = ground_irradiance(world, dark_sun)
    c = world.shape[0] // 2
    assert light[c, c] / light[c, 5] == pytest.approx(sky_view_factor(height, RES)[c, c],
                                                      rel=1e-5)
    assert light[c, c] / light[c, 5] < 0.85
