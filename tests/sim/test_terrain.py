"""World synthesis: the forest sites and the campus, checked against their physical targets.

Sites are built at 24 m / 4 cm (600² cells, ~0.3 s each) except one real-size build; the
checks use independent measurements (Welch PSD along transects, plane fits, ring medians around
objects, segment intersections) rather than the generator's own parameters.
"""

import numpy as np
import pandas as pd
import pytest
from scipy import ndimage

from uavterrain.sim.config import FOREST_SITES, WorldConfig
from uavterrain.sim.world.campus import road_centreline_y
from uavterrain.sim.world.materials import MATERIAL_INDEX, MATERIALS, material_named
from uavterrain.sim.world.objects import Raster
from uavterrain.sim.world.roughness import N0_CYCLE_PER_M, iso8608_psd, transect_psd
from uavterrain.sim.world.surface import roughness_layer, topography_m
from uavterrain.sim.world.terrain import (
    SITE_RECIPES,
    TerrainError,
    build_campus_world,
    build_site_world,
    site_summary,
)
from uavterrain.sim.world.vegetation import SHRUB, TALL_GRASS, block_clumping_index
from uavterrain.sim.world.world import LAYERS, World

TEST_CONFIG = WorldConfig(size_m=24.0, resolution_m=0.04)
CAMPUS_SIZE = (45.0, 30.0)


@pytest.fixture(scope="module")
def sites() -> dict[str, World]:
    return {s: build_site_world(s, TEST_CONFIG, np.random.default_rng(7)) for s in FOREST_SITES}


@pytest.fixture(scope="module")
def campus() -> World:
    return build_campus_world(CAMPUS_SIZE, 0.05, np.random.default_rng(3))


def psd_level(z: np.ndarray, res: float, lo: float = 0.5, hi: float = 1.0) -> float:
    """ISO-equivalent Gd(n0) (m^3) of a height raster along rows and columns, 8 m Welch segments."""
    levels = []
    for axis in (0, 1):
        n, psd = transect_psd(z, res, axis=axis, nperseg=int(round(8.0 / res)))
        band = (n >= lo) & (n <= hi)
        levels.append(np.mean(psd[band] * (n[band] / N0_CYCLE_PER_M) ** 2))
    return float(np.mean(levels))


def ring_median(world: World, layer: np.ndarray, x: float, y: float, r0: float, r1: float) -> float:
    i, j = world.xy_to_ij(x, y)
    res = world.resolution_m
    k = int(np.ceil(r1 / res)) + 1
    ii, jj = np.mgrid[int(i) - k:int(i) + k + 1, int(j) - k:int(j) + k + 1]
    d = np.hypot(ii - i, jj - j) * res
    ok = ((d >= r0) & (d <= r1) & (ii >= 0) & (jj >= 0)
          & (ii < layer.shape[0]) & (jj < layer.shape[1]))
    return float(np.median(layer[ii[ok], jj[ok]]))


def interior(mask: np.ndarray, res: float, margin_m: float) -> np.ndarray:
    """Cells of ``mask`` more than ``margin_m`` (Euclidean) from its border."""
    return ndimage.distance_transform_edt(mask) * res > margin_m


# -- structure --------------------------------------------------------------------------------

@pytest.mark.parametrize("site", FOREST_SITES)
def test_site_layers_are_valid_float32_and_centred(sites, site):
    w = sites[site]
    n = int(round(TEST_CONFIG.size_m / TEST_CONFIG.resolution_m)) + 1
    assert w.shape == (n, n)
    assert w.origin_xy_m == pytest.approx((-12.0, -12.0))
    assert w.extent_m == pytest.approx((-12.0, 12.0, -12.0, 12.0))
    for name, (dtype, _) in LAYERS.items():
        layer = getattr(w, name)
        assert layer.dtype == np.dtype(dtype), name
        assert np.all(np.isfinite(layer)), name
    assert w.material.max() < len(MATERIALS)
    assert 0.0 <= w.albedo.min() and w.albedo.max() <= 1.0
    assert 0.0 <= w.canopy_albedo.min() and w.canopy_albedo.max() <= 1.0
    assert w.canopy_height_m.min() >= 0 and w.leaf_area_density.min() >= 0
    columns = {"kind", "x", "y", "length_m", "width_m", "height_m", "yaw_rad"}
    assert columns <= set(w.objects.columns)
    World(**{f: getattr(w, f) for f in World.__dataclass_fields__})  # re-validates


