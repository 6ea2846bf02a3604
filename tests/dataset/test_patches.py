"""Patch geometry on a flat, textured test world rendered by the simulator at known poses.

Truth is independent of the pipeline's own geometry: a patch centre's pixel is cast back to the
ground through the *true* camera pose (the simulator's pose composition, not our homographies),
and a patch's content is registered against the world's albedo sampled where the patch says it
lies. The BEV homography is checked against a closed form, the drone crop against rendered
frames of a robot at known poses, with the simulator's gimbal tilt.
"""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pandas as pd
import pytest
from scipy import ndimage

from uavterrain.dataset.patches import (
    PatchError,
    PatchesConfig,
    PatchStore,
    UgvConfig,
    map_points,
    patch_outline,
    patch_to_world,
    warp_patch,
    world_to_robot,
)
from uavterrain.dataset.pois import build_robot_track, make_pois
from uavterrain.dataset.uav import (
    body_outline_px,
    drone_ground_map,
    fit_marker,
    locate_marker,
    srgb_to_linear,
)
from uavterrain.dataset.uav import frame_views as uav_frame_views
from uavterrain.dataset.ugv import GroundCamera, RobotPose, ground_camera_transform, ground_to_image
from uavterrain.dataset.ugv import frame_views as ugv_frame_views
from uavterrain.sync import make_marker_detector

from warthog import ROBOT

SCALE = 4                       # the default profile's image scale
SPEED, HEADING = 1.5, 0.6       # m/s, rad: the test drive, one straight run
START = np.array([-9.0, -6.0])  # m ENU at t = 0
SECTION = {
    "pois": {"spacing_m": 0.30, "min_speed_mps": 1.0, "max_yaw_rate_radps": 0.03,
             "smoothing_s": 0.5, "guard_s": 1.0, "min_run_s": 1.0, "max_rtk_sigma_m": 0.10,
             "gyro_drift_radps": 0.002},
    "patch": {"size_m": 1.5, "size_px": 64, "max_supersample": 4},
    "ugv": {"max_distance_m": 10.0, "min_in_view": 0.5, "upcoming_only": True},
    "uav": {"scale_method": "corrected", "body_margin_m": 0.05, "max_covered": 0.0},
}
MARKER = {"upsample": 2}
CONFIG = PatchesConfig.from_params(SECTION, MARKER, ROBOT)


def _robot_at(t: float) -> np.ndarray:
    return START + SPEED * t * np.array([math.cos(HEADING), math.sin(HEADING)])


@pytest.fixture(scope="module")
def world():
    """A flat 30 m world whose albedo is smooth noise (blobs ~10 cm), and its renderer."""
    from uavterrain.sim.render.renderer import prepare_world
    from uavterrain.sim.world.world import flat_world

    w = flat_world(30.0, 0.015)
    noise = ndimage.gaussian_filter(np.random.default_rng(11).random(w.height_m.shape), 6)
    w.albedo[:] = (0.08 + 0.6 * (noise - noise.min()) / np.ptp(noise))[..., None]
    return w, prepare_world(w)


@pytest.fixture(scope="module")
def drive():
    """A 16 s straight run at 1.5 m/s (exact 5 Hz fixes), its robot track and POIs."""
    t = np.arange(-2.0, 16.0, 0.01)
    xy = np.array([_robot_at(s) for s in t])
    rtk = pd.DataFrame({"t": t[::20], "x": xy[::20, 0], "y": xy[::20, 1]})
    odom = pd.DataFrame({"t": t[::5], "v": SPEED, "omega": 0.0})
    imu = pd.DataFrame({"t": t, "wz": 0.0})
    track = build_robot_track(rtk, odom, imu, CONFIG.pois)
    return track, make_pois("flat", "test", track, CONFIG.pois)


def _render(rw, camera, T_world_cam, T_world_base, rng, seed: int) -> np.ndarray:
    """One sensor frame (exposure, noise, sRGB) through a JPEG at quality 90, as recorded."""
    from uavterrain.sim.render.camera import apply_sensor, decode_jpeg, encode_jpeg
    from uavterrain.sim.render.renderer import Scene, render, robot_box

    scene = Scene(bodies=(robot_box(T_world_base),), lighting=rw.lighting)
    image, _ = apply_sensor(render(rw, camera, T_world_cam, scene, seed=seed), rng)
    return decode_jpeg(encode_jpeg(image, 90))


