"""The renderer against closed-form camera maths and canopy physics, never against itself.

Every world here is built by hand from ``flat_world``-style rasters (stripes, squares, a uniform
canopy, a box), so each expected value follows from the pinhole model, Beer-Lambert or OpenCV.
"""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np
import pytest
from scipy import ndimage

from uavterrain.core.geometry import (
    pixel_rays,
    project_points,
    rotation_from_rpy,
    se3_inverse,
    transform_points,
)
from uavterrain.sim.render import camera as cam
from uavterrain.sim.render import renderer as rnd
from uavterrain.sim.render.renderer import HitKind
from uavterrain.sim.world.world import World, flat_world

G = 0.5


def strip_world(x_min: float, x_len: float, y_len: float, res: float, albedo: float = 0.3) -> World:
    """A flat bare rectangle, x in [x_min, x_min + x_len], y centred on 0."""
    nx, ny = int(round(x_len / res)) + 1, int(round(y_len / res)) + 1
    z = np.zeros((ny, nx), np.float32)
    return World(site="strip", resolution_m=res, origin_xy_m=(x_min, -(ny - 1) * res / 2),
                 height_m=z.copy(), hidden_relief_m=z.copy(), material=np.zeros((ny, nx), np.uint8),
                 crr=z + 0.02, damping_scale=z + 1, canopy_height_m=z.copy(),
                 leaf_area_density=z.copy(), albedo=np.full((ny, nx, 3), albedo, np.float32),
                 canopy_albedo=np.full((ny, nx, 3), 0.1, np.float32))


def grid_x(world: World) -> np.ndarray:
    return world.origin_xy_m[0] + np.arange(world.shape[1]) * world.resolution_m


def grid_y(world: World) -> np.ndarray:
    return world.origin_xy_m[1] + np.arange(world.shape[0]) * world.resolution_m


def zed_pose(height_m: float = 0.8, pitch_rad: float = 0.0, yaw_rad: float = 0.0) -> np.ndarray:
    return cam.camera_pose(cam.body_pose((0.0, 0.0, 0.0), (0.0, 0.0, yaw_rad)),
                           cam.mount_transform((0.0, 0.0, height_m), (0.0, pitch_rad, 0.0)))


