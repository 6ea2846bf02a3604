"""World synthesis for the five forest sites (and, re-exported, the campus).

A site's ground is topography (a plane of 1–4 % grade plus gentle undulation) + ISO 8608
roughness whose class follows the material regions + discrete objects. Material regions come
from smooth random fields thresholded to each region's area fraction, so every site is a mix of
textures. A slow ruggedness field (:mod:`~uavterrain.sim.world.ruggedness`) scales the roughness
and the object densities per cell, so rough ground comes in patches metres wide. Everything is
drawn from the ``rng`` argument: the same generator state gives the same world, bit for bit. Each
component draws from its own child stream of it, so changing how one is drawn (the ruggedness,
say) leaves the draws of the others, and the appearance above all, as they were.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from uavterrain.sim.config import FOREST_SITES, WorldConfig
from uavterrain.sim.errors import SimError
from uavterrain.sim.world.campus import build_campus_world
from uavterrain.sim.world.materials import MATERIAL_INDEX, MATERIALS
from uavterrain.sim.world.objects import (
    OBJECT_COLUMNS,
    Raster,
    carve_ruts,
    draw_holes,
    draw_logs,
    draw_rocks,
    draw_ruts,
    stamp_holes,
    stamp_ridges,
    stamp_rocks,
)
from uavterrain.sim.world.random_fields import partition_regions, smooth_noise, smooth_uniform
from uavterrain.sim.world.roughness import N0_CYCLE_PER_M, transect_psd
from uavterrain.sim.world.ruggedness import (
    RUGGEDNESS_SCALE_M,
    RUGGEDNESS_SIGMA_LN,
    ruggedness_field,
    thin_objects,
)
from uavterrain.sim.world.stamping import PEBBLE_EXPONENT, draw_pebbles, stamp_stones
from uavterrain.sim.world.surface import (
    crr_layer,
    hidden_factors,
    paint_ground,
    roughness_layer,
    topography_m,
)
from uavterrain.sim.world.trails import draw_roots, draw_trails, trail_distance_m
from uavterrain.sim.world.vegetation import (
    SHRUB,
    TALL_GRASS,
    CanopyKind,
    block_clumping_index,
    grow_canopy,
)
from uavterrain.sim.world.world import World

__all__ = ["SITE_RECIPES", "Region", "SiteRecipe", "TerrainError", "build_campus_world",
           "build_site_world", "site_raster", "site_summary", "topography_m"]


class TerrainError(SimError, ValueError):
    """An unknown site, or a world request that cannot be built."""


@dataclass(frozen=True)
class Region:
    """One material region of a site and the ISO 8608 class of its ground."""

    material: str
    fraction: float            # of the site's area (of the non-trail area on the trails site)
    gd_n0_m3: float            # ISO 8608 Gd(n0) of its ground, m^3
    compliant: bool = False    # moss/litter: roughness low-passed (felt through a soft layer)
    scale_m: float = 4.0       # patch size of the field that delimits it


@dataclass(frozen=True)
class SiteRecipe:
    """What a forest site is made of: its regions, objects and vegetation."""

    regions: tuple[Region, ...]
    rock_rate_per_m2: tuple[float, float] = (0.0, 0.0)   # visible rocks, rate drawn in range
    rock_median_height_m: float = 0.08
    hole_rate_per_m2: float = 0.0
    log_rate_per_m2: float = 0.0
    rut_pairs: int = 0
    trail_coverage: float = 0.0                          # > 0: a trail network of the 1st region
    root_rate_per_m: tuple[float, float] = (0.0, 0.0)    # along trail centrelines
    hidden_stone_rate_per_m2: tuple[float, float] = (0.0, 0.0)   # under compliant regions
    lowpass_m: tuple[float, float] = (0.2, 0.4)           # compliant low-pass wavelength range
    canopy: dict[str, CanopyKind] = field(default_factory=dict)  # material -> vegetation
    ruggedness_scale_m: float = RUGGEDNESS_SCALE_M        # blob size of the ruggedness field
    ruggedness_sigma_ln: float = RUGGEDNESS_SIGMA_LN      # its log-std (0: homogeneous ground)


SITE_RECIPES: dict[str, SiteRecipe] = {
    "quarry": SiteRecipe(
        (Region("crushed_rock", 0.6, 1024e-6, scale_m=6.0), Region("loose_gravel", 0.3, 640e-6),
         Region("bare_soil", 0.1, 256e-6, scale_m=3.0)),
        rock_rate_per_m2=(0.15, 0.35), rock_median_height_m=0.07, hole_rate_per_m2=0.02,
        rut_pairs=1),
    "trails": SiteRecipe(
        (Region("packed_trail", 0.0, 512e-6), Region("forest_floor", 0.8, 768e-6, True),
         Region("moss", 0.2, 2048e-6, True, scale_m=3.0)),
        rock_rate_per_m2=(0.01, 0.02), rock_median_height_m=0.05, hole_rate_per_m2=0.01,
        trail_coverage=0.5, root_rate_per_m=(0.2, 1.0)),
    "mossy": SiteRecipe(
        (Region("moss", 0.75, 2048e-6, True, scale_m=5.0),
         Region("forest_floor", 0.2, 2048e-6, True),
         Region("bare_soil", 0.05, 512e-6, scale_m=2.0)),
        rock_rate_per_m2=(0.01, 0.03), rock_median_height_m=0.06, log_rate_per_m2=0.006,
        hidden_stone_rate_per_m2=(0.3, 0.8)),
    "gravel": SiteRecipe(
        (Region("packed_gravel", 0.5, 1024e-6, scale_m=5.0), Region("loose_gravel", 0.4, 2048e-6),
         Region("crushed_rock", 0.1, 1024e-6, scale_m=2.0)),
        rock_rate_per_m2=(0.2, 0.5), rock_median_height_m=0.06, hole_rate_per_m2=0.03, rut_pairs=2),
    "vegetation": SiteRecipe(
        (Region("tall_grass", 0.65, 512e-6, scale_m=3.0), Region("shrub", 0.2, 512e-6, scale_m=1.5),
         Region("bare_soil", 0.15, 512e-6, scale_m=2.0)),
        rock_rate_per_m2=(0.05, 0.3), rock_median_height_m=0.08,
        canopy={"tall_grass": TALL_GRASS, "shrub": SHRUB}),
}


def site_raster(config: WorldConfig) -> Raster:
    """The raster of a forest site: ``config.size_m`` square at ``config.resolution_m``, centred."""
    n = int(round(config.size_m / config.resolution_m)) + 1
    half = (n - 1) * config.resolution_m / 2
    return Raster((n, n), config.resolution_m, (-half, -half))


def _regions(recipe: SiteRecipe, raster: Raster, rng: np.random.Generator,
             ) -> tuple[np.ndarray, pd.DataFrame, list[np.ndarray]]:
    """(H, W) material indices, trail rows and centrelines (empty without a trail network)."""
    shape, res = raster.shape, raster.resolution_m
    # one shared 15 cm jitter roughens every border; borders of smooth fields alone look drawn
    jitter = 0.15 * smooth_noise(shape, res, 0.15, rng)
    fields = [smooth_noise(shape, res, r.scale_m, rng) + jitter for r in recipe.regions]
    trails, lines = pd.DataFrame(columns=OBJECT_COLUMNS), []
    if recipe.trail_coverage > 0:
        trails, lines = draw_trails(raster, rng, recipe.trail_coverage)
        width = (trails.width_m.min() + (trails.width_m.max() - trails.width_m.min())
                 * smooth_uniform(shape, res, 6.0, rng))
        on_trail = trail_distance_m(raster, lines) < 0.5 * width + jitter
        rest = recipe.regions[1:]
        labels = partition_regions(fields[1:], [r.fraction for r in rest]) + 1
        labels[on_trail] = 0
    else:
        labels = partition_regions(fields, [r.fraction for r in recipe.regions])
    lut = np.array([MATERIAL_INDEX[r.material] for r in recipe.regions], dtype=np.uint8)
    return lut[labels], trails, lines


def _stamp_objects(recipe: SiteRecipe, raster: Raster, material: np.ndarray, compliant: np.ndarray,
                   canopy_mask: np.ndarray, trails: pd.DataFrame, lines: list[np.ndarray],
                   ruggedness: np.ndarray, rng: np.random.Generator,
                   ) -> tuple[np.ndarray, np.ndarray, pd.DataFrame]:
    """Draw the recipe's objects: ``(relief_m, hidden_relief_m, objects)``.

    Rocks, roots, hidden stones and holes are drawn at their rate times the largest
    ``ruggedness`` and thinned to its local value; rut depth follows it; pebbles are drawn per
    cell at their material's density times it. Logs do not: a fallen tree lies where it fell. Rock
    and wood footprints overwrite ``material`` in place (a rock shows as rock); pebbles do not.
    """
    shape = raster.shape
    peak = float(ruggedness.max())
    relief = np.zeros(shape, np.float32)
    hidden = np.zeros(shape, np.float32)
    parts = [trails]
    rocks = draw_rocks(raster, peak * rng.uniform(*recipe.rock_rate_per_m2), rng,
                       median_height_m=recipe.rock_median_height_m)
    rocks = thin_objects(rocks, raster, ruggedness, rng)
    if len(rocks):
        rocks["under"] = np.where(canopy_mask[raster.cell_of(rocks.x, rocks.y)], "canopy", "none")
    rock_cover = np.zeros(shape, bool)
    stamp_rocks(relief, raster, rocks, rock_cover)
    parts.append(rocks)
    wood_cover = np.zeros(shape, bool)
    if recipe.trail_coverage > 0:
        roots = draw_roots(raster, trails, lines, peak * rng.uniform(*recipe.root_rate_per_m),
                           rng)
        roots = thin_objects(roots, raster, ruggedness, rng)
        stamp_ridges(relief, raster, roots, wood_cover)
        parts.append(roots)
    if recipe.log_rate_per_m2 > 0:
        logs = draw_logs(raster, recipe.log_rate_per_m2, rng,
                         within=material != MATERIAL_INDEX["packed_trail"])
        stamp_ridges(relief, raster, logs, wood_cover)
        parts.append(logs)
    if recipe.hidden_stone_rate_per_m2[1] > 0:
        stones = draw_rocks(raster, peak * rng.uniform(*recipe.hidden_stone_rate_per_m2), rng,
                            median_height_m=0.06, height_range_m=(0.02, 0.15),
                            width_range_m=(0.10, 0.40), within=compliant, kind="stone",
                            layer="hidden_relief_m", under="moss")
        stones = thin_objects(stones, raster, ruggedness, rng)
        stamp_rocks(hidden, raster, stones)
        parts.append(stones)
    dips = np.zeros(shape, np.float32)
    if recipe.hole_rate_per_m2 > 0:
        holes = thin_objects(draw_holes(raster, peak * recipe.hole_rate_per_m2, rng), raster,
                             ruggedness, rng)
        stamp_holes(dips, raster, holes)
        parts.append(holes)
    if recipe.rut_pairs:
        ruts = draw_ruts(raster, recipe.rut_pairs, rng)
        carve_ruts(dips, raster, ruts, rng, depth_scale=ruggedness)
        parts.append(ruts)
    material[rock_cover] = MATERIAL_INDEX["rock"]
    material[wood_cover] = MATERIAL_INDEX["wood"]
    pebbles = draw_pebbles(raster, material, ruggedness, rng)
    stamp_stones(relief, raster, **pebbles, exponent=PEBBLE_EXPONENT)
    objects = pd.concat([p for p in parts if len(p)] or [pd.DataFrame(columns=OBJECT_COLUMNS)],
                        ignore_index=True)
    return relief + dips, hidden, objects


def build_site_world(site: str, config: WorldConfig, rng: np.random.Generator,
                     ruggedness: np.ndarray | None = None, relief: bool = True) -> World:
    """Synthesise the world of forest ``site`` (one of ``FOREST_SITES``).

    A square of ``config.size_m`` (m) at ``config.resolution_m`` (m/cell), centred on the ENU
    origin. Layers are float32 (heights in m, LAD in m²/m³, albedo linear RGB 0..1); the objects
    frame lists rocks, roots, logs, holes, ruts, trails and hidden stones (:data:`OBJECT_COLUMNS`).
    ``ruggedness``: an (H, W) field to use instead of the site's own draw (a test that the
    appearance does not read it). ``relief=False`` builds the honesty-control world of the same
    draw: topography, materials, vegetation and the albedo painted on them as in the full world,
    but no ISO 8608 roughness, no objects (rocks, roots, logs, holes, ruts, hidden stones,
    pebbles) and no ruggedness; only the trail rows remain in ``objects``. Its albedo equals the
    full world's wherever the full world has no rock or wood footprint.
    """
    if site not in SITE_RECIPES:
        raise TerrainError(f"unknown forest site {site!r}; known: {list(FOREST_SITES)}")
    recipe = SITE_RECIPES[site]
    raster = site_raster(config)
    shape, res = raster.shape, raster.resolution_m
    seed = int(rng.integers(0, 2**31 - 1))
    regions_rng, rugged_rng, relief_rng, objects_rng, canopy_rng, look_rng, hidden_rng = \
        rng.spawn(7)
    material, trails, lines = _regions(recipe, raster, regions_rng)
    if not relief:
        ruggedness = np.ones(shape, np.float32)
    elif ruggedness is None:
        ruggedness = ruggedness_field(shape, res, rugged_rng, recipe.ruggedness_scale_m,
                                      recipe.ruggedness_sigma_ln)
    elif np.shape(ruggedness) != shape or not np.all(np.asarray(ruggedness) > 0):
        raise TerrainError(f"{site}: ruggedness must be a positive field of shape {shape}")

    gd = np.zeros(len(MATERIALS), np.float32)
    soft = np.zeros(len(MATERIALS), bool)
    for r in recipe.regions:
        gd[MATERIAL_INDEX[r.material]], soft[MATERIAL_INDEX[r.material]] = r.gd_n0_m3, r.compliant
    lowpass = relief_rng.uniform(*recipe.lowpass_m)
    height = topography_m(raster, relief_rng)
    if relief:
        height += roughness_layer(shape, res, gd[material] * ruggedness, soft[material], lowpass,
                                  relief_rng)
    # vegetation grows over rocks and roots: its regions are fixed before objects take cells
    canopy_regions = [(kind, material == MATERIAL_INDEX[m]) for m, kind in recipe.canopy.items()]
    canopy_mask = np.zeros(shape, bool)
    for _, mask in canopy_regions:
        canopy_mask |= mask
    if relief:
        bumps, hidden, objects = _stamp_objects(recipe, raster, material, soft[material],
                                                canopy_mask, trails, lines,
                                                np.asarray(ruggedness, np.float32), objects_rng)
        height += bumps
    else:
        hidden = np.zeros(shape, np.float32)
        objects = trails if len(trails) else pd.DataFrame(columns=OBJECT_COLUMNS)
    canopy_height, lad, canopy_albedo = grow_canopy(shape, res, canopy_regions, canopy_rng)
    variant = smooth_uniform(shape, res, 1.5, look_rng)
    crr_factor, damping = hidden_factors(shape, res, hidden_rng)
    return World(site=site, resolution_m=res, origin_xy_m=raster.origin_xy_m,
                 height_m=height.astype(np.float32), hidden_relief_m=hidden, material=material,
                 crr=crr_layer(material, variant, crr_factor),
                 damping_scale=damping.astype(np.float32),
                 canopy_height_m=canopy_height, leaf_area_density=lad,
                 albedo=paint_ground(material, variant, res, look_rng),
                 canopy_albedo=canopy_albedo, objects=objects, seed=seed)


def site_summary(world: World) -> dict:
    """Printable numbers of a world: area per material, Crr, LAI, objects, roughness.

    ``roughness_gd_n0_m3`` is the ISO 8608 level Gd(n0) = mean Gd(n)·(n/n0)² (m³) fitted to
    east–west transects of ``height_m`` (objects included) over 0.5–2 cycle/m, the band a 0.3 m
    wheel follows at walking pace; topography has no power there. ``clumping_index`` is the
    median nadir Ω of 1 m blocks of canopy (G = 0.5).
    """
    cells = np.bincount(world.material.ravel(), minlength=len(MATERIALS))
    counts = cells / world.material.size
    present = np.flatnonzero(cells)
    crr_sum = np.bincount(world.material.ravel(), weights=world.crr.ravel(),
                          minlength=len(MATERIALS))
    lai = world.leaf_area_index()
    vegetated = world.canopy_height_m > 0
    x_min, x_max, y_min, y_max = world.extent_m
    area = (x_max - x_min) * (y_max - y_min)
    kinds = world.objects["kind"].value_counts().to_dict() if len(world.objects) else {}
    nperseg = min(world.shape[1], int(round(8.0 / world.resolution_m)))
    n, psd = transect_psd(world.height_m[::8], world.resolution_m, axis=1, nperseg=nperseg)
    band = (n >= 0.5) & (n <= 2.0)
    trail_length = float(world.objects.loc[world.objects.kind == "trail", "length_m"].sum()) \
        if kinds.get("trail") else 0.0
    block = max(1, int(round(1.0 / world.resolution_m)))
    return {
        "site": world.site,
        "size_m": (round(x_max - x_min, 3), round(y_max - y_min, 3)),
        "shape": world.shape,
        "material_fraction": {MATERIALS[i].name: round(float(counts[i]), 4) for i in present},
        "mean_crr": float(world.crr.mean()),
        "mean_crr_by_material": {MATERIALS[i].name: round(float(crr_sum[i] / cells[i]), 4)
                                 for i in present},
        "vegetated_fraction": float(vegetated.mean()),
        "mean_lai": float(lai.mean()),
        "mean_lai_vegetated": float(lai[vegetated].mean()) if vegetated.any() else 0.0,
        "clumping_index": (block_clumping_index(lai, vegetated, block) if vegetated.any()
                           else float("nan")),
        "object_counts": {str(k): int(v) for k, v in kinds.items()},
        "rocks_per_m2": kinds.get("rock", 0) / area,
        "hidden_stones_per_m2": kinds.get("stone", 0) / area,
        "roots_per_m_of_trail": kinds.get("root", 0) / trail_length if trail_length else 0.0,
        "roughness_gd_n0_m3": float(np.mean(psd[band] * (n[band] / N0_CYCLE_PER_M) ** 2)),
    }