def _ground_hit(T_world_cam: np.ndarray, K: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """(2,) ENU point where the true ray through pixel ``uv`` meets the ground z = 0."""
    ray = T_world_cam[:3, :3] @ np.linalg.solve(K, [uv[0], uv[1], 1.0])
    origin = T_world_cam[:3, 3]
    return (origin - origin[2] / ray[2] * ray)[:2]


def _content_shift_m(w, patch: np.ndarray, poi: pd.Series, gsd_m: float) -> tuple[float, float]:
    """(shift m, correlation): the patch registered onto the albedo where it claims to lie."""
    P, k = patch.shape[0], 4
    fine = (np.arange(P * k) + 0.5) / k - 0.5
    c, r = np.meshgrid(fine, fine)
    A = patch_to_world(poi["x"], poi["y"], poi["heading"], P * gsd_m, P)
    xy = np.column_stack([c.ravel(), r.ravel(), np.ones(c.size)]) @ A.T
    reference = ndimage.map_coordinates(w.albedo[..., 0], np.stack(w.xy_to_ij(xy[:, 0], xy[:, 1])),
                                        order=1)
    reference = cv2.resize(reference.reshape(P * k, P * k).astype(np.float32), (P, P),
                           interpolation=cv2.INTER_AREA)
    seen = srgb_to_linear(cv2.cvtColor(patch, cv2.COLOR_RGB2GRAY))
    a, b = (x - x.mean() for x in (reference, seen))
    window = cv2.createHanningWindow((P, P), cv2.CV_32F)
    (dx, dy), _ = cv2.phaseCorrelate(a.astype(np.float32), b.astype(np.float32), window)
    corr = float(np.sum(a * b) / np.sqrt(np.sum(a * a) * np.sum(b * b)))
    return math.hypot(dx, dy) * gsd_m, corr


# -- closed forms ------------------------------------------------------------------------------

def _closed_form_homography(K: np.ndarray, a: float, b: float, h: float,
                            theta: float) -> np.ndarray:
    """Ground (X fwd, Y left) -> pixels of a camera at (a, b, h), pitched down by theta, no roll.

    Optical coordinates of a ground point: x = -(Y - b), y = h cosθ - (X - a) sinθ,
    z = (X - a) cosθ + h sinθ.
    """
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    c, s = math.cos(theta), math.sin(theta)
    zc = -a * c + h * s
    return np.array([[cx * c, -fx, fx * b + cx * zc],
                     [-fy * s + cy * c, 0.0, fy * (h * c + a * s) + cy * zc],
                     [c, 0.0, zc]])


@pytest.mark.parametrize("robot_pitch", [0.0, 0.03, -0.02])
def test_bev_homography_matches_the_closed_form(robot_pitch: float) -> None:
    from uavterrain.sim.render.camera import mount_transform, zed_x_left

    K = zed_x_left(SCALE).K
    a, b, h, theta = 0.80, 0.06, 0.80, 0.035
    T_base_cam = mount_transform((a, b, h), (0.0, theta, 0.0))
    H = ground_to_image(K, ground_camera_transform(T_base_cam, 0.0, robot_pitch))
    # the robot pitching about base_link swings the camera: position and tilt both change
    ap = a * math.cos(robot_pitch) + h * math.sin(robot_pitch)
    hp = -a * math.sin(robot_pitch) + h * math.cos(robot_pitch)
    expected = _closed_form_homography(K, ap, b, hp, theta + robot_pitch)
    np.testing.assert_allclose(H / H[2, 0], expected / expected[2, 0], rtol=1e-9, atol=1e-9)
    # and its third row is the depth: positive ahead of the camera, negative behind it
    assert map_points(H, np.array([[3.0, 0.0]]))[1][0] > 0
    assert map_points(H, np.array([[0.0, 0.0]]))[1][0] < 0


def test_patch_frame_conventions() -> None:
    A = patch_to_world(2.0, -1.0, 0.3, 1.5, 64)
    centre = A @ [31.5, 31.5, 1.0]
    np.testing.assert_allclose(centre[:2], [2.0, -1.0], atol=1e-12)
    up = A @ [31.5, -0.5, 1.0] - centre            # top edge: 0.75 m along the heading
    right = A @ [63.5, 31.5, 1.0] - centre         # right edge: 0.75 m to the right
    np.testing.assert_allclose(up[:2], 0.75 * np.array([math.cos(0.3), math.sin(0.3)]))
    np.testing.assert_allclose(right[:2], 0.75 * np.array([math.sin(0.3), -math.cos(0.3)]))
    R = world_to_robot(2.0, -1.0, 0.3)
    np.testing.assert_allclose((R @ A @ [31.5, -0.5, 1.0])[:2], [0.75, 0.0], atol=1e-12)


def test_warp_averages_blocks_onto_pixel_centres() -> None:
    """A linear ramp warped at any supersampling gives the same pixel-centre values."""
    ramp = np.tile(np.arange(400, dtype=np.float32)[None, :, None], (300, 1, 3))
    H = np.array([[2.5, 0.0, 40.0], [0.0, 2.5, 30.0], [0.0, 0.0, 1.0]])  # 2.5 px per patch px
    for k in (1, 2, 3, 4):
        out = warp_patch(ramp, H, 32, k)
        np.testing.assert_allclose(out[0, :, 0], 40 + 2.5 * np.arange(32), atol=1e-3)


# -- ground camera on the rendered flat world --------------------------------------------------

@pytest.fixture(scope="module")
def ugv_views(world, drive):
    from uavterrain.sim.record.capture import GroundCameraMount
    from uavterrain.sim.render.camera import body_pose, camera_pose, zed_x_left

    _, rw = world
    track, pois = drive
    camera = zed_x_left(SCALE)
    T_base_cam = GroundCameraMount().transform()
    ground = GroundCamera(camera.K, camera.width, camera.height, T_base_cam)
    rng = np.random.default_rng(5)
    views = []
    for k, t in enumerate((0.0, 1.0, 2.0, 3.0, 4.0)):
        roll, pitch = rng.uniform(-0.025, 0.025, 2)   # rocking about base_link, flat ground
        x, y = _robot_at(t)
        T_world_base = body_pose((x, y, 0.0), (roll, pitch, HEADING))
        T_world_cam = camera_pose(T_world_base, T_base_cam)
        image = _render(rw, camera, T_world_cam, T_world_base, rng, k)
        (ex, ey), heading = track.position_at(t)[0], float(track.heading_at(t)[0])
        pose = RobotPose(float(ex), float(ey), heading, roll, pitch, t)
        for cut, fields in ugv_frame_views(image, ground, pose, pois, CONFIG.patch, CONFIG.ugv):
            views.append((cut, fields, T_world_cam, pose, ground))
    return views, camera.K


def test_ugv_patch_centres_within_2_cm_up_to_5_m(ugv_views, drive) -> None:
    views, K = ugv_views
    pois = drive[1].set_index("poi_id")
    errors = [np.hypot(*(_ground_hit(T, K, np.array([f["u_px"], f["v_px"]]))
                         - pois.loc[f["poi_id"], ["x", "y"]].to_numpy(float)))
              for _, f, T, _, _ in views if f["distance_m"] <= 5.0 and np.isfinite(f["u_px"])]
    assert len(errors) >= 40
    assert np.mean(np.asarray(errors) <= 0.02) >= 0.95, np.percentile(errors, [50, 95])


def test_ugv_patch_scale_within_1_percent(ugv_views, drive) -> None:
    """The patch's outline, mapped into the image by the pipeline's homography and cast back by
    the true camera, spans 1.5 m on each side."""
    views, K = ugv_views
    pois = drive[1].set_index("poi_id")
    P, sides = CONFIG.patch.size_px, []
    for _, f, T, pose, ground in views:
        if f["distance_m"] > 5.0 or f["in_view"] < 1.0:
            continue
        poi = pois.loc[f["poi_id"]]
        H = (ground_to_image(K, ground_camera_transform(ground.T_base_cam, pose.roll_rad,
                                                        pose.pitch_rad))
             @ world_to_robot(pose.x_m, pose.y_m, pose.heading_rad)
             @ patch_to_world(poi["x"], poi["y"], poi["heading"], CONFIG.patch.size_m, P))
        corners = np.array([_ground_hit(T, K, uv) for uv in map_points(H, patch_outline(P))[0]])
        sides.extend(np.linalg.norm(np.roll(corners, -1, axis=0) - corners, axis=1))
    assert len(sides) >= 80
    np.testing.assert_allclose(sides, CONFIG.patch.size_m, rtol=0.01)


def test_ugv_patch_content_registers_on_the_world(ugv_views, world, drive) -> None:
    w, _ = world
    views, _ = ugv_views
    pois = drive[1].set_index("poi_id")
    shifts, corrs = [], []
    for cut, f, *_ in views:
        if f["distance_m"] <= 5.0 and f["in_view"] == 1.0:
            s, c = _content_shift_m(w, cut, pois.loc[f["poi_id"]], CONFIG.patch.gsd_m)
            shifts.append(s), corrs.append(c)
    assert len(shifts) >= 30
    assert np.median(corrs) > 0.5, np.median(corrs)
    assert np.mean(np.asarray(shifts) <= 0.02) >= 0.9, np.percentile(shifts, [50, 90])


def test_ugv_views_carry_distance_and_quality(ugv_views) -> None:
    views, _ = ugv_views
    fields = pd.DataFrame([f for _, f, *_ in views])
    assert fields["distance_m"].between(0.0, CONFIG.ugv.max_distance_m).all()
    assert all(cut.shape == (64, 64, 3) and cut.dtype == np.uint8 for cut, *_ in views)
    assert fields["in_view"].between(CONFIG.ugv.min_in_view, 1.0).all()
    # a ground pixel's footprint along the line of sight grows about as d² / h
    near = fields[fields["distance_m"].between(1.9, 2.1)]["footprint_long_m"].median()
    far = fields[fields["distance_m"].between(7.9, 8.1)]["footprint_long_m"].median()
    assert 10 < far / near < 20
    assert {"u_px", "v_px", "supersample", "dt_poi_s", "roll_rad", "pitch_rad"} <= set(fields)


# -- drone on the rendered flat world ----------------------------------------------------------

def _uav_scene(world, drive, tilt_sigma_deg: float, seed: int):
    """Drone frames over the robot at six instants of the run: the drone trails it by ~1 m, at
    ~10 m, turned at random; the gimbal's residual tilt drawn with ``tilt_sigma_deg``."""
    from uavterrain.sim.render.camera import body_pose, mavic_3e, nadir_pose

    _, rw = world
    track, pois = drive
    camera = mavic_3e(SCALE)
    rng = np.random.default_rng(seed)
    detector = make_marker_detector(ROBOT["marker"]["dictionary"])
    views, frames = [], []
    for k, t in enumerate((1.0, 3.0, 5.0, 7.0, 9.0, 11.0)):
        x, y = _robot_at(t)
        T_world_base = body_pose((x, y, 0.0), (0.0, 0.0, HEADING))
        lag = rng.normal(0.0, 1.0, 2)
        tilt = tuple(rng.normal(0.0, math.radians(tilt_sigma_deg), 2))
        T_world_cam = nadir_pose((x + lag[0], y + lag[1], 10.0 + rng.normal(0, 0.15)),
                                 rng.uniform(-math.pi, math.pi), tilt)
        image = _render(rw, camera, T_world_cam, T_world_base, rng, 100 + k)
        fix = locate_marker(cv2.cvtColor(image, cv2.COLOR_RGB2GRAY), detector, CONFIG.uav)
        assert fix is not None
        (ex, ey), heading = track.position_at(t)[0], float(track.heading_at(t)[0])
        counts: dict[str, int] = {}
        for cut, fields in uav_frame_views(image, fix, camera.K, float(ex), float(ey), heading,
                                           pois, CONFIG.patch, CONFIG.uav, counts):
            views.append((cut, fields, T_world_cam, (x, y)))
        frames.append((fix, T_world_cam, counts, (x, y)))
    return views, frames, camera.K


@pytest.fixture(scope="module")
def uav_views(world, drive):
    """A gimbal exactly at nadir: the paper's assumption (rectified images normal to the ground)."""
    return _uav_scene(world, drive, 0.0, 9)


@pytest.fixture(scope="module")
def uav_views_tilted(world, drive):
    """The simulator's residual gimbal tilt (σ = 0.4° per axis)."""
    return _uav_scene(world, drive, 0.4, 19)


def _uav_errors(views, pois: pd.DataFrame, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(error m, offset from the robot m) of each view's patch centre."""
    rows = []
    for _, f, T, robot in views:
        p = pois.loc[f["poi_id"], ["x", "y"]].to_numpy(float)
        rows.append((np.hypot(*(_ground_hit(T, K, np.array([f["u_px"], f["v_px"]])) - p)),
                     np.hypot(*(p - robot))))
    return tuple(np.array(rows).T)


def test_uav_patch_centres_within_2_cm_corrected(uav_views, drive) -> None:
    views, _, K = uav_views
    errors, offset = _uav_errors(views, drive[1].set_index("poi_id"), K)
    assert len(errors) >= 100 and offset.max() > 5.0
    assert np.mean(errors <= 0.02) >= 0.95, np.percentile(errors, [50, 95, 100])


def test_uav_gimbal_tilt_error_grows_with_the_distance_from_the_marker(uav_views_tilted,
                                                                       drive) -> None:
    """A residual gimbal tilt τ that the nadir model ignores moves the assumed nadir by H·τ
    (the height correction then misplaces the robot's ground point by h·τ) and bends the scale
    across the frame, so a POI r from the marker moves by about τ·r²/H more: 1.7 cm at 5 m for
    τ = 0.4°, H = 10 m. Bounded here by the nadir case's 1.5 cm plus three σ of that."""
    views, _, K = uav_views_tilted
    errors, offset = _uav_errors(views, drive[1].set_index("poi_id"), K)
    assert len(errors) >= 100
    bound = 0.015 + 3 * math.radians(0.4) * (0.83 + offset**2 / 10.0)
    assert np.all(errors <= bound), [(round(e, 4), round(o, 2)) for e, o, b
                                     in zip(errors, offset, bound) if e > b]
    assert np.median(errors[offset <= 3.0]) <= 0.01


def test_uav_gsd_within_1_percent_and_the_paper_scale_9_percent_off(uav_views) -> None:
    views, frames, K = uav_views
    for fix, T, _, _ in frames:
        true_gsd = T[2, 3] / K[0, 0]             # flat ground at z = 0, nadir
        corrected = drone_ground_map(fix, K, 0.35, 0.83, "corrected")
        paper = drone_ground_map(fix, K, 0.35, 0.83, "paper")
        assert abs(corrected.gsd_m / true_gsd - 1) < 0.01
        # the marker plane is 0.83 m nearer: its scale is ~9 % larger than the ground's
        assert abs(paper.gsd_m / true_gsd - (1 - 0.83 / T[2, 3])) < 0.01
    fields = pd.DataFrame([f for _, f, _, _ in views])
    assert (fields["gsd_paper_m"] < fields["gsd_m"]).all()


def test_uav_paper_centres_are_pulled_towards_the_nadir(uav_views, drive) -> None:
    """Taking the marker's scale for the ground's puts every patch h/Z_m of its distance from
    the nadir too close to it (Z_m: the camera's height above the marker, ~9.2 m)."""
    views, _, _ = uav_views
    pois = drive[1].set_index("poi_id")
    ratios = []
    for _, f, T, _ in views:
        r_nadir = np.hypot(*(pois.loc[f["poi_id"], ["x", "y"]].to_numpy(float) - T[:2, 3]))
        if r_nadir > 2.0:
            ratios.append(f["paper_shift_m"] / r_nadir / (0.83 / (T[2, 3] - 0.83)))
    assert len(ratios) >= 50
    np.testing.assert_allclose(ratios, 1.0, atol=0.05)


def test_uav_patch_content_registers_on_the_world(uav_views, world, drive) -> None:
    w, _ = world
    views, _, _ = uav_views
    pois = drive[1].set_index("poi_id")
    shifts = [(_content_shift_m(w, cut, pois.loc[f["poi_id"]], CONFIG.patch.gsd_m))
              for cut, f, _, _ in views[::3]]
    s, c = np.array(shifts).T
    assert np.median(c) > 0.7 and np.mean(s <= 0.02) >= 0.9, (np.median(c), np.percentile(s, 90))


def test_uav_patches_stay_off_the_robot(uav_views, drive) -> None:
    views, frames, _ = uav_views
    pois = drive[1].set_index("poi_id")
    L, W = 1.52 / 2, 1.38 / 2
    body = np.float32([[L, W], [L, -W], [-L, -W], [-L, W]]) * 100       # cm, robot frame
    outline = patch_outline(CONFIG.patch.size_px)
    for _, f, _, robot in views:
        poi = pois.loc[f["poi_id"]]
        A = world_to_robot(*robot, HEADING) @ patch_to_world(
            poi["x"], poi["y"], poi["heading"], CONFIG.patch.size_m, CONFIG.patch.size_px)
        square = (map_points(A, outline)[0] * 100).astype(np.float32)
        overlap, _ = cv2.intersectConvexConvex(square, body)
        assert overlap <= 0.0, (f["poi_id"], overlap)
        assert f["covered"] == 0.0
    # the POIs under and beside the robot were seen and dropped, not missed
    assert sum(counts.get("views_covered_by_robot", 0) for _, _, counts, _ in frames) >= 6


def test_body_outline_contains_the_roof_and_the_footprint() -> None:
    K = np.array([[683.0, 0, 479.5], [0, 683.0, 269.5], [0, 0, 1.0]])
    corners = np.array([[470.0, 250.0], [496.0, 250.0], [496.0, 276.0], [470.0, 276.0]])
    fix = fit_marker(corners, 0.35)
    gmap = drone_ground_map(fix, K, 0.35, 0.83, "corrected")
    outline = body_outline_px(gmap, (1.52, 1.38), 0.0)
    roof = map_points(gmap.H_img_roof, np.array([[0.76, 0.69], [-0.76, -0.69]]))[0]
    for p in roof:
        assert cv2.pointPolygonTest(outline.reshape(-1, 1, 2), tuple(map(float, p)), True) >= -1e-3


# -- bad input ---------------------------------------------------------------------------------

def test_bad_parameters_and_inputs_raise() -> None:
    with pytest.raises(PatchError, match="scale_method"):
        PatchesConfig.from_params({**SECTION, "uav": {**SECTION["uav"], "scale_method": "x"}},
                                  MARKER, ROBOT)
    with pytest.raises(PatchError, match="size_px"):
        PatchesConfig.from_params({**SECTION, "patch": {**SECTION["patch"], "size_px": 0}},
                                  MARKER, ROBOT)
    with pytest.raises(PatchError, match="exactly"):
        PatchesConfig.from_params({**SECTION, "extra": {}}, MARKER, ROBOT)
    with pytest.raises(PatchError, match="dictionary"):
        PatchesConfig.from_params(SECTION, MARKER,
                                  {**ROBOT, "marker": {**ROBOT["marker"],
                                                       "dictionary": "DICT_NOPE"}})
    with pytest.raises(PatchError, match="supersample"):
        warp_patch(np.zeros((10, 10, 3), np.uint8), np.eye(3), 4, 0)
    with pytest.raises(PatchError, match="finite"):
        fit_marker(np.full((4, 2), np.nan), 0.35)
    store = PatchStore(64)
    with pytest.raises(PatchError, match="uint8"):
        store.add("ugv", np.zeros((32, 32, 3), np.uint8), {"session": "s", "frame": 0,
                                                           "poi_id": "p"})
    camera = GroundCamera(np.eye(3), 480, 300, np.eye(4))
    with pytest.raises(PatchError, match="does not match"):
        list(ugv_frame_views(np.zeros((10, 10, 3), np.uint8), camera, RobotPose(0, 0, 0),
                             pd.DataFrame(columns=["poi_id", "t", "x", "y", "heading"]),
                             CONFIG.patch, UgvConfig(10.0, 0.5, True)))


# -- the stage end to end on a recorded flat-world session -------------------------------------

@pytest.fixture(scope="module")
def stage_inputs(tmp_path_factory, world):
    """A session recorded by the simulator on the flat world (bag with ground frames, drone
    video), ingested, with its attitude, the true extrinsics and the true clock offset."""
    import yaml

    from uavterrain.core.geodesy import GeodeticPoint
    from uavterrain.core.params import load_params
    from uavterrain.ingest.bags import ingest_sessions
    from uavterrain.sim.config import DriveConfig
    from uavterrain.sim.record.bag import write_session
    from uavterrain.sim.record.capture import (
        GroundCameraMount,
        add_ground_camera,
        record_drone_video,
    )
    from uavterrain.sim.vehicle.drone import DroneConfig
    from uavterrain.sim.vehicle.proprioception import simulate_proprioception
    from uavterrain.sync.attitude import write_attitudes

    w, rw = world
    root = tmp_path_factory.mktemp("stage")
    rng = np.random.default_rng(21)
    rec = simulate_proprioception(w, DriveConfig(1.5, 14.0, 2.0, 1.0, 0.8, 1.0, 0.0, 5.0), rng,
                                  1.7e9)
    mount = GroundCameraMount()
    meta = {"session": "flat", "terrain": "gravel", "site": "flat", "robot": "warthog"}
    write_session(root / "raw" / "flat", meta, rec, GeodeticPoint(47.3, -71.1, 600.0),
                  writers=[lambda r: add_ground_camera(r, rw, rec.truth, SCALE, 1.0, 90, rng,
                                                       mount)])
    flight = record_drone_video(root / "raw" / "flat" / "drone", rw, rec.truth, SCALE, 0.5,
                                DroneConfig(), rng, drone_clock_start_s=1000.0)
    params = load_params()
    ingest_sessions(params["ingest"], raw_dir=root / "raw", interim_dir=root / "interim",
                    report_path=root / "ingest_report.json", progress=False)
    write_attitudes(params["sync"]["attitude"], params["robot"], interim_dir=root / "interim",
                    attitude_dir=root / "attitude")
    (root / "calibration.yaml").write_text(yaml.safe_dump(
        {"T_base_cam": mount.transform().tolist()}))
    (root / "sync.yaml").write_text(yaml.safe_dump(
        {"sessions": {"flat": {"status": "ok", "offset_s": flight.clock_offset_s}}}))
    where = {"raw_dir": root / "raw", "interim_dir": root / "interim",
             "attitude_dir": root / "attitude", "calibration": root / "calibration.yaml",
             "sync": root / "sync.yaml", "pois": root / "out" / "pois.parquet",
             "patches": root / "out" / "patches"}
    return root, where, rec.truth, flight, mount.transform()


@pytest.fixture(scope="module")
def stage_run(stage_inputs):
    from uavterrain.dataset.extract import extract_patches

    _, where, *_ = stage_inputs
    return extract_patches(SECTION, MARKER, ROBOT, progress=False, **where)


def test_stage_writes_pois_and_patches(stage_run, stage_inputs) -> None:
    from uavterrain.dataset.patches import INDEX_COLUMNS, read_patch_array, read_patch_index

    _, where, *_ = stage_inputs
    pois = pd.read_parquet(where["pois"])
    index = read_patch_index(where["patches"])
    assert len(pois) > 20 and pois["poi_id"].is_unique and (pois["terrain"] == "gravel").all()
    assert tuple(index.columns[:len(INDEX_COLUMNS)]) == INDEX_COLUMNS
    assert index["view_id"].is_unique and index["poi_id"].isin(pois["poi_id"]).all()
    for view in ("ugv", "uav"):
        rows = index[index["view"] == view]
        array = read_patch_array(where["patches"], view)
        assert len(rows) > 20 and array.shape == (len(rows), 64, 64, 3)
        assert sorted(rows["row"]) == list(range(len(rows)))
        assert array[rows["row"].to_numpy()[:5]].mean() > 10      # not blank
    summary = stage_run.summary["sessions"]["flat"]
    assert summary["ugv"]["frames_used"] == summary["ugv"]["frames_total"]
    assert summary["uav"]["frames_used"] >= 0.8 * summary["uav"]["frames_total"] - 3
    assert 0.90 < summary["uav"]["paper_vs_corrected"]["gsd_ratio_median"] < 0.93
    # the time taken is reported, but not written where DVC would hash it
    assert stage_run.seconds["flat"] > 0
    written = json.loads((where["patches"] / "summary.json").read_text())
    assert "seconds" not in written["sessions"]["flat"]
    assert written["sessions"]["flat"]["pois"] == summary["pois"]


def test_stage_geometry_end_to_end(stage_run, stage_inputs) -> None:
    """With the pipeline's own estimates (RTK with its noise, Madgwick attitude, gyro-bridged
    heading, the recorded video's marker), patch centres against the true poses."""
    from uavterrain.sim.record.capture import pose_at
    from uavterrain.sim.render.camera import mavic_3e, nadir_pose, zed_x_left

    _, _, truth, flight, T_base_cam = stage_inputs
    index, pois = stage_run.index, stage_run.pois.set_index("poi_id")
    ugv = index[(index["view"] == "ugv") & (index["distance_m"] <= 5.0) & index["u_px"].notna()]
    K = zed_x_left(SCALE).K
    poses = pose_at(truth, ugv["t_frame"].to_numpy()) @ T_base_cam
    e_ugv = [np.hypot(*(_ground_hit(T, K, uv) - pois.loc[p, ["x", "y"]].to_numpy(float)))
             for T, uv, p in zip(poses, ugv[["u_px", "v_px"]].to_numpy(), ugv["poi_id"])]
    uav = index[index["view"] == "uav"]
    Kd = mavic_3e(SCALE).K
    e_uav = []
    for frame, uv, p in zip(uav["frame"], uav[["u_px", "v_px"]].to_numpy(), uav["poi_id"]):
        T = nadir_pose(tuple(flight.position_m[frame]), float(flight.yaw_rad[frame]),
                       tuple(flight.tilt_rad[frame]))
        e_uav.append(np.hypot(*(_ground_hit(T, Kd, uv) - pois.loc[p, ["x", "y"]].to_numpy(float))))
    # RTK noise (1–2 cm per axis), attitude (~0.2°) and the gimbal's tilt add to the geometry
    assert np.median(e_ugv) < 0.04 and np.percentile(e_ugv, 95) < 0.12, \
        np.percentile(e_ugv, [50, 95])
    assert np.median(e_uav) < 0.03 and np.percentile(e_uav, 95) < 0.06, \
        np.percentile(e_uav, [50, 95])


def test_stage_skips_the_drone_when_the_clock_is_unsynchronised(stage_inputs) -> None:
    import yaml

    from uavterrain.dataset.extract import extract_patches

    root, where, *_ = stage_inputs
    failed = root / "sync_failed.yaml"
    failed.write_text(yaml.safe_dump({"sessions": {"flat": {"status": "failed", "offset_s": None,
                                                            "reason": "marker not found"}}}))
    result = extract_patches(SECTION, MARKER, ROBOT, progress=False,
                             **{**where, "sync": failed, "patches": root / "out2" / "patches",
                                "pois": root / "out2" / "pois.parquet"})
    entry = result.summary["sessions"]["flat"]["uav"]
    assert entry["views"] == 0 and "marker not found" in entry["skipped"]
    assert (result.index["view"] == "ugv").all() and len(result.index) > 20


def test_stage_errors_name_the_missing_input(stage_inputs, tmp_path) -> None:
    from uavterrain.dataset.extract import extract_patches

    _, where, *_ = stage_inputs
    out = {"patches": tmp_path / "patches", "pois": tmp_path / "pois.parquet"}
    with pytest.raises(PatchError, match="calibration"):
        extract_patches(SECTION, MARKER, ROBOT, progress=False,
                        **{**where, **out, "calibration": tmp_path / "none.yaml"})
    with pytest.raises(PatchError, match="no attitude"):
        extract_patches(SECTION, MARKER, ROBOT, progress=False,
                        **{**where, **out, "attitude_dir": tmp_path})
    with pytest.raises(PatchError, match="ingested"):
        extract_patches(SECTION, MARKER, ROBOT, progress=False,
                        **{**where, **out, "interim_dir": tmp_path})
    assert not (tmp_path / "patches").exists()