def test_world_round_trips_through_save_and_load(tmp_path, sites):
    w = sites["trails"]
    w.save(tmp_path / "trails")
    back = World.load(tmp_path / "trails")
    assert np.array_equal(back.height_m, w.height_m) and back.seed == w.seed
    pd.testing.assert_frame_equal(back.objects, w.objects)


def test_unknown_site_raises_terrain_error():
    with pytest.raises(TerrainError, match="unknown forest site"):
        build_site_world("beach", TEST_CONFIG, np.random.default_rng(0))


@pytest.mark.parametrize("site", ["trails", "vegetation", "campus"])
def test_same_seed_same_world_different_seed_different_world(site):
    def build(seed):
        rng = np.random.default_rng(seed)
        if site == "campus":
            return build_campus_world((20.0, 12.0), 0.05, rng)
        return build_site_world(site, WorldConfig(8.0, 0.05), rng)

    a, b, c = build(1), build(1), build(2)
    for name in LAYERS:
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    pd.testing.assert_frame_equal(a.objects, b.objects)
    assert a.seed == b.seed and a.seed != c.seed
    assert not np.allclose(a.height_m, c.height_m)
    assert not np.allclose(a.albedo, c.albedo)


# -- materials, Crr and what stays hidden ------------------------------------------------------

@pytest.mark.parametrize("site", FOREST_SITES)
def test_sites_mix_their_recipe_materials(sites, site):
    w = sites[site]
    fractions = np.bincount(w.material.ravel(), minlength=len(MATERIALS)) / w.material.size
    big = [MATERIALS[i].name for i in np.flatnonzero(fractions > 0.05)]
    assert len(big) >= 2, big
    recipe = SITE_RECIPES[site]
    # on the trails site the fractions are of the area off the trail network
    share = 1.0 - fractions[MATERIAL_INDEX["packed_trail"]] if recipe.trail_coverage else 1.0
    for region in recipe.regions:
        if region.fraction > 0:   # objects (rocks, roots) take a few % of the cells
            expected = region.fraction * share
            assert fractions[MATERIAL_INDEX[region.material]] == pytest.approx(expected, abs=0.06)


@pytest.mark.parametrize("site", FOREST_SITES)
def test_crr_stays_in_material_range_up_to_hidden_30_percent(sites, site):
    w = sites[site]
    for index in np.unique(w.material):
        lo, hi = MATERIALS[index].crr_range
        crr = w.crr[w.material == index]
        assert crr.min() >= 0.7 * lo - 1e-6 and crr.max() <= 1.3 * hi + 1e-6, MATERIALS[index].name
    big = np.bincount(w.material.ravel()).argmax()
    crr = w.crr[w.material == big]
    assert crr.max() / crr.min() > 1.5   # variant and moisture both move it inside a material
    assert 0.7 <= w.damping_scale.min() and w.damping_scale.max() <= 1.3
    assert w.damping_scale.std() > 0.05


@pytest.mark.parametrize("site", FOREST_SITES)
def test_hidden_moisture_is_not_in_the_albedo(sites, site):
    w = sites[site]
    luminance = w.albedo.mean(axis=-1)
    for index in np.unique(w.material):
        sel = w.material == index
        if sel.mean() < 0.2:
            continue
        # damping is hidden: no correlation with colour; Crr only partly predictable from colour
        assert abs(np.corrcoef(w.damping_scale[sel], luminance[sel])[0, 1]) < 0.2
        x = np.column_stack([w.albedo[sel], np.ones(sel.sum())])
        y = np.log(w.crr[sel])
        beta, *_ = np.linalg.lstsq(x, y, rcond=None)
        r2 = 1.0 - np.var(y - x @ beta) / np.var(y)
        assert r2 < 0.8, (MATERIALS[index].name, r2)
        # wet soil raises Crr and damping together
        assert np.corrcoef(w.damping_scale[sel], w.crr[sel])[0, 1] > 0.2


