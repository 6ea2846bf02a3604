"""The campus world for the map demo: a gravel road through a grass field, with landmarks.

The layout is fixed in fractions of the campus size, so the map demo knows where to look: a road
running east–west that bends north in the middle, a log pile just north of the road in the west,
a puddle on the road's south shoulder, a large shallow depression in the south-east field, and
three rough patches. Only the detail (roughness, texture, hidden factors, grass) comes from the
generator. ENU origin at the campus centre: ``origin_xy_m = (-size_x/2, -size_y/2)``.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from uavterrain.sim.world.materials import MATERIAL_INDEX, MATERIALS
from uavterrain.sim.world.objects import (
    OBJECT_COLUMNS,
    ObjectError,
    Raster,
    draw_rocks,
    object_frame,
    stamp_ridges,
    stamp_rocks,
)
from uavterrain.sim.world.random_fields import smooth_noise, smooth_uniform, smoothstep
from uavterrain.sim.world.stamping import PEBBLE_EXPONENT, draw_pebbles, stamp_stones
from uavterrain.sim.world.surface import (
    crr_layer,
    hidden_factors,
    paint_ground,
    roughness_layer,
    topography_m,
)
from uavterrain.sim.world.vegetation import LAWN, MEADOW, grow_canopy
from uavterrain.sim.world.world import World

ROAD_HALF_WIDTH_M = 2.0
DEPRESSION_DEPTH_M = 0.4
PUDDLE_DEPTH_M = 0.08
#: Gd(n0) (m^3) of the campus grounds: graded road, its shoulders, lawn, meadow, rough patches
CAMPUS_ROUGHNESS = {"road": 64e-6, "packed_gravel": 256e-6, "lawn": 256e-6, "tall_grass": 512e-6,
                    "bare_soil": 16384e-6, "water": 0.0, "wood": 0.0, "rock": 0.0}


def road_centreline_y(x_m: np.ndarray, size_m: tuple[float, float]) -> np.ndarray:
    """North coordinate (m) of the road's centreline at east ``x_m``: west leg at −0.15·Ny,
    an S-bend centred at x = 0.05·Ex, east leg at +0.12·Ny.

    >>> float(road_centreline_y(np.array(-40.0), (90.0, 60.0)))
    -9.0
    """
    sx, sy = size_m
    t = np.clip((np.asarray(x_m, dtype=np.float64) - 0.05 * sx) / (0.15 * sx), -1.0, 1.0)
    return -0.15 * sy + 0.27 * sy * smoothstep(0.5 * (t + 1.0))


def _road_distance_m(xs: np.ndarray, ys: np.ndarray, size_m: tuple[float, float]) -> np.ndarray:
    # vertical offset times cos(road angle) is the normal distance for a gently curving road
    yr = road_centreline_y(xs, size_m)
    slope = np.gradient(yr.ravel(), xs.ravel())[None, :]
    return (np.abs(ys - yr) / np.sqrt(1.0 + slope**2)).astype(np.float32)


def _log_pile(x: float, y: float, yaw: float, rng: np.random.Generator) -> pd.DataFrame:
    """Six ~2 m logs stacked 3-2-1 across ``yaw``, their tops as ``height_m``."""
    r = 0.12
    lateral = np.array([-2 * r, 0.0, 2 * r, -r, r, 0.0])
    axis = np.array([r, r, r, r + np.sqrt(3) * r, r + np.sqrt(3) * r, r + 2 * np.sqrt(3) * r])
    radius = rng.uniform(0.105, 0.12, 6)
    along = rng.uniform(-0.1, 0.1, 6)
    px = x + along * np.cos(yaw) - lateral * np.sin(yaw)
    py = y + along * np.sin(yaw) + lateral * np.cos(yaw)
    return object_frame("log", px, py, rng.uniform(1.9, 2.1, 6), 2 * radius, axis + radius,
                        yaw + rng.uniform(-0.04, 0.04, 6))


def _blob(raster: Raster, cx: float, cy: float, a: float, b: float, yaw: float,
          rng: np.random.Generator, wobble: float = 0.12, reach: float = 1.5):
    """Window slices and normalised elliptic radius (1 on a wobbly outline) about ``(cx, cy)``."""
    sl, dx, dy = raster.window(cx, cy, reach * (1.0 + 1.6 * wobble) * max(a, b))
    u = dx * np.float32(np.cos(yaw)) + dy * np.float32(np.sin(yaw))
    v = -dx * np.float32(np.sin(yaw)) + dy * np.float32(np.cos(yaw))
    theta = np.arctan2(v, u)
    phase = rng.uniform(0, 2 * np.pi, 2)
    outline = (1.0 + wobble * np.cos(2 * theta + phase[0])
               + 0.6 * wobble * np.cos(3 * theta + phase[1]))
    return sl, (np.sqrt((u / a) ** 2 + (v / b) ** 2) / outline).astype(np.float32)


def build_campus_world(size_m: tuple[float, float], resolution_m: float,
                       rng: np.random.Generator) -> World:
    """Synthesise the campus: ``size_m`` = (east, north) m at ``resolution_m`` m/cell.

    Road (material ``road``, Crr ≈ 0.015) 4 m wide on a 5 cm embankment with a crown; lawn with a
    5–15 cm canopy and meadow patches (0.4–0.9 m); a ~2 m log pile, a puddle (flat water surface,
    its muddy bottom in ``hidden_relief_m``), a 0.4 m deep depression 6–8 m wide, and three rough
    patches of bare soil at ISO 8608 class F. Landmarks are listed in ``objects``.
    """
    sx, sy = float(size_m[0]), float(size_m[1])
    if min(sx, sy) < 10 or not resolution_m > 0:
        raise ObjectError(f"campus needs size_m >= 10 m a side and resolution_m > 0, got {size_m}, "
                          f"{resolution_m}")
    nx, ny = int(round(sx / resolution_m)) + 1, int(round(sy / resolution_m)) + 1
    origin = (-(nx - 1) * resolution_m / 2, -(ny - 1) * resolution_m / 2)
    raster = Raster((ny, nx), resolution_m, origin)
    shape, res = raster.shape, resolution_m
    seed = int(rng.integers(0, 2**31 - 1))
    xs, ys = raster.axes()
    index = MATERIAL_INDEX
    half_w = min(ROAD_HALF_WIDTH_M, 0.06 * sy)

    road_d = _road_distance_m(xs, ys, (sx, sy))
    jitter = 0.05 * smooth_noise(shape, res, 0.3, rng)
    material = np.full(shape, index["lawn"], np.uint8)
    meadow = (smooth_noise(shape, res, 6.0, rng) > 0.85) & (road_d > half_w + 2.0)
    material[meadow] = index["tall_grass"]
    material[road_d < half_w + 0.6 + jitter] = index["packed_gravel"]
    material[road_d < half_w + jitter] = index["road"]
    embankment = 0.05 * smoothstep((half_w + 0.8 - road_d) / 0.8)
    crown = 0.04 * np.clip(1.0 - (road_d / half_w) ** 2, 0.0, None)

    road_y0 = float(road_centreline_y(0.0, (sx, sy)))
    rows = [object_frame("road", 0.0, road_y0, sx, 2 * half_w, 0.0, 0.0)]
    dep_r = min(4.0, 0.15 * min(sx, sy))
    dep_xy = (0.22 * sx, -0.28 * sy)
    r = np.hypot(xs - np.float32(dep_xy[0]), ys - np.float32(dep_xy[1])) / np.float32(dep_r)
    depression = -DEPRESSION_DEPTH_M * 0.5 * (1.0 + np.cos(np.pi * np.minimum(r, 1.0)))
    rows.append(object_frame("depression", *dep_xy, 2 * dep_r, 2 * dep_r, -DEPRESSION_DEPTH_M, 0.0))

    patch_r = min(2.5, 0.08 * min(sx, sy))
    rough = np.zeros(shape, bool)
    for px, py in ((-0.35 * sx, 0.25 * sy), (0.38 * sx, -0.05 * sy), (0.0, 0.30 * sy)):
        sl, rho = _blob(raster, px, py, patch_r, 0.8 * patch_r, rng.uniform(0, np.pi), rng, 0.2)
        rough[sl] |= rho < 1.0
        rows.append(object_frame("rough_patch", px, py, 2 * patch_r, 1.6 * patch_r, 0.0, 0.0))
    material[rough] = index["bare_soil"]

    gd = np.zeros(len(MATERIALS), np.float32)
    for name, level in CAMPUS_ROUGHNESS.items():
        gd[index[name]] = level
    height = (topography_m(raster, rng, (0.005, 0.02), 0.01, 15.0) + embankment + crown + depression
              + roughness_layer(shape, res, gd[material], np.zeros(shape, bool), 0.0, rng)
              ).astype(np.float32)

    relief = np.zeros(shape, np.float32)
    cover = np.zeros(shape, bool)
    rocks = draw_rocks(raster, 0.5, rng, median_height_m=0.07, within=rough)
    stamp_rocks(relief, raster, rocks, cover)
    material[cover] = index["rock"]
    pile_x = -0.25 * sx
    pile_y = float(road_centreline_y(pile_x, (sx, sy))) + half_w + 3.0
    logs = _log_pile(pile_x, pile_y, rng.uniform(-0.1, 0.1), rng)
    cover[:] = False
    stamp_ridges(relief, raster, logs, cover)
    material[cover] = index["wood"]
    height += relief
    rows += [rocks, logs]

    # puddle: a basin on the road's south shoulder; the water surface is flat at the shore level
    puddle_x = -0.05 * sx
    puddle_y = float(road_centreline_y(puddle_x, (sx, sy))) - half_w - 1.5
    sl, rho = _blob(raster, puddle_x, puddle_y, 1.8, 1.1, 0.0, rng)
    height[sl] -= np.where(rho < 1.3, (PUDDLE_DEPTH_M + 0.04) * (1.0 - (rho / 1.3) ** 2), 0.0)
    water = rho < 1.0
    level = np.float32(np.median(height[sl][(rho > 0.97) & (rho < 1.03)]))
    hidden = np.zeros(shape, np.float32)
    hidden[sl] = np.where(water, np.minimum(height[sl], level) - level, 0.0)
    height[sl] = np.where(water, level, height[sl])
    material[sl][water] = index["water"]
    rows.append(object_frame("puddle", puddle_x, puddle_y, 3.6, 2.2, float(hidden.min()), 0.0))

    canopy = [(LAWN, material == index["lawn"]), (MEADOW, material == index["tall_grass"])]
    canopy_height, lad, canopy_albedo = grow_canopy(shape, res, canopy, rng)
    variant = smooth_uniform(shape, res, 1.5, rng)
    crr_factor, damping = hidden_factors(shape, res, rng)
    objects = pd.concat([p for p in rows if len(p)] or [pd.DataFrame(columns=OBJECT_COLUMNS)],
                        ignore_index=True)
    albedo = paint_ground(material, variant, res, rng)
    # the forest sites' appearance model: the road's and the gravel's grain is pebbles (drawn
    # last, so the layout and the painted albedo keep their draws)
    pebbles = np.zeros(shape, np.float32)
    stamp_stones(pebbles, raster, **draw_pebbles(raster, material, np.ones(shape, np.float32), rng),
                 exponent=PEBBLE_EXPONENT)
    height += pebbles
    return World(site="campus", resolution_m=res, origin_xy_m=raster.origin_xy_m, height_m=height,
                 hidden_relief_m=hidden, material=material,
                 crr=crr_layer(material, variant, crr_factor),
                 damping_scale=damping.astype(np.float32), canopy_height_m=canopy_height,
                 leaf_area_density=lad, albedo=albedo,
                 canopy_albedo=canopy_albedo, objects=objects, seed=seed)
