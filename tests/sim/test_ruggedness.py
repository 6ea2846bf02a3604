"""Patchy ruggedness: the field's statistics against its analytic law, the thinning against an
inhomogeneous Poisson count, and the appearance that reads it only through the objects it places.
"""

import numpy as np
import pytest
from scipy import ndimage

from uavterrain.sim.config import WorldConfig
from uavterrain.sim.world.materials import MATERIAL_INDEX
from uavterrain.sim.world.objects import Raster, object_frame
from uavterrain.sim.world.ruggedness import (
    RUGGEDNESS_SCALE_M,
    RUGGEDNESS_SIGMA_LN,
    RuggednessError,
    ruggedness_field,
    thin_objects,
)
from uavterrain.sim.world.terrain import build_site_world

CONFIG = WorldConfig(size_m=24.0, resolution_m=0.04)


def test_log_field_has_its_stated_spread_and_gaussian_correlation() -> None:
    """log w is Gaussian with std σ and correlation exp(−r²/scale²) at lag r (module docstring)."""
    res = 0.1
    correlations = {1.5: [], 3.0: [], 6.0: []}
    for seed in range(3):
        w = ruggedness_field((1200, 1200), res, np.random.default_rng(seed))
        assert w.mean(dtype=np.float64) == pytest.approx(1.0, abs=1e-5)
        log = np.log(w.astype(np.float64))
        assert log.std() == pytest.approx(RUGGEDNESS_SIGMA_LN, rel=0.03)
        g = (log - log.mean()) / log.std()
        for lag_m, values in correlations.items():
            k = int(round(lag_m / res))
            values.append(float((g[:, :-k] * g[:, k:]).mean()))
    for lag_m, values in correlations.items():
        expected = np.exp(-lag_m**2 / RUGGEDNESS_SCALE_M**2)
        assert np.mean(values) == pytest.approx(expected, abs=0.03), lag_m


def test_zero_spread_is_the_homogeneous_world_and_bad_arguments_are_refused() -> None:
    assert np.all(ruggedness_field((5, 7), 0.1, np.random.default_rng(0), sigma_ln=0.0) == 1.0)
    with pytest.raises(RuggednessError, match="sigma_ln"):
        ruggedness_field((5, 7), 0.1, np.random.default_rng(0), sigma_ln=-0.1)