@pytest.mark.parametrize("site", ["quarry", "gravel", "mossy"])
def test_albedo_carries_no_hillshade(sites, site):
    w = sites[site]
    luminance = w.albedo.mean(axis=-1)
    normals = w.normals()
    sel = w.material == np.bincount(w.material.ravel()).argmax()
    for axis in (0, 1):
        assert abs(np.corrcoef(luminance[sel], normals[..., axis][sel])[0, 1]) < 0.1


def test_material_table_indices_and_ranges_match_sim_md():
    assert [m.index for m in MATERIALS] == list(range(len(MATERIALS)))
    expected = {"packed_gravel": (0.012, 0.02), "loose_gravel": (0.04, 0.06),
                "packed_trail": (0.04, 0.08), "crushed_rock": (0.05, 0.08), "moss": (0.07, 0.12),
                "tall_grass": (0.08, 0.20)}
    for name, crr in expected.items():
        assert material_named(name).crr_range == pytest.approx(crr)
    assert np.mean(material_named("road").crr_range) == pytest.approx(0.015)


# -- geometry ---------------------------------------------------------------------------------

@pytest.mark.parametrize("site", FOREST_SITES)
def test_topography_is_a_gentle_slope(sites, site):
    w = sites[site]
    sub = w.height_m[::10, ::10].astype(np.float64)
    i, j = np.mgrid[0:sub.shape[0], 0:sub.shape[1]] * 10 * w.resolution_m
    a = np.column_stack([j.ravel(), i.ravel(), np.ones(sub.size)])
    (gx, gy, _), *_ = np.linalg.lstsq(a, sub.ravel(), rcond=None)
    assert np.hypot(gx, gy) <= 0.06
    # slopes of a few percent at the robot's scale (2 m), the undulation included
    smooth = ndimage.gaussian_filter(w.height_m.astype(np.float64), 2.0 / w.resolution_m)
    sy, sx = np.gradient(smooth, w.resolution_m)
    assert 0.01 <= np.sqrt(np.mean(sx**2 + sy**2)) <= 0.06


def test_topography_has_no_power_in_the_roughness_band():
    raster = Raster((601, 601), 0.04, (-12.0, -12.0))
    topo = topography_m(raster, np.random.default_rng(0))
    # window leakage only: under a tenth of class C (the smoothest site ground is 512e-6 m^3)
    assert psd_level(topo, 0.04, 0.5, 1.0) < 0.1 * 256e-6
    assert psd_level(topo, 0.04, 1.0, 5.0) < 0.01 * 256e-6


def test_roughness_order_gravel_and_moss_above_trails(sites):
    res = TEST_CONFIG.resolution_m
    seen = {s: psd_level(sites[s].height_m, res) for s in ("trails", "mossy", "gravel")}
    felt = {s: psd_level(sites[s].height_m + sites[s].hidden_relief_m, res) for s in seen}
    assert seen["gravel"] > 1.5 * seen["trails"]
    assert seen["mossy"] > 1.1 * seen["trails"]
    assert felt["mossy"] > 1.5 * felt["trails"]
    # classes: trails at least C (the packed trail is 512e-6), gravel below class G
    assert 256e-6 < seen["trails"] and seen["gravel"] < 65536e-6


