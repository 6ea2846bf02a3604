"""One ray-casting renderer for every camera: height field + leaf voxels + oriented boxes.

A camera is only a pose, intrinsics and a resolution here; the same code renders the robot's ZED X
and the drone's Mavic 3E (docs/design.md "Boundaries"). What a ray can hit:

- the ground: the bilinear surface through ``World.height_m``, found by a max-mipmap march with an
  exact per-cell solve, so a 3 cm root is never stepped over; its radiance (albedo lit by the
  surface normal, sun + sky, dimmed under canopy, in the cast shadows of the relief) is baked
  once per world into a pyramid that is
  sampled at the level matching the pixel's footprint, with taps along the footprint's long axis;
- leaves: seeded voxels of edge ``World.leaf_voxel_m`` inside ``[ground, ground + canopy]``, each
  holding with probability ``3(1 - exp(-G·LAD·e))`` (G = 0.5) one flat leaf, a random plane
  clipped to the voxel. A ray then reaches the ground through a canopy of leaf-area index LAI
  with probability ``exp(-G·LAI/cos θ)`` at any zenith angle θ (Beer-Lambert, spherical leaf
  angles). Opaque cubes occupied with ``1 - exp(-G·LAD·e)`` would match at nadir only: their
  cross-section grows as |dx| + |dy| + |dz|, up to √3 times too dark a canopy edge-on;
- bodies: oriented boxes (the robot, with its ArUco marker on the roof).

Pixels whose footprint is wider than a leaf voxel, or that meet a body, are supersampled.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from enum import IntEnum

import cv2
import numpy as np
from scipy import ndimage

from uavterrain.sim.errors import SimError
from uavterrain.sim.render import raymarch as rm
from uavterrain.sim.render.camera import PinholeCamera
from uavterrain.sim.world.world import World

#: Warthog body: length, width, height to the roof (m); base_link at the centre of its footprint
ROBOT_SIZE_M = (1.52, 1.38, 0.83)
#: the longest shadow of the ground's relief that is traced (m): rocks, roots and logs stand
#: below 0.35 m, whose shadows stay within 1 m down to a sun 20° up
SHADOW_REACH_M = 1.0


class RendererError(SimError, ValueError):
    """A render request is inconsistent: pose shape, prepared world vs lighting, bad body."""


class HitKind(IntEnum):
    SKY = rm.SKY
    GROUND = rm.GROUND
    LEAF = rm.LEAF
    BODY = rm.BODY


@dataclass(frozen=True)
class Lighting:
    """Daylight: a sun (direction, irradiance) plus a uniform sky; linear, arbitrary units."""

    sun_elevation_deg: float = 50.0
    sun_azimuth_deg: float = 120.0          # ENU, counter-clockwise from east
    sun_irradiance: float = 1.0
    sky_irradiance: float = 0.35
    sky_radiance_rgb: tuple[float, float, float] = (0.22, 0.30, 0.42)

    def sun_direction(self) -> np.ndarray:
        """(3,) unit vector towards the sun, ENU."""
        el, az = np.radians(self.sun_elevation_deg), np.radians(self.sun_azimuth_deg)
        return np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])


@dataclass(frozen=True)
class Box:
    """An oriented box: local bounds ``lo..hi`` (m) in the frame ``T_world_box`` (4, 4).

    ``roof_texture`` (T, T) reflectance covers the square ``|x|, |y| < roof_texture_half_m`` of the
    +z face; texture rows run from +x (front) backwards, columns from +y (left) to the right.
    """

    T_world_box: np.ndarray
    lo: tuple[float, float, float]
    hi: tuple[float, float, float]
    albedo: tuple[float, float, float] = (0.06, 0.06, 0.065)
    roof_texture: np.ndarray | None = None
    roof_texture_half_m: float = 0.0


@dataclass(frozen=True)
class Scene:
    """What the world raster does not hold: extra bodies and the light."""

    bodies: tuple[Box, ...] = ()
    lighting: Lighting = field(default_factory=Lighting)


@dataclass
class Hits:
    """Per-pixel result of the pixel-centre rays (and the supersampled radiance)."""

    distance_m: np.ndarray  # (H, W) float32, along the ray; inf for sky
    kind: np.ndarray        # (H, W) uint8 HitKind
    point_m: np.ndarray     # (H, W, 3) float32 ENU hit point; NaN for sky
    radiance: np.ndarray    # (H, W, 3) float32 linear RGB


def aruco_marker_texture(marker_id: int = 0, quiet_zone_modules: int = 1,
                         black: float = 0.03, white: float = 0.80) -> np.ndarray:
    """(T, T) reflectance of a DICT_4X4_50 marker, one texel per module, with a white margin.

    The printed sheet's white margin is what lets a detector separate the marker's black border
    from a dark roof.
    """
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    bits = cv2.aruco.generateImageMarker(dictionary, marker_id, 6, borderBits=1)
    tex = np.where(bits > 127, white, black).astype(np.float32)
    return np.pad(tex, quiet_zone_modules, constant_values=white)


def robot_box(T_world_base: np.ndarray, marker_id: int | None = 0, marker_side_m: float = 0.35,
              size_m: tuple[float, float, float] = ROBOT_SIZE_M) -> Box:
    """The robot's body as a box on base_link, its ArUco marker centred flat on the roof.

    ``marker_side_m`` includes the marker's black border (6 modules); a one-module white margin
    surrounds it.
    """
    length, width, height = size_m
    tex, half = None, 0.0
    if marker_id is not None:
        tex = aruco_marker_texture(marker_id)
        half = marker_side_m / 6.0 * tex.shape[0] / 2.0
        if half > min(length, width) / 2:
            raise RendererError(f"marker of {marker_side_m} m does not fit on a {size_m} m roof")
    return Box(np.asarray(T_world_base, dtype=np.float64), (-length / 2, -width / 2, 0.0),
               (length / 2, width / 2, height), roof_texture=tex, roof_texture_half_m=half)


# -- preparing a world -------------------------------------------------------------------------

def _max_pyramid(level0: np.ndarray) -> tuple[np.ndarray, ...]:
    levels = [level0.astype(np.float32)]
    while levels[-1].shape != (1, 1):
        a = levels[-1]
        h, w = a.shape
        a = np.pad(a, ((0, h % 2), (0, w % 2)), constant_values=-np.inf)
        levels.append(np.maximum(np.maximum(a[0::2, 0::2], a[1::2, 0::2]),
                                 np.maximum(a[0::2, 1::2], a[1::2, 1::2])))
    return _flatten(levels)


def _halve(a: np.ndarray, axis: int) -> np.ndarray:
    # binomial [1 3 3 1]/8 then keep every second sample: the new texel k sits at old 2k + 0.5,
    # as in a box mipmap, but far less energy above the new Nyquist folds back (aliasing)
    a = np.moveaxis(a, axis, 0)
    n = a.shape[0]
    m = (n + 1) // 2
    p = np.concatenate([a[:1], a, np.repeat(a[-1:], 2 * m + 1 - n, axis=0)])
    out = (p[0:2 * m:2] + 3 * p[1:2 * m + 1:2] + 3 * p[2:2 * m + 2:2] + p[3:2 * m + 3:2]) / 8
    return np.moveaxis(out, 0, axis)


def _filter_pyramid(rgb: np.ndarray) -> tuple[np.ndarray, ...]:
    levels = [rgb.astype(np.float32)]
    while levels[-1].shape[:2] != (1, 1):
        a = levels[-1]
        if a.shape[0] > 1:
            a = _halve(a, 0)
        if a.shape[1] > 1:
            a = _halve(a, 1)
        levels.append(a.astype(np.float32))
    return _flatten(levels)


def _flatten(levels: list[np.ndarray]) -> tuple[np.ndarray, ...]:
    nh = np.array([a.shape[0] for a in levels], np.int64)
    nw = np.array([a.shape[1] for a in levels], np.int64)
    off = np.concatenate([[0], np.cumsum(nh * nw)[:-1]]).astype(np.int64)
    tail = levels[0].shape[2:]
    flat = np.concatenate([a.reshape((-1,) + tail) for a in levels]).astype(np.float32)
    return np.ascontiguousarray(flat), off, nh, nw


def _cell_max(a: np.ndarray) -> np.ndarray:
    return np.maximum(np.maximum(a[:-1, :-1], a[:-1, 1:]), np.maximum(a[1:, :-1], a[1:, 1:]))


def sun_visibility(height_m: np.ndarray, resolution_m: float, sun: np.ndarray,
                   reach_m: float = SHADOW_REACH_M) -> np.ndarray:
    """(H, W) bool: cells of a height field that see the sun, i.e. lie in no cast shadow.

    ``height_m``: (H, W) raster (``[i, j]`` at ``y = i·res``, ``x = j·res``); ``sun``: (3,)
    unit vector towards the sun, ENU. A cell is shadowed when a cell towards the sun, at a
    horizontal distance ``d ≤ reach_m``, rises above ``d·tan(elevation)`` over it (nearest-cell
    march along the sun's azimuth; each cell offset tested once, at its exact distance).
    """
    h = np.asarray(height_m, dtype=np.float32)
    horizontal = math.hypot(float(sun[0]), float(sun[1]))
    lit = np.ones(h.shape, bool)
    if horizontal < 1e-9 or sun[2] <= 0:
        return lit if sun[2] > 0 else ~lit
    tan_elevation = float(sun[2]) / horizontal
    east, north = float(sun[0]) / horizontal, float(sun[1]) / horizontal
    steps = np.arange(0.5, reach_m / resolution_m + 0.5, 0.5)
    offsets = dict.fromkeys(zip(np.rint(steps * north).astype(int).tolist(),
                                np.rint(steps * east).astype(int).tolist()))
    rows, cols = h.shape
    for di, dj in offsets:
        if (di, dj) == (0, 0) or abs(di) >= rows or abs(dj) >= cols:
            continue
        rise = math.hypot(di, dj) * resolution_m * tan_elevation
        # the cell (i + di, j + dj) lies towards the sun of cell (i, j)
        here = (slice(max(-di, 0), rows - max(di, 0)), slice(max(-dj, 0), cols - max(dj, 0)))
        there = (slice(max(di, 0), rows - max(-di, 0)), slice(max(dj, 0), cols - max(-dj, 0)))
        lit[here] &= h[there] <= h[here] + np.float32(rise)
    return lit


#: how far the sky-view factor looks for a horizon (m): the gaps between stones, a rut's walls,
#: a rock's flank; beyond it the ground is taken as open
SKY_VIEW_REACH_M = 0.3
#: slopes over this scale (m) and longer are the ground's grade, not an occluder: a stone or a
#: rut wall blurred over it leaves a negligible tilt
SKY_VIEW_GRADE_M = 1.0
#: azimuths the horizon is searched along
SKY_VIEW_DIRECTIONS = 8


def sky_view_factor(height_m: np.ndarray, resolution_m: float,
                    reach_m: float = SKY_VIEW_REACH_M,
                    directions: int = SKY_VIEW_DIRECTIONS) -> np.ndarray:
    """(H, W) float32 in (0, 1]: the share of a uniform sky's irradiance a ground cell receives
    past the relief around it, relative to an open cell of the same tilt (ambient occlusion).

    Along each of ``directions`` azimuths the horizon elevation ``h`` is the steepest rise
    ``(z(d) − z(0)) / d`` to a cell at horizontal distance ``d ≤ reach_m``, above the ground's
    slope over :data:`SKY_VIEW_GRADE_M` (a plain grade occludes nothing; the tilt's own share of
    the sky is the caller's ``(1 + n_z) / 2``); a horizontal
    Lambertian cell under a uniform sky whose horizon sits at ``h`` in every direction receives
    ``cos² h`` of the open-sky irradiance, so the factor is the mean of ``cos² h`` over the
    azimuths (``h ≥ 0``: a cell on a crest is open, not more than open). Each azimuth is marched
    in half-cell steps to the nearest cells (a compiled kernel, ``raymarch.horizon_cos2``).

    A cell at the centre of a round pit of radius a and depth D sees the rim at atan(D / a) all
    around: its factor is a² / (a² + D²) (tests/sim/test_sky_view.py).
    """
    # heights in cells: the kernel's rises and runs then share one unit
    h = np.ascontiguousarray(np.asarray(height_m, dtype=np.float32) / np.float32(resolution_m))
    limit = reach_m / resolution_m
    smooth = cv2.GaussianBlur(h, (0, 0), sigmaX=SKY_VIEW_GRADE_M / resolution_m,
                              borderType=cv2.BORDER_REFLECT)
    # the grade per cell step (rise over one cell), which the kernel subtracts
    slope_y, slope_x = (np.ascontiguousarray(g, dtype=np.float32) for g in np.gradient(smooth))
    offsets = []
    for d, azimuth in enumerate(np.arange(directions) * (2 * np.pi / directions)):
        marched = dict.fromkeys(
            (int(round(step * np.sin(azimuth))), int(round(step * np.cos(azimuth))))
            for step in np.arange(1.0, limit + 1e-9, 0.5))
        offsets += [(di, dj, d) for di, dj in marched if (di, dj) != (0, 0)]
    table = np.asarray(offsets, dtype=np.int64).reshape(-1, 3)
    out = np.ones(h.shape, np.float32)
    if len(table):
        inv_run = (1.0 / np.hypot(table[:, 0], table[:, 1])).astype(np.float32)
        rm.horizon_cos2(h, slope_x, slope_y, table[:, 0].copy(), table[:, 1].copy(), inv_run,
                        table[:, 2].copy(), out)
    return out


def ground_irradiance(world: World, lighting: Lighting) -> np.ndarray:
    """(H, W) float32 irradiance over pi that lights each ground cell: the sun on the surface
    normal of ``height_m`` where no relief casts a shadow on it (:func:`sun_visibility`), plus
    the sky past the relief around the cell (:func:`sky_view_factor`: gaps between stones and the
    floors of ruts darken), both dimmed by the canopy above (Beer-Lambert); the ground's radiance
    is its albedo times this (linear, the units of :class:`Lighting`)."""
    h = world.height_m.astype(np.float32)
    gy, gx = np.gradient(h, world.resolution_m)
    inv = 1.0 / np.sqrt(gx * gx + gy * gy + 1.0)
    n = (-gx * inv, -gy * inv, inv)
    s = lighting.sun_direction()
    lai = (world.leaf_area_density * world.canopy_height_m).astype(np.float32)
    # the canopy above a ground cell shades it (Beer-Lambert on the sun's slant path and the sky)
    t_sun = np.exp(-rm.G_LEAF * lai / max(s[2], 0.05))
    t_sky = np.exp(-1.66 * rm.G_LEAF * lai)
    cos_sun = np.clip(n[0] * s[0] + n[1] * s[1] + n[2] * s[2], 0.0, None)
    cos_sun *= sun_visibility(h, world.resolution_m, s)
    light = (lighting.sun_irradiance * cos_sun * t_sun
             + lighting.sky_irradiance * 0.5 * (1.0 + n[2]) * t_sky
             * sky_view_factor(h, world.resolution_m)) / np.pi
    return light.astype(np.float32)


def _ground_radiance(albedo: np.ndarray, irradiance: np.ndarray) -> np.ndarray:
    return albedo.astype(np.float32) * irradiance[..., None]


#: the layers :func:`prepare_world` bakes besides the albedo
GEOMETRY_LAYERS = ("height_m", "canopy_height_m", "leaf_area_density", "canopy_albedo")


@dataclass
class RenderWorld:
    """A world prepared for rendering under one lighting: pyramids and per-sample leaf tables.

    The leaf voxels themselves are drawn at render time from ``world.seed``, so a new seed needs
    no new preparation; a changed raster does.
    """

    world: World
    lighting: Lighting
    height: np.ndarray
    canopy_top: np.ndarray
    leaf_probability: np.ndarray
    leaf_area_density: np.ndarray
    canopy_albedo: np.ndarray
    #: flat max pyramids over raster cells (see ``raymarch``): ground + leaf tops, ground alone,
    #: "may hold leaves" flags; then the shared level offsets and sizes
    top_levels: np.ndarray
    ground_levels: np.ndarray
    leafy_levels: np.ndarray
    level_layout: tuple[np.ndarray, np.ndarray, np.ndarray]
    radiance_pyramid: tuple[np.ndarray, ...]
    z_range_m: tuple[float, float]
    leaf_voxel_m: float
    #: (H, W) float32 :func:`ground_irradiance` of ``world`` under ``lighting``, kept so that
    #: measurements of the rendered contrast and :meth:`with_albedo` need not recompute it
    irradiance: np.ndarray

    def with_albedo(self, world: World) -> RenderWorld:
        """This preparation for ``world``, a copy of :attr:`world` that differs only in its
        ground albedo (a chessboard printed on the calibration area): only the radiance pyramid
        is rebuilt; geometry, canopy and irradiance are shared."""
        old = self.world
        for name in GEOMETRY_LAYERS:
            a, b = getattr(old, name), getattr(world, name)
            if a is not b and not np.array_equal(a, b):
                raise RendererError(f"{world.site}: with_albedo needs the same {name} as the "
                                    "prepared world; prepare the changed world anew")
        if ((world.resolution_m, tuple(world.origin_xy_m), world.leaf_voxel_m)
                != (old.resolution_m, tuple(old.origin_xy_m), old.leaf_voxel_m)):
            raise RendererError(f"{world.site}: with_albedo needs the prepared world's raster")
        return replace(self, world=world, radiance_pyramid=_filter_pyramid(
            _ground_radiance(world.albedo, self.irradiance)))


def prepare_world(world: World, lighting: Lighting = Lighting()) -> RenderWorld:
    """Bake ``world`` for rendering under ``lighting`` (do it once per site, not per frame)."""
    if min(world.shape) < 2:
        raise RendererError(f"{world.site}: a world needs at least 2 x 2 samples to render")
    e, res = float(world.leaf_voxel_m), float(world.resolution_m)
    h = np.ascontiguousarray(world.height_m, dtype=np.float32)
    c = np.asarray(world.canopy_height_m, dtype=np.float32)
    lad = np.ascontiguousarray(world.leaf_area_density, dtype=np.float32)
    leafy = (c > 0) & (lad > 0)
    # a leaf-bearing voxel's random plane crosses a chord l with probability l / 3e (raymarch):
    # three times the opaque-cube probability gives the same Beer-Lambert gap at every angle
    leafp = np.where(leafy, np.minimum(1.0, -3.0 * np.expm1(-rm.G_LEAF * lad * e)), 0.0)
    leafp = leafp.astype(np.float32)
    ctop = (h + np.where(leafy, c, 0.0)).astype(np.float32)
    # a voxel over a cell may take its canopy from a sample up to ~0.7 e + res / 2 away
    r = int(math.ceil((0.71 * e + 0.5 * res) / res))
    foot = np.ones((2 * r + 1, 2 * r + 1), bool)
    leafy_cells = ndimage.binary_dilation(_cell_max(leafy.astype(np.uint8)) > 0, foot)
    leaf_top = np.where(leafy, ctop + 0.5 * e, -np.inf).astype(np.float32)
    ground0 = _cell_max(h)
    top0 = np.maximum(ground0, ndimage.maximum_filter(_cell_max(leaf_top), footprint=foot))
    top_levels, off, nh, nw = _max_pyramid(top0)
    ground_levels = _max_pyramid(ground0)[0]
    leafy_levels = (_max_pyramid(leafy_cells.astype(np.float32))[0] > 0).astype(np.uint8)
    irradiance = ground_irradiance(world, lighting)
    return RenderWorld(
        world=world, lighting=lighting, height=h, canopy_top=ctop, leaf_probability=leafp,
        leaf_area_density=lad, canopy_albedo=np.ascontiguousarray(world.canopy_albedo, np.float32),
        top_levels=top_levels, ground_levels=ground_levels, leafy_levels=leafy_levels,
        level_layout=(off, nh, nw),
        radiance_pyramid=_filter_pyramid(_ground_radiance(world.albedo, irradiance)),
        z_range_m=(float(h.min()), float(top0.max())), leaf_voxel_m=e, irradiance=irradiance)


# -- rendering ---------------------------------------------------------------------------------

def _pack_boxes(bodies: tuple[Box, ...]) -> tuple[np.ndarray, np.ndarray]:
    size = max([1] + [b.roof_texture.shape[0] for b in bodies if b.roof_texture is not None])
    rows = np.zeros((len(bodies), rm.N_BOX))
    tex = np.zeros((len(bodies), size, size), np.float32)
    for k, b in enumerate(bodies):
        T = np.asarray(b.T_world_box, dtype=np.float64)
        if T.shape != (4, 4):
            raise RendererError(f"body {k}: T_world_box must be (4, 4), got {T.shape}")
        if not np.all(np.asarray(b.hi) > np.asarray(b.lo)):
            raise RendererError(f"body {k}: box bounds lo={b.lo} hi={b.hi} are empty")
        rows[k, rm.B_R:rm.B_R + 9] = T[:3, :3].ravel()
        rows[k, rm.B_C:rm.B_C + 3] = T[:3, 3]
        rows[k, rm.B_LO:rm.B_LO + 3], rows[k, rm.B_HI:rm.B_HI + 3] = b.lo, b.hi
        rows[k, rm.B_ALB:rm.B_ALB + 3] = b.albedo
        if b.roof_texture is not None:
            t = np.asarray(b.roof_texture, np.float32)
            if t.ndim != 2 or t.shape[0] != t.shape[1]:
                raise RendererError(f"body {k}: roof_texture must be square (T, T), got {t.shape}")
            # resample to the common size by nearest texel, which keeps module edges sharp
            idx = (np.arange(size) * t.shape[0]) // size
            tex[k] = t[np.ix_(idx, idx)]
            rows[k, rm.B_TEXHALF] = b.roof_texture_half_m
    return rows, tex


def _coprime_stride(n: int) -> int:
    stride = max(1, int(n * 0.382))
    while math.gcd(stride, n) != 1:
        stride += 1
    return stride


def render_hits(world: World | RenderWorld, camera: PinholeCamera, T_world_cam: np.ndarray,
                scene: Scene = Scene(), seed: int = 0, *, max_subsamples: int = 2,
                footprint_blur: float = 0.408, max_anisotropy: int = 16) -> Hits:
    """Trace one image: per-pixel hit distance, kind and point of the centre ray, and radiance.

    ``T_world_cam`` (4, 4) is the optical frame's pose in ENU. ``seed`` drives the sub-pixel
    jitter only (leaf voxels come from ``World.seed``); the same inputs give identical arrays.
    ``footprint_blur`` is the texture filter's standard deviation per pixel footprint (1/sqrt(6):
    pixel box convolved with an equal box for optics and demosaicing, MTF sinc²);
    ``max_anisotropy`` caps the taps along a slanted footprint.
    """
    rw = world if isinstance(world, RenderWorld) else prepare_world(world, scene.lighting)
    if rw.lighting != scene.lighting:
        raise RendererError("the RenderWorld was prepared under another lighting than scene's")
    T = np.asarray(T_world_cam, dtype=np.float64)
    if T.shape != (4, 4):
        raise RendererError(f"T_world_cam must be (4, 4), got {T.shape}")
    w = rw.world
    light = scene.lighting
    prm = np.zeros(rm.N_PRM)
    prm[[rm.P_X0, rm.P_Y0, rm.P_RES, rm.P_VOX]] = (*w.origin_xy_m, w.resolution_m, rw.leaf_voxel_m)
    prm[[rm.P_ZMIN, rm.P_ZMAX]] = rw.z_range_m
    prm[rm.P_SUN:rm.P_SUN + 3] = light.sun_direction()
    prm[[rm.P_ESUN, rm.P_ESKY]] = light.sun_irradiance, light.sky_irradiance
    prm[rm.P_SKYRGB:rm.P_SKYRGB + 3] = light.sky_radiance_rgb
    prm[[rm.P_BLUR, rm.P_ANISO, rm.P_LSEED]] = footprint_blur, max(1, max_anisotropy), w.seed
    boxes, box_tex = _pack_boxes(tuple(scene.bodies))
    M = np.ascontiguousarray(T[:3, :3] @ np.linalg.inv(camera.K))
    o = np.ascontiguousarray(T[:3, 3])
    shape = (camera.height, camera.width)
    out_rgb = np.empty(shape + (3,), np.float32)
    out_t = np.empty(shape, np.float32)
    out_kind = np.empty(shape, np.uint8)
    out_xyz = np.empty(shape + (3,), np.float32)
    rm.render_image(M, o, _coprime_stride(camera.height), int(seed), int(max_subsamples),
                    rw.height, rw.canopy_top, rw.leaf_probability, rw.leaf_area_density,
                    rw.canopy_albedo, rw.top_levels, rw.ground_levels, rw.leafy_levels,
                    *rw.level_layout, *rw.radiance_pyramid,
                    boxes, box_tex, prm, out_rgb, out_t, out_kind, out_xyz)
    return Hits(out_t, out_kind, out_xyz, out_rgb)


def render(world: World | RenderWorld, camera: PinholeCamera, T_world_cam: np.ndarray,
           scene: Scene = Scene(), seed: int = 0, **quality: float) -> np.ndarray:
    """(H, W, 3) float32 linear RGB radiance seen by ``camera`` at pose ``T_world_cam`` (4, 4).

    Feed it to ``uavterrain.sim.render.camera.apply_sensor`` for exposure, noise and 8-bit sRGB.
    """
    return render_hits(world, camera, T_world_cam, scene, seed, **quality).radiance