def test_thinning_gives_an_intensity_proportional_to_the_field() -> None:
    """Uniform points thinned by w = 2 (west) / 0.5 (east): counts 4 : 1, the west keeps all."""
    raster = Raster((101, 101), 0.1, (0.0, 0.0))
    w = np.where(np.arange(101)[None, :] < 50, 2.0, 0.5).astype(np.float32).repeat(101, 0)
    rng = np.random.default_rng(3)
    n = 40_000
    x, y = rng.uniform(0.0, 4.9, n), rng.uniform(0.0, 10.0, n)
    x[n // 2:] += 5.1   # half the points east of the step, clear of its cell
    points = object_frame("rock", x, y, 0.2, 0.2, 0.1, 0.0)
    kept = thin_objects(points, raster, w, rng)
    west = int((kept.x < 5.0).sum())
    east = int((kept.x > 5.0).sum())
    assert west == n // 2
    # binomial(20000, 0.25): mean 5000, std 61
    assert abs(east - 5000) < 4 * 61
    with pytest.raises(RuggednessError, match="shape"):
        thin_objects(points, raster, w[:-1], rng)


def test_rocks_crowd_where_the_field_is_high() -> None:
    """Rock centres per m² of ground with w > 2 against w < 0.5: the thinning's ratio, ≥ 4."""
    world_rng = np.random.default_rng(11)
    shape = (601, 601)
    w = ruggedness_field(shape, CONFIG.resolution_m, np.random.default_rng(5))
    world = build_site_world("gravel", CONFIG, world_rng, ruggedness=w)
    rocks = world.objects[world.objects.kind == "rock"]
    i, j = world.xy_to_ij(rocks.x.to_numpy(), rocks.y.to_numpy())
    at = w[np.clip(np.round(i).astype(int), 0, 600), np.clip(np.round(j).astype(int), 0, 600)]
    cell_m2 = CONFIG.resolution_m**2
    dense = (at > 2.0).sum() / ((w > 2.0).sum() * cell_m2)
    sparse = (at < 0.5).sum() / ((w < 0.5).sum() * cell_m2)
    # expected ratio: mean w above 2 over mean w below 0.5, at least 2 / 0.5
    assert dense > 4.0 * sparse


@pytest.mark.parametrize("site", ["gravel", "trails", "mossy"])
def test_the_appearance_reads_the_field_only_through_the_objects_it_places(site: str) -> None:
    """Homogeneous ground against a strongly patchy one, same generator: every cell whose
    material both worlds share has the same albedo bit for bit, and a cell whose material differs
    is a rock or wood footprint in one of them. Vegetation and its colour are the same."""
    shape = (601, 601)
    flat = np.ones(shape, np.float32)
    patchy = ruggedness_field(shape, CONFIG.resolution_m, np.random.default_rng(1), sigma_ln=1.2)
    a = build_site_world(site, CONFIG, np.random.default_rng(4), ruggedness=flat)
    b = build_site_world(site, CONFIG, np.random.default_rng(4), ruggedness=patchy)
    same = a.material == b.material
    assert np.array_equal(a.albedo[same], b.albedo[same])
    footprints = {MATERIAL_INDEX["rock"], MATERIAL_INDEX["wood"]}
    differ = ~same
    assert np.isin(a.material[differ], list(footprints)).__or__(
        np.isin(b.material[differ], list(footprints))).all()
    assert np.array_equal(a.canopy_height_m, b.canopy_height_m)
    assert np.array_equal(a.canopy_albedo, b.canopy_albedo)
    # and the field does change the ground: the relief and the objects
    assert not np.array_equal(a.height_m, b.height_m)
    assert not a.objects.equals(b.objects)


def test_a_bad_override_names_the_site() -> None:
    with pytest.raises(ValueError, match="gravel: ruggedness"):
        build_site_world("gravel", CONFIG, np.random.default_rng(0),
                         ruggedness=np.ones((3, 3), np.float32))


def test_roughness_power_follows_the_field() -> None:
    """The ISO field's local variance is ∝ w: halves of the site with w = 3 and w = 1/3 keep a
    power ratio near 9 over wavelengths a wheel feels. On the vegetation site every region has
    one ISO class and the only objects are rocks, whose surroundings are left out."""
    shape = (601, 601)
    w = np.where(np.arange(601)[None, :] < 300, 3.0, 1.0 / 3.0).astype(np.float32).repeat(601, 0)
    world = build_site_world("vegetation", CONFIG, np.random.default_rng(2), ruggedness=w)
    # band-pass 0.2–2 m: removes the topography, keeps the roughness
    h = world.height_m.astype(np.float64)
    band = ndimage.gaussian_filter(h, 0.05 / 0.04) - ndimage.gaussian_filter(h, 0.5 / 0.04)
    objects = world.objects
    clear = np.ones(shape, bool)
    for r in objects.itertuples(index=False):
        i, j = world.xy_to_ij(np.array([r.x]), np.array([r.y]))
        i0, j0 = int(round(float(i[0]))), int(round(float(j[0])))
        clear[max(i0 - 15, 0):i0 + 16, max(j0 - 15, 0):j0 + 16] = False
    # a reflected edge of the tilted plane is a kink the band pass sees: 1 m from every edge
    west = band[40:-40, 40:260][clear[40:-40, 40:260]].var()
    east = band[40:-40, 340:560][clear[40:-40, 340:560]].var()
    assert 7.0 < west / east < 11.5
    assert set(objects.kind) == {"rock"}