@pytest.mark.parametrize("lowpass_m", [0.2, 0.4])
def test_compliant_ground_halves_iso_power_at_its_lowpass_wavelength(lowpass_m):
    # moss is a soft layer: its surface keeps the ISO line at long wavelengths and loses the
    # short ones, with half the power left at n = 1 / lowpass (a Gaussian low-pass)
    res, gd = 0.02, 2048e-6
    shape = (1024, 1024)
    z = roughness_layer(shape, res, np.full(shape, gd, np.float32), np.ones(shape, bool),
                        lowpass_m, np.random.default_rng(2))
    n, psd = transect_psd(z, res, axis=1, nperseg=512)
    ratio = psd / iso8608_psd(np.maximum(n, 1e-9), gd)
    near = lambda f: float(np.mean(ratio[(n >= 0.9 * f) & (n <= 1.1 * f)]))  # noqa: E731
    assert near(0.5) == pytest.approx(1.0, abs=0.2)
    assert near(1.0 / lowpass_m) == pytest.approx(0.5, abs=0.12)
    assert near(2.5 / lowpass_m) < 0.05


# -- objects ----------------------------------------------------------------------------------

def test_hidden_rocks_under_grass_are_in_height_field(sites):
    w = sites["vegetation"]
    rocks = w.objects[w.objects.kind == "rock"]
    area = TEST_CONFIG.size_m**2
    assert 0.025 <= len(rocks) / area <= 0.37     # 0.05-0.3 per m^2, +-3 sigma of Poisson
    assert rocks.height_m.between(0.03, 0.25).all()
    assert 0.06 <= rocks.height_m.median() <= 0.10
    assert rocks.length_m.between(0.1, 0.5).all() and rocks.width_m.between(0.1, 0.5).all()
    under = rocks.under == "canopy"
    assert under.mean() > 0.6                     # most of the site is grass or shrub
    canopy = w.canopy_height_m[w.xy_to_ij(rocks.x, rocks.y)[0].round().astype(int),
                               w.xy_to_ij(rocks.x, rocks.y)[1].round().astype(int)]
    assert (canopy[under.to_numpy()] > 0).mean() > 0.9
    lone = rocks[rocks.height_m > 0.06]
    ratio = [(w.height_at(r.x, r.y) - ring_median(w, w.height_m, r.x, r.y, 0.35, 0.5)) / r.height_m
             for r in lone.itertuples() if w.contains(r.x, r.y, margin_m=0.6)]
    assert 0.75 <= np.median(ratio) <= 1.25


def test_stones_under_moss_are_felt_not_seen(sites):
    w = sites["mossy"]
    stones = w.objects[w.objects.kind == "stone"]
    assert len(stones) / TEST_CONFIG.size_m**2 > 0.2
    assert (stones.layer == "hidden_relief_m").all()
    compliant = np.isin(w.material, [MATERIAL_INDEX["moss"], MATERIAL_INDEX["forest_floor"]])
    assert np.all(w.hidden_relief_m[~ndimage.binary_dilation(compliant, iterations=12)] == 0)
    big = [r for r in stones.itertuples()
           if r.height_m > 0.05 and w.contains(r.x, r.y, margin_m=0.6)]
    felt = [float(w.sample("hidden_relief_m", r.x, r.y)) / r.height_m for r in big]
    seen = [float(w.height_at(r.x, r.y)) - ring_median(w, w.height_m, r.x, r.y, 0.3, 0.45)
            for r in big]
    assert np.median(felt) > 0.8
    assert abs(np.median(seen)) < 0.01


def _segments_cross(p1, p2, q1, q2) -> np.ndarray:
    def orient(a, b, c):
        return np.sign((b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1])
                       - (b[..., 1] - a[..., 1]) * (c[..., 0] - a[..., 0]))
    return (orient(p1, p2, q1) != orient(p1, p2, q2)) & (orient(q1, q2, p1) != orient(q1, q2, p2))


