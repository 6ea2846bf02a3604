"""The compiled stone stamp against closed forms, the pebble process against its Poisson law, and
the honesty-control world (no relief of any kind, the same paint)."""

import numpy as np
import pytest

from uavterrain.sim.config import WorldConfig
from uavterrain.sim.world.materials import MATERIAL_INDEX, material_table
from uavterrain.sim.world.objects import Raster, object_frame, stamp_rocks
from uavterrain.sim.world.roughness import N0_CYCLE_PER_M, transect_psd
from uavterrain.sim.world.stamping import (
    PEBBLE_HEIGHT_RANGE_M,
    StampError,
    draw_pebbles,
    stamp_stones,
)
from uavterrain.sim.world.terrain import build_site_world

FINE = Raster((401, 401), 0.0025, (-0.5, -0.5))


def _one(length, width, height, yaw=0.0, exponent=0.6, raster=FINE, cover=None):
    relief = np.zeros(raster.shape, np.float32)
    stamp_stones(relief, raster, np.array([0.0]), np.array([0.0]), np.array([length]),
                 np.array([width]), np.array([height]), np.array([yaw]), exponent=exponent,
                 cover=cover)
    return relief


@pytest.mark.parametrize("exponent", [0.5, 0.6, 1.0])
def test_stone_volume_top_and_footprint_follow_the_closed_form(exponent):
    """z = h(1 − ρ²)^p over an ellipse of half-axes a, b: volume π·a·b·h/(1 + p), top h, and the
    footprint ρ² < 0.9 covers 0.9·π·a·b."""
    a, b, h = 0.30, 0.18, 0.07
    cover = np.zeros(FINE.shape, bool)
    relief = _one(2 * a, 2 * b, h, yaw=0.4, exponent=exponent, cover=cover)
    cell = FINE.resolution_m ** 2
    assert relief.sum(dtype=np.float64) * cell == pytest.approx(np.pi * a * b * h / (1 + exponent),
                                                                rel=0.01)
    assert relief.max() == pytest.approx(h, rel=1e-6)
    assert cover.sum() * cell == pytest.approx(0.9 * np.pi * a * b, rel=0.01)


def test_yaw_turns_the_long_axis_and_profile_matches_at_half_radius():
    a, b, h = 0.30, 0.10, 0.05
    north = _one(2 * a, 2 * b, h, yaw=np.pi / 2)
    centre = 200  # cell (200, 200) is the origin
    along_y = north[:, centre] > 0
    along_x = north[centre, :] > 0
    assert along_y.sum() * FINE.resolution_m == pytest.approx(2 * a, abs=2 * FINE.resolution_m)
    assert along_x.sum() * FINE.resolution_m == pytest.approx(2 * b, abs=2 * FINE.resolution_m)
    # half way out along the long axis (0.15 m = 60 cells north): h·(1 − 0.25)^0.6
    assert north[centre + 60, centre] == pytest.approx(h * 0.75 ** 0.6, rel=1e-5)


def test_overlapping_stones_keep_the_higher_and_rocks_frame_goes_through_the_kernel():
    first, second = _one(0.4, 0.3, 0.05), np.zeros(FINE.shape, np.float32)
    stamp_stones(second, FINE, np.array([0.1]), np.array([0.0]), np.array([0.4]),
                 np.array([0.3]), np.array([0.08]), np.array([0.0]))
    both = np.zeros(FINE.shape, np.float32)
    rocks = object_frame("rock", [0.0, 0.1], [0.0, 0.0], [0.4, 0.4], [0.3, 0.3], [0.05, 0.08],
                         [0.0, 0.0])
    stamp_rocks(both, FINE, rocks)
    assert np.array_equal(both, np.maximum(first, second))


def test_bad_stone_arrays_are_refused():
    relief = np.zeros(FINE.shape, np.float32)
    with pytest.raises(StampError, match="differ in length"):
        stamp_stones(relief, FINE, np.zeros(2), np.zeros(1), np.ones(1), np.ones(1), np.ones(1),
                     np.zeros(1))
    with pytest.raises(StampError, match="> 0"):
        stamp_stones(relief, FINE, *(np.zeros(1) for _ in range(6)))
    with pytest.raises(StampError, match="float32"):
        stamp_stones(relief.astype(np.float64), FINE, *(np.ones(1) for _ in range(6)))


def test_pebble_counts_follow_density_times_ruggedness():
    """Per-cell Poisson of mean density·w·res²: on crushed rock with w = 2 on the east half and
    0.5 on the west the counts are 4:1, each inside 4 σ of its Poisson mean; moss gets none."""
    raster = Raster((500, 500), 0.02, (0.0, 0.0))
    material = np.full(raster.shape, MATERIAL_INDEX["crushed_rock"], np.uint8)
    material[:100] = MATERIAL_INDEX["moss"]
    w = np.full(raster.shape, 0.5, np.float32)
    w[:, 250:] = 2.0
    p = draw_pebbles(raster, material, w, np.random.default_rng(3))
    density = float(material_table("pebbles_per_m2")[MATERIAL_INDEX["crushed_rock"]])
    area_half = 400 * 250 * raster.resolution_m ** 2
    x, y = p["x"], p["y"]
    assert not np.any(y < 100 * raster.resolution_m - 0.5 * raster.resolution_m)
    for factor, side in ((0.5, x < 250 * raster.resolution_m - 0.01),
                         (2.0, x >= 250 * raster.resolution_m - 0.01)):
        mean = density * factor * area_half
        assert abs(side.sum() - mean) < 4 * np.sqrt(mean)
    lo, hi = PEBBLE_HEIGHT_RANGE_M
    assert p["height_m"].min() >= lo and p["height_m"].max() <= hi
    median = float(material_table("pebble_height_m")[MATERIAL_INDEX["crushed_rock"]])
    assert np.median(p["height_m"]) == pytest.approx(median, rel=0.05)
    assert np.all(p["length_m"] >= p["width_m"])


CONFIG = WorldConfig(size_m=16.0, resolution_m=0.02)


def _gd_n0(height_m, res):
    n, psd = transect_psd(height_m[::8], res, axis=1, nperseg=400)
    band = (n >= 0.5) & (n <= 2.0)
    return float(np.mean(psd[band] * (n[band] / N0_CYCLE_PER_M) ** 2))


@pytest.mark.parametrize("site", ["gravel", "vegetation", "trails", "mossy"])
def test_the_control_world_keeps_the_paint_and_drops_every_relief(site):
    full = build_site_world(site, CONFIG, np.random.default_rng(11))
    control = build_site_world(site, CONFIG, np.random.default_rng(11), relief=False)
    footprint = np.isin(full.material, [MATERIAL_INDEX["rock"], MATERIAL_INDEX["wood"]])
    assert np.array_equal(control.material[~footprint], full.material[~footprint])
    assert np.array_equal(control.albedo[~footprint], full.albedo[~footprint])
    assert np.array_equal(control.canopy_height_m, full.canopy_height_m)
    assert not np.isin(control.material, [MATERIAL_INDEX["rock"], MATERIAL_INDEX["wood"]]).any()
    assert not control.hidden_relief_m.any()
    assert set(control.objects["kind"]) <= {"trail"}
    # the topography has no power in the band a wheel follows; the full ground has all of it
    assert _gd_n0(control.height_m, CONFIG.resolution_m) < 0.01 * _gd_n0(full.height_m,
                                                                        CONFIG.resolution_m)