def sample_image(image: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Bilinear samples of a 2-D image at (N, 2) pixel points (u, v)."""
    maps = pts.astype(np.float32)[None]
    return cv2.remap(image, maps[..., 0], maps[..., 1], cv2.INTER_LINEAR)[0]


def crossing(profile: np.ndarray, level: float) -> float:
    """Sub-pixel index where a monotone-ish profile first crosses ``level`` (linear)."""
    s = np.sign(profile - level)
    k = np.flatnonzero(s[:-1] != s[1:])[0]
    return k + (level - profile[k]) / (profile[k + 1] - profile[k])


# -- pinhole geometry ------------------------------------------------------------------------

def bright_square_world(half_m: float, res: float = 0.01) -> World:
    w = flat_world(12.0, res)
    x, y = grid_x(w), grid_y(w)
    # samples strictly inside; the bilinear edge (50 % level) then lies at +-half_m exactly
    inside = (np.abs(y)[:, None] < half_m) & (np.abs(x)[None, :] < half_m)
    w.albedo[:] = np.where(inside, 0.8, 0.05)[..., None]
    return w


@pytest.mark.parametrize("camera_name", ["zed", "mavic"])
def test_square_corners_land_where_the_pinhole_predicts(camera_name: str) -> None:
    half = 0.405  # edges half-way between samples of a 1 cm raster
    w = bright_square_world(half)
    if camera_name == "zed":
        camera = cam.zed_x_left(4)
        T = cam.camera_pose(cam.body_pose((-2.0, 0.3, 0.0), (0.0, 0.0, 0.1)),
                            cam.mount_transform((0.0, 0.0, 0.8), (0.0, 0.25, 0.0)))
    else:
        camera = cam.mavic_3e(4)
        T = cam.nadir_pose((0.7, -0.4, 10.0), 0.2, tilt_rad=(0.02, -0.03))
    rad = rnd.render(w, camera, T)[..., 1]
    level = 0.5 * (np.percentile(rad, 99.5) + np.percentile(rad, 0.5))
    corners = np.array([[half, half, 0], [-half, half, 0], [-half, -half, 0], [half, -half, 0]])
    uv = project_points(camera.K, se3_inverse(T), corners)
    errors = []
    for a, b in zip(uv, np.roll(uv, -1, axis=0)):
        # sample the edge a-b at interior points; measure the 50 % crossing along its normal
        normal = np.array([-(b - a)[1], (b - a)[0]]) / np.linalg.norm(b - a)
        for s in (0.3, 0.5, 0.7):
            p = a + s * (b - a)
            offsets = np.linspace(-6, 6, 121)
            pts = p + offsets[:, None] * normal
            prof = sample_image(rad, pts)
            errors.append(np.interp(crossing(prof, level), np.arange(121), offsets))
    # the brief asks for +-0.5 px; the filtered edges are good to ~0.2 px, so a half-pixel
    # convention slip (0.3 px and up) fails here
    assert np.max(np.abs(errors)) < 0.3, errors


def test_box_roof_edges_land_where_the_pinhole_predicts() -> None:
    # a 3-D point off the ground: the roof of a bright box, seen from the drone
    w = flat_world(12.0, 0.02, albedo=0.05)
    T_box = cam.body_pose((0.4, 0.2, 0.0), (0.0, 0.0, 0.3))
    box = rnd.Box(T_box, (-0.76, -0.69, 0.0), (0.76, 0.69, 0.83), albedo=(0.8, 0.8, 0.8))
    camera = cam.mavic_3e(4)
    T = cam.nadir_pose((0.0, 0.0, 10.0), 0.0)
    hits = rnd.render_hits(w, camera, T, rnd.Scene(bodies=(box,)))
    rad = hits.radiance[..., 1]
    level = 0.5 * (rad[hits.kind == HitKind.BODY].max() + rad[hits.kind == HitKind.GROUND].mean())
    roof = np.array([[0.76, 0.69, 0.83], [-0.76, 0.69, 0.83], [-0.76, -0.69, 0.83],
                     [0.76, -0.69, 0.83], [0.0, 0.0, 0.0]])
    uv = project_points(camera.K, se3_inverse(T), transform_points(T_box, roof))
    errors = []
    for k in range(4):
        a, b = uv[k], uv[(k + 1) % 4]
        outward = np.array([(b - a)[1], -(b - a)[0]]) / np.linalg.norm(b - a)
        if np.dot(outward, a - uv[4]) < 0:
            outward = -outward
        for s in (0.25, 0.5, 0.75):
            pts = a + s * (b - a) + np.linspace(-5, 5, 101)[:, None] * outward
            prof = sample_image(rad, pts)
            errors.append(np.interp(crossing(prof, level), np.arange(101), np.linspace(-5, 5, 101)))
    # the roof is 9 % nearer than the ground: a ground-plane model would miss by ~6 px here;
    # the supersampled silhouette is noisy to ~1/4 px, its mean along each edge is not
    assert np.max(np.abs(errors)) < 0.5, errors
    assert np.max(np.abs(np.mean(np.reshape(errors, (4, 3)), axis=1))) < 0.25, errors


def test_drone_gsd_on_flat_ground_is_altitude_over_focal() -> None:
    period_m, altitude_m = 0.2, 10.0
    w = flat_world(16.0, 0.01)
    x = grid_x(w)
    w.albedo[:] = np.where(np.floor(x / (period_m / 2) + 1e-6) % 2 == 0, 0.6, 0.1)[None, :, None]
    camera = cam.mavic_3e(4)
    rad = rnd.render(w, camera, cam.nadir_pose((0.013, 0.0, altitude_m), np.pi / 2))
    # yaw pi/2: image right = east, so the stripes vary along image rows
    row = rad[200:340, :, 1].mean(axis=0)
    level = 0.5 * (row.max() + row.min())
    s = np.sign(row - level)
    k = np.flatnonzero(s[:-1] != s[1:])
    edges = k + (level - row[k]) / (row[k + 1] - row[k])
    period_px = 2.0 * np.polyfit(np.arange(len(edges)), edges, 1)[0]
    gsd = period_m / period_px
    assert gsd == pytest.approx(altitude_m / camera.focal_px, rel=0.02)
    # and the closed form of docs/simulator.md: 3.66 mm x s at 10 m
    assert gsd == pytest.approx(3.66e-3 * 4, rel=0.02)


def test_ground_pixel_footprint_grows_as_the_pinhole_predicts() -> None:
    # level camera h above flat ground: a row at distance d spans d² / (h f) along the ground
    h = 0.8
    w = strip_world(-0.5, 14.0, 3.0, 0.02)
    camera = cam.zed_x_left(4)
    hits = rnd.render_hits(w, camera, zed_pose(h))
    x = hits.point_m[:, camera.width // 2, 0].astype(np.float64)
    rows = np.arange(camera.height)
    for d in (1.0, 2.0, 5.0, 10.0):
        v = int(np.nanargmin(np.abs(x - d)))
        along = 0.5 * abs(x[v - 1] - x[v + 1])
        d_v = x[v]
        assert along == pytest.approx(d_v ** 2 / (h * camera.focal_px), rel=0.10), (d, rows[v])
    # the full-resolution camera: 1.69 mm at 1 m, 16.9 cm at 10 m (docs/simulator.md)
    assert 1.0 / (h * 741.6) == pytest.approx(1.69e-3, rel=0.01)


def test_two_intrinsics_from_one_pose_are_related_by_k2_k1_inverse() -> None:
    rng = np.random.default_rng(3)
    w = strip_world(-1.0, 16.0, 10.0, 0.02)
    tone = ndimage.gaussian_filter(rng.standard_normal(w.shape), 6.0)
    w.albedo[:] = (0.3 + 0.12 * tone / tone.std())[..., None]
    T = zed_pose(0.8, 0.3)
    c1 = cam.zed_x_left(4)
    K2 = np.array([[260.0, 0, 230.0], [0, 255.0, 160.0], [0, 0, 1]])
    c2 = cam.PinholeCamera(400, 300, K2, "other")
    rw = rnd.prepare_world(w)
    img1, img2 = rnd.render(rw, c1, T), rnd.render(rw, c2, T)
    H = c2.K @ np.linalg.inv(c1.K)

    def warp(Hm: np.ndarray) -> np.ndarray:
        return cv2.warpPerspective(img1, Hm, (c2.width, c2.height), flags=cv2.INTER_LINEAR,
                                   borderValue=(-1, -1, -1))

    valid = np.all(warp(H) >= 0, axis=-1)
    valid = ndimage.binary_erosion(valid, iterations=3)
    err = np.abs(warp(H) - img2)[valid].mean() / img2[valid].mean()
    shifted = np.array([[1, 0, 2.0], [0, 1, 0], [0, 0, 1]]) @ H
    err_shift = np.abs(warp(shifted) - img2)[valid].mean() / img2[valid].mean()
    assert valid.mean() > 0.5
    assert err < 0.02
    assert err_shift > 2 * err  # a 2 px error in the homography would be seen


# -- footprint integration ---------------------------------------------------------------------

def _stripe_contrast(axis: int, period_m: float, distances: list[float]) -> dict[float, tuple]:
    """Fundamental amplitude (relative to the near field) and residual along a level camera."""
    res = 0.01
    w = strip_world(-0.5, 12.0, 3.0, res)
    c = grid_x(w) if axis == 0 else grid_y(w)
    pattern = np.where(np.floor(c / (period_m / 2) + 1e-6) % 2 == 0, 0.5, 0.1)
    w.albedo[:] = (pattern[None, :] if axis == 0 else pattern[:, None])[..., None]
    camera = cam.zed_x_left(4)
    hits = rnd.render_hits(w, camera, zed_pose(0.8))
    rad, X, Y = hits.radiance[..., 1], hits.point_m[..., 0], hits.point_m[..., 1]
    f = camera.focal_px
    out = {}
    for d in distances:
        if axis == 0:   # stripes across the view: the footprint along the range matters
            foot = d * d / (0.8 * f)
            sel = (np.abs(X - d) < max(2 * period_m, 1.5 * foot)) & (np.abs(Y) < 0.3)
            coord = X[sel]
        else:           # stripes along the view: the lateral footprint matters
            foot = d / f
            sel = (np.abs(X - d) < 0.5 * d * d / (0.8 * f) + 0.005) & (np.abs(Y) < 0.6)
            coord = Y[sel]
        A = np.column_stack([np.cos(2 * np.pi * coord / period_m),
                             np.sin(2 * np.pi * coord / period_m), np.ones_like(coord)])
        coef, *_ = np.linalg.lstsq(A, rad[sel], rcond=None)
        out[d] = (np.hypot(coef[0], coef[1]), coef[2], np.std(rad[sel] - A @ coef), foot)
    return out


def test_fine_stripes_fade_with_distance_as_the_footprint_predicts() -> None:
    P = 0.04
    res = _stripe_contrast(0, P, [1.0, 1.5, 2.0, 2.5])
    # the albedo square wave's fundamental (4/pi x 0.2) lit like the mean (0.3 albedo)
    a_full = 4 / np.pi * 0.2 / 0.3 * res[1.0][1]
    contrast = []
    for d, (amp, _mean, _resid, foot) in res.items():
        expected = np.sinc(foot / P) ** 2   # pixel box (x) equal blur: MTF sinc²
        assert amp / a_full == pytest.approx(expected, abs=0.1), (d, amp / a_full, expected)
        contrast.append(amp / a_full)
    assert np.all(np.diff(contrast) < 0)
    # at 2.5 m one pixel spans the period (F/P = 1.05): the stripes are gone
    assert contrast[-1] < 0.06


def test_no_aliasing_beats_where_stripes_are_finer_than_a_pixel() -> None:
    # far field of the ground camera, stripes of 4 cm: every pixel spans several periods
    P = 0.04
    w = strip_world(-0.5, 14.0, 4.0, 0.01)
    w.albedo[:] = np.where(np.floor(grid_x(w) / (P / 2) + 1e-6) % 2 == 0, 0.5, 0.1)[None, :, None]
    camera = cam.zed_x_left(4)
    hits = rnd.render_hits(w, camera, zed_pose(0.8))
    rad = hits.radiance[..., 1]
    X = hits.point_m[..., 0]
    # from 2.8 m on a pixel spans more than 1.3 periods along the range (F = d² / (h f))
    band = (X > 2.8) & (X < 12.0) & (np.abs(hits.point_m[..., 1]) < 1.0)
    profile = np.array([rad[r][band[r]].mean() for r in range(camera.height) if band[r].sum() > 20])
    # a point-sampled render of the same rows swings between 0.1 and 0.5 x light (beats)
    # what remains is the sinc² kernel's side lobe near 2.8 m (F/P = 1.2): about 1 %
    assert profile.std() / profile.mean() < 0.015
    assert np.abs(profile / profile.mean() - 1).max() < 0.04
    # and the filter keeps the mean: albedo 0.3 under sun + sky on flat ground, over pi
    light = rnd.Lighting()
    irradiance = light.sun_irradiance * light.sun_direction()[2] + light.sky_irradiance
    assert profile.mean() == pytest.approx(0.3 * irradiance / np.pi, rel=0.01)


def test_filtering_is_anisotropic_stripes_along_the_view_stay_sharp() -> None:
    P = 0.04
    across = _stripe_contrast(0, P, [3.0])[3.0]
    along = _stripe_contrast(1, P, [1.0, 3.0])
    # at 3 m the range footprint (6 cm) exceeds the period, the lateral one (1.6 cm) does not
    assert across[0] / across[1] < 0.03
    assert along[3.0][0] / along[1.0][0] > 0.45


# -- vegetation ----------------------------------------------------------------------------------

def canopy_world(size_m: float, height_m: float, lai: float, res: float = 0.015,
                 seed: int = 5) -> World:
    w = flat_world(size_m, res)
    w.canopy_height_m[:] = height_m
    w.leaf_area_density[:] = lai / height_m
    w.canopy_albedo[:] = (0.08, 0.18, 0.05)
    w.seed = seed
    return w


def test_nadir_gap_fraction_matches_beer_lambert() -> None:
    lai = 2.0
    w = canopy_world(8.0, 0.5, lai)
    camera = cam.mavic_3e(4)
    hits = rnd.render_hits(w, camera, cam.nadir_pose((0.0, 0.0, 10.0), 0.0))
    r = np.hypot(*np.mgrid[0:camera.height, 0:camera.width][::-1]
                 - camera.K[[0, 1], 2][:, None, None])
    central = r < camera.focal_px * np.tan(np.radians(4.0))
    gap = np.mean(hits.kind[central] == HitKind.GROUND)
    assert gap == pytest.approx(np.exp(-G * lai), rel=0.15)
    assert np.all(np.isin(hits.kind[central], [HitKind.GROUND, HitKind.LEAF]))


def visible_ground_by_distance(distances: list[float], lai: float = 2.0, canopy_m: float = 0.5,
                               seeds: tuple[int, ...] = (11, 12, 13)
                               ) -> dict[float, tuple[float, float]]:
    """Ground camera 0.8 m high over a uniform canopy: per ground distance d (±5 %), the rendered
    visible-ground fraction (over several leaf seeds) and Beer-Lambert ``exp(-G·LAI/cos θ)``
    averaged over the same rays."""
    w = canopy_world(26.0, canopy_m, lai, res=0.02)
    rw = rnd.prepare_world(w)
    camera = cam.zed_x_left(4)
    T = zed_pose(0.8, 0.15)
    kinds = []
    for seed in seeds:
        w.seed = seed   # the leaf voxels are drawn at render time: no need to re-prepare
        kinds.append(rnd.render_hits(rw, camera, T).kind)
    rays = np.moveaxis(pixel_rays(camera.K, camera.width, camera.height) @ T[:3, :3].T, -1, 0)
    with np.errstate(divide="ignore"):
        s = -0.8 / rays[2]
    ground_d = np.where(s > 0, np.hypot(s * rays[0], s * rays[1]), np.inf)
    tau = G * lai / np.abs(rays[2])                 # slant optical depth through the slab
    out = {}
    for d in distances:
        sel = np.abs(ground_d - d) < 0.05 * d
        out[d] = (float(np.mean([np.mean(k[sel] == HitKind.GROUND) for k in kinds])),
                  float(np.mean(np.exp(-tau[sel]))))
    return out


def test_ground_camera_sees_less_ground_with_distance_through_grass() -> None:
    nadir = np.exp(-G * 2.0)
    res = visible_ground_by_distance([1.0, 2.0, 5.0, 10.0])
    frac = {d: v[0] for d, v in res.items()}
    assert frac[1.0] > frac[2.0] > frac[5.0] >= frac[10.0]
    assert frac[2.0] < 0.5 * nadir          # far below the nadir fraction from 2 m on
    assert frac[5.0] < 0.01 and frac[10.0] < 0.002
    # the oblique gap follows Beer-Lambert along the slant path (docs/simulator.md: ~7 % at 2 m)
    for d in (1.0, 2.0):
        assert frac[d] == pytest.approx(res[d][1], rel=0.15), (d, res[d])


def test_vegetation_is_hit_from_the_side() -> None:
    # a 1 m tall hedge: a level camera 0.5 m above the ground must see leaves, not the ground
    w = strip_world(-0.5, 10.0, 4.0, 0.02)
    x = grid_x(w)
    hedge = (x > 3.0) & (x < 4.0)
    w.canopy_height_m[:, hedge] = 1.0
    w.leaf_area_density[:, hedge] = 6.0
    camera = cam.zed_x_left(8)
    hits = rnd.render_hits(w, camera, zed_pose(0.5))
    h, w3 = camera.height // 2, camera.width // 3
    centre = hits.kind[h - 3: h + 3, w3: 2 * w3]
    assert np.mean(centre == HitKind.LEAF) > 0.95
    pts = hits.point_m[camera.height // 2, camera.width // 2]
    assert 3.0 <= pts[0] <= 4.0


# -- the robot, its marker, and which camera sees it ---------------------------------------------

def test_drone_sees_the_robot_and_the_ground_camera_does_not() -> None:
    w = flat_world(14.0, 0.02)
    T_base = cam.body_pose((0.0, 0.0, 0.0), (0.0, 0.0, 0.4))
    scene = rnd.Scene(bodies=(rnd.robot_box(T_base),))
    rw = rnd.prepare_world(w)
    T_zed = cam.camera_pose(T_base, cam.mount_transform(cam.ZED_X_MOUNT_XYZ_M))
    zed = rnd.render_hits(rw, cam.zed_x_left(4), T_zed, scene)
    drone = rnd.render_hits(rw, cam.mavic_3e(4), cam.nadir_pose((0.0, 0.0, 10.0), 0.4), scene)
    assert not np.any(zed.kind == HitKind.BODY)
    roof_px = (1.52 * 1.38) * (cam.mavic_3e(4).focal_px / (10.0 - 0.83)) ** 2
    assert np.sum(drone.kind == HitKind.BODY) == pytest.approx(roof_px, rel=0.05)


def test_grass_taller_than_the_robot_is_pushed_aside_by_its_body() -> None:
    # 1.2 m grass over a 0.83 m robot: the body displaces the plants in its footprint, so the drone
    # sees the whole roof, while the grass around it still stands
    w = canopy_world(14.0, 1.2, 3.0)
    T_base = cam.body_pose((0.0, 0.0, 0.0), (0.0, 0.0, 0.4))
    scene = rnd.Scene(bodies=(rnd.robot_box(T_base),))
    drone = rnd.render_hits(w, cam.mavic_3e(4), cam.nadir_pose((0.0, 0.0, 10.0), 0.4), scene)
    roof_px = (1.52 * 1.38) * (cam.mavic_3e(4).focal_px / (10.0 - 0.83)) ** 2
    assert np.sum(drone.kind == HitKind.BODY) == pytest.approx(roof_px, rel=0.05)
    around = np.hypot(drone.point_m[..., 0], drone.point_m[..., 1])
    ring = (around > 1.5) & (around < 3.0)
    assert np.mean(drone.kind[ring] == HitKind.LEAF) > 0.5


def test_aruco_marker_is_detected_from_ten_metres() -> None:
    rng = np.random.default_rng(0)
    w = flat_world(16.0, 0.015)
    tone = ndimage.gaussian_filter(rng.standard_normal(w.shape), 2.0)
    w.albedo[:] = np.clip(0.25 + 0.1 * tone / tone.std(), 0.02, 0.9)[..., None] * [1.0, 0.9, 0.75]
    rw = rnd.prepare_world(w)
    camera = cam.mavic_3e(4)
    detector = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50),
                                       cv2.aruco.DetectorParameters())
    n, found, corner_err = 20, 0, []
    for k in range(n):
        yaw_robot = rng.uniform(-np.pi, np.pi)
        T_base = cam.body_pose((*rng.uniform(-0.5, 0.5, 2), 0.0), (0, 0, yaw_robot))
        drone_xyz = (rng.uniform(-1.5, 1.5), rng.uniform(-1.0, 1.0), 10.0 + rng.normal(0, 0.3))
        T = cam.nadir_pose(drone_xyz, yaw_robot + rng.uniform(-0.3, 0.3),
                           tilt_rad=tuple(rng.normal(0, 0.02, 2)))
        radiance = rnd.render(rw, camera, T, rnd.Scene(bodies=(rnd.robot_box(T_base),)), seed=k)
        image, _ = cam.apply_sensor(radiance, rng)
        image = cam.decode_jpeg(cam.encode_jpeg(image, 90))
        corners, ids, _ = detector.detectMarkers(cv2.cvtColor(image, cv2.COLOR_RGB2GRAY))
        if ids is None or 0 not in ids.ravel():
            continue
        found += 1
        # marker corners (OpenCV order: top-left, top-right, bottom-right, bottom-left of the
        # marker image; its top edge faces the robot's front) at the roof height
        s = 0.175
        local = np.array([[s, s, 0.83], [s, -s, 0.83], [-s, -s, 0.83], [-s, s, 0.83], ])
        expected = project_points(camera.K, se3_inverse(T), transform_points(T_base, local))
        got = corners[list(ids.ravel()).index(0)].reshape(4, 2)
        corner_err.append(np.abs(got - expected).max())
    assert found >= 0.95 * n
    # in order (so the marker is not mirrored or turned) and in place, to the detector's own
    # contour bias (corners ~0.5 px inside each edge: pixel centres of the border's dark pixels)
    assert np.median(corner_err) < 1.5


# -- sensor and determinism ----------------------------------------------------------------------

def test_same_seed_same_frames() -> None:
    w = canopy_world(6.0, 0.6, 3.0, seed=2)
    T_base = cam.body_pose((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    scene = rnd.Scene(bodies=(rnd.robot_box(T_base),))
    rw = rnd.prepare_world(w)
    T = cam.nadir_pose((0.2, 0.1, 6.0), 0.0)
    frames = [cam.apply_sensor(rnd.render(rw, cam.mavic_3e(8), T, scene, seed=1),
                               np.random.default_rng(7))[0] for _ in range(2)]
    np.testing.assert_array_equal(frames[0], frames[1])
    other = canopy_world(6.0, 0.6, 3.0, seed=3)
    assert not np.array_equal(rnd.render(other, cam.mavic_3e(8), T, scene, seed=1),
                              rnd.render(rw, cam.mavic_3e(8), T, scene, seed=1))


def test_sensor_auto_exposure_noise_and_jpeg() -> None:
    rng = np.random.default_rng(0)
    flat = np.full((60, 80, 3), 0.05, np.float32)
    img, gain = cam.apply_sensor(flat, rng)
    assert gain == pytest.approx(0.18 / 0.05)
    # 0.18 linear is sRGB ~118; shot noise of 0.18 x 8000 e- is ~1.2 % -> ~1 grey level
    assert img.mean() == pytest.approx(118, abs=1.5)
    assert 0.3 < img.astype(float).std() < 3.0
    back = cam.decode_jpeg(cam.encode_jpeg(img, 90))
    assert back.shape == img.shape and np.abs(back.astype(int) - img).mean() < 2


def test_renderer_has_no_camera_specific_branch() -> None:
    # a Mavic pinhole given the ZED's intrinsics renders exactly the ZED's image
    w = bright_square_world(0.405, 0.02)
    T = zed_pose(0.8, 0.2)
    zed = cam.zed_x_left(8)
    twin = cam.PinholeCamera(zed.width, zed.height, zed.K, "mavic_3e")
    np.testing.assert_array_equal(rnd.render(w, zed, T), rnd.render(w, twin, T))


def test_rotation_helpers_consistent_with_poses() -> None:
    T = cam.nadir_pose((1.0, 2.0, 10.0), 0.5)
    # optical axis straight down, image up along the yaw heading
    np.testing.assert_allclose(T[:3, 2], [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(-T[:3, 1], rotation_from_rpy(0, 0, 0.5) @ [1, 0, 0], atol=1e-12)


def test_camera_models_match_their_datasheets() -> None:
    zed, mavic = cam.zed_x_left(1), cam.mavic_3e(1)
    assert zed.fov_deg == pytest.approx((104.6, 77.9), abs=0.1)
    assert mavic.fov_deg[0] == pytest.approx(70.2, abs=0.1)
    z4, m4 = cam.zed_x_left(4), cam.mavic_3e(4)
    assert (z4.width, z4.height, m4.width, m4.height) == (480, 300, 960, 540)
    assert z4.focal_px == pytest.approx(185.4) and m4.focal_px == pytest.approx(683.0)
    # the image centre stays the optical axis at every scale: (W - 1) / 2
    assert (z4.K[0, 2], z4.K[1, 2], m4.K[0, 2], m4.K[1, 2]) == (239.5, 149.5, 479.5, 269.5)
    # the ZED sits ahead of the robot's front face, so no ray of its view can meet the box
    half_fov = np.radians(zed.fov_deg[0] / 2)
    assert cam.ZED_X_MOUNT_XYZ_M[0] > rnd.ROBOT_SIZE_M[0] / 2 and half_fov < np.pi / 2


@pytest.mark.slow
def test_paper_scale_frames_render_with_the_full_sensors() -> None:
    # the paper profile is not run here; one full-resolution frame per camera is (docs/simulator.md)
    rng = np.random.default_rng(1)
    w = flat_world(10.0, 0.005)
    tone = ndimage.gaussian_filter(rng.standard_normal(w.shape), 3.0)
    w.albedo[:] = np.clip(0.25 + 0.1 * tone / tone.std(), 0.02, 0.9)[..., None]
    rw = rnd.prepare_world(w)
    T_base = cam.body_pose((0.0, 0.0, 0.0), (0.0, 0.0, 0.3))
    scene = rnd.Scene(bodies=(rnd.robot_box(T_base),))
    drone = cam.mavic_3e(1)
    image, _ = cam.apply_sensor(rnd.render(rw, drone, cam.nadir_pose((0.2, 0.1, 10.0), 0.3),
                                           scene), rng)
    assert image.shape == (2160, 3840, 3)
    detector = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50),
                                       cv2.aruco.DetectorParameters())
    corners, ids, _ = detector.detectMarkers(cv2.cvtColor(image, cv2.COLOR_RGB2GRAY))
    assert ids is not None and 0 in ids.ravel()
    # marker side at full resolution: 0.35 m seen from 10 - 0.83 m with f = 2732 px
    side = np.linalg.norm(np.diff(corners[0].reshape(4, 2), axis=0), axis=1).mean()
    assert side == pytest.approx(0.35 * 2732.0 / (10.0 - 0.83), rel=0.03)
    zed = cam.zed_x_left(1)
    T_zed = cam.camera_pose(T_base, cam.mount_transform(cam.ZED_X_MOUNT_XYZ_M))
    assert rnd.render(rw, zed, T_zed, scene).shape == (1200, 1920, 3)


def test_with_albedo_bakes_what_a_fresh_preparation_bakes() -> None:
    """A board printed into the albedo: re-baking only the radiance gives the same pyramid, bit
    for bit, as preparing the painted world from scratch, and so the same frame."""
    lighting = rnd.Lighting(sun_elevation_deg=35.0, sun_azimuth_deg=60.0)
    world = canopy_world(4.0, 0.4, 2.0, seed=5)
    world.height_m[:] = (0.02 * np.sin(grid_x(world) / 0.3)).astype(np.float32)
    painted = replace(world, albedo=world.albedo.copy())
    painted.albedo[40:90, 60:120] = 0.8
    fresh = rnd.prepare_world(painted, lighting)
    rebaked = rnd.prepare_world(world, lighting).with_albedo(painted)
    assert rebaked.world is painted
    np.testing.assert_array_equal(rebaked.irradiance, fresh.irradiance)
    for a, b in zip(rebaked.radiance_pyramid, fresh.radiance_pyramid, strict=True):
        np.testing.assert_array_equal(a, b)
    T = cam.nadir_pose((1.0, 1.0, 3.0), 0.0)
    scene = rnd.Scene(lighting=lighting)
    np.testing.assert_array_equal(rnd.render(rebaked, cam.mavic_3e(8), T, scene, seed=1),
                                  rnd.render(fresh, cam.mavic_3e(8), T, scene, seed=1))


def test_with_albedo_refuses_a_world_with_other_geometry() -> None:
    world = canopy_world(4.0, 0.4, 2.0, seed=5)
    rw = rnd.prepare_world(world)
    raised = replace(world, height_m=world.height_m + np.float32(0.1))
    with pytest.raises(rnd.RendererError, match="height_m"):
        rw.with_albedo(raised)
    with pytest.raises(rnd.RendererError, match="raster"):
        rw.with_albedo(replace(world, origin_xy_m=(5.0, 5.0)))


@pytest.mark.parametrize("step", [2, 3])
def test_every_nth_pixel_projects_a_point_to_a_step_th_of_its_pixel(step: int) -> None:
    camera = cam.zed_x_left(4)
    sparse = cam.every_nth_pixel(camera, step)
    assert (sparse.width, sparse.height) == (-(-480 // step), -(-300 // step))
    points = np.array([[0.3, -0.2, 2.0], [-1.0, 0.4, 5.0], [0.0, 0.0, 1.0]])  # optical frame
    full = (camera.K @ points.T).T
    thin = (sparse.K @ points.T).T
    np.testing.assert_allclose(thin[:, :2] / thin[:, 2:], full[:, :2] / full[:, 2:] / step,
                               rtol=1e-12)
    # pixel 0 of the sparse grid is pixel 0 of the full one, pixel 1 is pixel `step`
    assert sparse.K[0, 2] * step == pytest.approx(camera.K[0, 2])
    with pytest.raises(cam.CameraError):
        cam.every_nth_pixel(camera, 0)