def test_roots_lie_across_trails_at_sim_md_density(sites):
    w = sites["trails"]
    trails, roots = w.objects[w.objects.kind == "trail"], w.objects[w.objects.kind == "root"]
    assert roots.width_m.between(0.03, 0.10).all()
    assert (roots.height_m <= roots.width_m).all()

    def ends(frame):
        c = frame[["x", "y"]].to_numpy()
        half = 0.5 * frame.length_m.to_numpy()[:, None]
        d = np.column_stack([np.cos(frame.yaw_rad), np.sin(frame.yaw_rad)]) * half
        return c - d, c + d

    r1, r2 = ends(roots)
    crossings, angles = 0, []
    for t in trails.itertuples():
        along = 30.0 * np.array([np.cos(t.yaw_rad), np.sin(t.yaw_rad)])
        centre = np.array([t.x, t.y])
        hit = _segments_cross(centre - along, centre + along, r1, r2)
        crossings += hit.sum()
        angles += list(np.abs(np.sin(roots.yaw_rad.to_numpy()[hit] - t.yaw_rad)))
    rate = crossings / trails.length_m.sum()
    assert 0.1 <= rate <= 1.2, rate           # docs/simulator.md: 0.2-1 per metre along the trail
    assert np.median(angles) > 0.85           # across the track
    on_trail = w.material == MATERIAL_INDEX["packed_trail"]
    assert 0.3 <= on_trail.mean() <= 0.65


def test_vegetation_lai_height_and_clumping(sites):
    w = sites["vegetation"]
    block = int(round(1.0 / w.resolution_m))
    lai = w.leaf_area_index()
    for kind, (h0, h1), (l0, l1) in ((TALL_GRASS, (0.5, 1.5), (2.0, 5.0)),
                                      (SHRUB, (0.3, 1.0), (2.0, 4.0))):
        name = kind.name
        # past the soft edge where the canopy ramps up from the region's border
        inner = interior(w.material == MATERIAL_INDEX[name], w.resolution_m, kind.edge_m + 0.05)
        assert inner.sum() > 1000, name
        height = w.canopy_height_m[inner]
        assert height.min() >= h0 - 1e-6 and height.max() <= h1 + 1e-6, name
        assert np.percentile(height, 95) - np.percentile(height, 5) > 0.3 * (h1 - h0)
        assert l0 <= lai[inner].mean() <= l1, name
    # stand-scale LAI of the tall grass (1 m boxes, clumps averaged) stays in
    # docs/simulator.md's 2-5
    grass = w.material == MATERIAL_INDEX["tall_grass"]
    inner = interior(grass, w.resolution_m, TALL_GRASS.edge_m + 0.05)
    box = ndimage.uniform_filter(lai.astype(np.float64), block)
    box = box[interior(inner, w.resolution_m, 0.5)]
    assert 2.5 <= box.mean() <= 4.5
    assert np.percentile(box, 5) >= 1.7 and np.percentile(box, 95) <= 5.9   # clumps: +-15 %
    assert 0.7 <= block_clumping_index(lai, inner, block) <= 0.9
    gaps = w.material == MATERIAL_INDEX["bare_soil"]
    assert np.all(w.canopy_height_m[gaps] == 0) and gaps.mean() > 0.08
    assert np.allclose(w.leaf_area_density * w.canopy_height_m, lai)
    grass = w.canopy_albedo[inner]
    assert np.all(grass[:, 1] > grass[:, 2]) and grass[:, 1].mean() > grass[:, 0].mean()  # green


def test_real_size_vegetation_site():
    config = WorldConfig(size_m=36.0, resolution_m=0.015)
    w = build_site_world("vegetation", config, np.random.default_rng(0))
    assert w.shape == (2401, 2401)
    summary = site_summary(w)
    grass = w.material == MATERIAL_INDEX["tall_grass"]
    assert 2.0 <= float(w.leaf_area_index()[grass].mean()) <= 5.0
    assert 0.05 <= summary["rocks_per_m2"] <= 0.3
    assert 0.7 <= block_clumping_index(w.leaf_area_index(), interior(grass, w.resolution_m, 0.5),
                                       int(round(1.0 / w.resolution_m))) <= 0.9


def test_site_summary_agrees_with_the_layers(sites):
    w = sites["gravel"]
    s = site_summary(w)
    assert sum(s["material_fraction"].values()) == pytest.approx(1.0, abs=1e-3)
    assert s["mean_crr"] == pytest.approx(float(w.crr.mean()))
    assert s["object_counts"]["rock"] == int((w.objects.kind == "rock").sum())
    assert s["rocks_per_m2"] == pytest.approx(s["object_counts"]["rock"] / 24.0**2)
    assert s["roughness_gd_n0_m3"] > 0 and s["mean_lai"] == 0.0


