"""Rocks under grass against Beer–Lambert worked by hand on a uniform canopy."""

import numpy as np
import pytest

from uavterrain.sim.world.objects import object_frame
from uavterrain.sim.world.world import flat_world
from uavterrain.simcheck.visibility import VisibilityError, rock_top_visibility

CANOPY_M, LAD, ROCK_M = 0.8, 2.5, 0.1


def _meadow():
    world = flat_world(10.0, 0.05, site="meadow")
    world.canopy_height_m[:] = CANOPY_M
    world.leaf_area_density[:] = LAD
    i, j = (np.asarray(world.shape) - 1) // 2
    world.height_m[i, j] = ROCK_M   # the rock's top, one cell; the canopy's top stays flat
    world.canopy_height_m[i, j] = CANOPY_M - ROCK_M
    x0, y0 = world.origin_xy_m
    world.objects = object_frame("rock", x0 + j * 0.05, y0 + i * 0.05, 0.3, 0.3, ROCK_M, 0.0,
                                 under="canopy")
    return world


def test_drone_and_ground_gap_probabilities_match_the_hand_computation():
    """Nadir: the path inside the canopy is H − h = 0.7 m, τ = 2.5·0.7, P = exp(−0.5·τ) = 0.417.
    Ground camera 1.2 m high at d = 3 m: it enters the canopy at z = 0.8 and travels
    0.7·√(1 + (3/1.1)²) = 2.03 m inside it, P = exp(−0.5·2.5·2.03) = 0.079 (Ω = 1); with Ω = 0.8
    the exponent shrinks by 0.8."""
    world = _meadow()
    out = rock_top_visibility(world, 1.2, [3.0], 10.0)
    assert out["rocks"] == 1
    assert out["drone"] == pytest.approx(np.exp(-0.5 * LAD * (CANOPY_M - ROCK_M)), rel=0.02)
    path = (CANOPY_M - ROCK_M) * np.sqrt(1 + (3.0 / (1.2 - ROCK_M)) ** 2)
    assert out["ground"][3.0] == pytest.approx(np.exp(-0.5 * LAD * path), rel=0.05)
    clumped = rock_top_visibility(world, 1.2, [3.0], 10.0, clumping=0.8)
    assert clumped["ground"][3.0] == pytest.approx(np.exp(-0.5 * 0.8 * LAD * path), rel=0.05)
    assert clumped["ground"][3.0] > out["ground"][3.0]


def test_farther_is_darker_and_no_rock_under_canopy_gives_nan():
    world = _meadow()
    out = rock_top_visibility(world, 1.2, [1.0, 2.0, 4.0], 10.0)
    values = [out["ground"][d] for d in (1.0, 2.0, 4.0)]
    assert values[0] > values[1] > values[2]
    world.objects["under"] = "none"
    empty = rock_top_visibility(world, 1.2, [2.0], 10.0)
    assert empty["rocks"] == 0 and np.isnan(empty["drone"])


def test_bad_geometry_is_refused():
    with pytest.raises(VisibilityError, match="clumping"):
        rock_top_visibility(_meadow(), 1.2, [2.0], 10.0, clumping=1.5)
    with pytest.raises(VisibilityError, match="distances"):
        rock_top_visibility(_meadow(), 1.2, [0.0], 10.0)