# -- campus -----------------------------------------------------------------------------------

def _one(w: World, kind: str):
    rows = w.objects[w.objects.kind == kind]
    assert len(rows) == 1, kind
    return next(rows.itertuples())


def test_campus_frame_and_road(campus):
    w = campus
    sx, sy = CAMPUS_SIZE
    assert w.origin_xy_m == pytest.approx((-sx / 2, -sy / 2))
    road = w.material == MATERIAL_INDEX["road"]
    # the road crosses the field from the west edge to the east edge
    assert road[:, 0].any() and road[:, -1].any()
    rows_west = np.flatnonzero(road[:, 0]).mean()
    rows_east = np.flatnonzero(road[:, -1]).mean()
    assert (rows_east - rows_west) * w.resolution_m > 0.15 * sy    # it bends north
    assert float(w.crr[road].mean()) == pytest.approx(0.015, abs=0.0015)
    lawn = w.material == MATERIAL_INDEX["lawn"]
    assert lawn.mean() > 0.5
    inner = interior(lawn, w.resolution_m, 0.5)
    lawn_height = w.canopy_height_m[inner]
    assert 0.05 - 1e-6 <= lawn_height.min() and lawn_height.max() <= 0.15 + 1e-6
    tall = w.material == MATERIAL_INDEX["tall_grass"]
    assert tall.mean() > 0.03 and w.canopy_height_m[tall].max() > 0.4
    assert w.canopy_height_m[road].max() == 0


def test_campus_depression_puddle_logs_and_rough_patches(campus):
    w = campus
    dep = _one(w, "depression")
    rim = ring_median(w, w.height_m, dep.x, dep.y, 0.6 * dep.length_m, 0.7 * dep.length_m)
    depth = rim - w.height_at(dep.x, dep.y)
    assert depth > 0.25
    assert 6.0 - 1e-6 <= dep.length_m <= 10.0

    puddle = _one(w, "puddle")
    water = w.material == MATERIAL_INDEX["water"]
    assert w.sample("material", puddle.x, puddle.y, order=0) == MATERIAL_INDEX["water"]
    assert 2.0 < water.sum() * w.resolution_m**2 < 10.0
    assert np.ptp(w.height_m[water]) == 0.0                      # a flat water surface
    assert w.hidden_relief_m[water].min() < -0.03                # its bottom is felt, not seen
    assert np.all(w.hidden_relief_m[~water] == 0) and np.all(w.hidden_relief_m <= 0)
    assert w.canopy_height_m[water].max() == 0
    assert abs(puddle.y - road_centreline_y(puddle.x, CAMPUS_SIZE)) < 5.0      # beside the road

    logs = w.objects[w.objects.kind == "log"]
    assert len(logs) >= 4
    cx, cy = logs.x.mean(), logs.y.mean()
    top = max(float(w.height_at(r.x, r.y)) for r in logs.itertuples())
    pile = top - ring_median(w, w.height_m, cx, cy, 2.0, 2.5)
    assert 0.4 < pile < 1.0
    assert abs(cy - road_centreline_y(cx, CAMPUS_SIZE)) < 6.0
    assert logs.length_m.between(1.8, 2.2).all()

    patches = w.objects[w.objects.kind == "rough_patch"]
    assert len(patches) == 3
    detail = w.height_m - ndimage.gaussian_filter(w.height_m, 0.5 / w.resolution_m)
    lawn = interior(w.material == MATERIAL_INDEX["lawn"], w.resolution_m, 0.5)
    for p in patches.itertuples():
        i, j = (np.round(v).astype(int) for v in w.xy_to_ij(p.x, p.y))
        k = int(0.3 * p.width_m / w.resolution_m)
        assert detail[i - k:i + k, j - k:j + k].std() > 3 * detail[lawn].std()
