"""Ground-camera patches: the robot's front camera projected onto a locally flat ground
(Sec. III-B).

At a frame's stamp the robot's pose comes from :class:`uavterrain.dataset.pois.RobotTrack` (RTK
interpolated, heading of the straight stretch or the bridged gyro) and its roll and pitch from the
Madgwick attitude (``data/attitude``). The ground is the level plane through base_link, frame
``G`` (x along the heading, z up): ``^G T_C = ^G T_R(roll, pitch) · ^R T_C`` with ``^R T_C`` the
calibrated extrinsics. Ground points ``(x, y, 0)`` of ``G`` map to pixels by the homography
``H = K [r₁ r₂ t]`` of ``^C T_G``; composed with the patch's own frame it gives the bird's-eye
view of each POI, cut by :func:`uavterrain.dataset.patches.warp_patch`.

Every POI whose patch centre lies within ``max_distance_m`` of the camera centre, horizontally,
and that has at least ``min_in_view`` of its area in the image is kept (with ``upcoming_only``,
only POIs the robot reaches after the frame: the path ahead, as the paper's robot saw it; else
also terrain it drove earlier and sees again from a later run), with ``distance_m`` (that horizontal
distance) and quality fields: ``in_view``, the patch centre's pixel ``u_px, v_px`` (NaN when
outside), the ground footprint of one image pixel there along and across the line of sight
(``footprint_long_m``, ``footprint_short_m``: what blurs a distant patch), the attitude used,
``dt_poi_s`` (POI time − frame time).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from uavterrain.core.geometry import compose_transform, rotation_from_rpy, se3_inverse
from uavterrain.dataset.patches import (
    PatchError,
    PatchGeometry,
    UgvConfig,
    fraction_inside,
    map_points,
    mask_behind,
    patch_to_world,
    supersample_factor,
    warp_patch,
    world_to_robot,
)
from uavterrain.dataset.pois import RobotTrack


@dataclass(frozen=True)
class GroundCamera:
    """The robot's camera: (3, 3) intrinsics of its ``width`` × ``height`` frames, and (4, 4)
    ``T_base_cam`` (``p_base = T_base_cam @ p_cam``)."""

    K: np.ndarray
    width: int
    height: int
    T_base_cam: np.ndarray


@dataclass(frozen=True)
class RobotPose:
    """The robot at one instant: ENU position (m), heading (rad), roll and pitch (rad)."""

    x_m: float
    y_m: float
    heading_rad: float
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    t_s: float = np.nan


def ground_camera_transform(T_base_cam: np.ndarray, roll_rad: float,
                            pitch_rad: float) -> np.ndarray:
    """(4, 4) ``^G T_C``: the camera optical frame in the level ground frame under base_link."""
    T_ground_base = compose_transform(rotation_from_rpy(roll_rad, pitch_rad, 0.0), np.zeros(3))
    return T_ground_base @ np.asarray(T_base_cam, dtype=np.float64)


def ground_to_image(K: np.ndarray, T_ground_cam: np.ndarray) -> np.ndarray:
    """(3, 3) homography ``K [r₁ r₂ t]`` of ground points ``(x, y, 1)`` of ``G`` (m) to pixels.

    Not normalised: its third output is the point's depth in the camera (m), so its sign tells
    a point in front from one behind (:func:`uavterrain.core.geometry.homography_from_ground_plane`
    scales by ``H[2, 2]``, the depth of G's origin, which is behind the camera).
    """
    T = se3_inverse(T_ground_cam)
    return np.asarray(K, dtype=np.float64) @ np.column_stack([T[:3, 0], T[:3, 1], T[:3, 3]])


def image_to_ground_jacobian(H_img_ground: np.ndarray, uv_px: np.ndarray) -> np.ndarray:
    """(2, 2) metres of ground per pixel at pixel ``uv_px`` (2,), from the ground->image ``H``."""
    H = np.linalg.inv(np.asarray(H_img_ground, dtype=np.float64))
    q = H @ [uv_px[0], uv_px[1], 1.0]
    return (H[:2, :2] - np.outer(q[:2] / q[2], H[2, :2])) / q[2]


def frame_views(image: np.ndarray, camera: GroundCamera, pose: RobotPose, pois: pd.DataFrame,
                patch: PatchGeometry, config: UgvConfig
                ) -> Iterator[tuple[np.ndarray, dict[str, Any]]]:
    """``(patch (P, P, 3) uint8, fields)`` of every POI this frame sees (module docstring).

    ``pois`` needs columns ``poi_id, t, x, y, heading`` (s, m, rad ENU); ``image`` is
    (H, W, 3) RGB.
    """
    if image.shape[:2] != (camera.height, camera.width):
        raise PatchError(f"a ground frame of {image.shape[1]} × {image.shape[0]} px does not match "
                         f"the camera's {camera.width} × {camera.height}")
    T_gc = ground_camera_transform(camera.T_base_cam, pose.roll_rad, pose.pitch_rad)
    H_ig = ground_to_image(camera.K, T_gc)
    G_w = world_to_robot(pose.x_m, pose.y_m, pose.heading_rad)
    ids, t_poi = pois["poi_id"].to_numpy(), pois["t"].to_numpy(np.float64)
    wx, wy, wh = (pois[c].to_numpy(np.float64) for c in ("x", "y", "heading"))
    xy = np.column_stack([wx, wy, np.ones(len(pois))]) @ G_w.T
    cam_xy = T_gc[:2, 3]
    distance = np.hypot(xy[:, 0] - cam_xy[0], xy[:, 1] - cam_xy[1])
    # the patch's half-diagonal: a POI behind the image plane may still poke into view
    ahead = (xy[:, :2] - cam_xy) @ T_gc[:2, 2] > -0.71 * patch.size_m
    wanted = (distance <= config.max_distance_m) & ahead
    if config.upcoming_only:
        wanted &= t_poi >= pose.t_s
    for k in np.flatnonzero(wanted):
        A = G_w @ patch_to_world(wx[k], wy[k], wh[k], patch.size_m, patch.size_px)
        H = H_ig @ A
        in_view = fraction_inside(H, patch.size_px, camera.width, camera.height)
        if in_view < config.min_in_view:
            continue
        ss = supersample_factor(H, patch.size_px, patch.max_supersample)
        cut = warp_patch(image, H, patch.size_px, ss)
        if in_view < 1.0:
            cut, in_view = mask_behind(cut, H, camera.width, camera.height)
            if in_view < config.min_in_view:
                continue
        centre, w = map_points(H, np.full((1, 2), (patch.size_px - 1) / 2))
        u, v = centre[0]
        seen = bool(w[0] > 0 and -0.5 <= u <= camera.width - 0.5
                    and -0.5 <= v <= camera.height - 0.5)
        long_m = short_m = np.nan
        if seen:
            long_m, short_m = np.linalg.svd(image_to_ground_jacobian(H_ig, centre[0]),
                                            compute_uv=False)
        yield cut, {"poi_id": ids[k], "distance_m": float(distance[k]),
                    "dt_poi_s": float(t_poi[k] - pose.t_s),
                    "in_view": in_view, "u_px": float(u) if seen else np.nan,
                    "v_px": float(v) if seen else np.nan, "supersample": ss,
                    "footprint_long_m": float(long_m), "footprint_short_m": float(short_m),
                    "roll_rad": pose.roll_rad, "pitch_rad": pose.pitch_rad}


def session_views(frames: Iterable[tuple[int, np.ndarray]], stamps_s: dict[int, float],
                  camera: GroundCamera, track: RobotTrack, attitude: pd.DataFrame,
                  pois: pd.DataFrame,
                  patch: PatchGeometry, config: UgvConfig, counts: dict[str, int]
                  ) -> Iterator[tuple[np.ndarray, dict[str, Any]]]:
    """Every ground view of one session's frames ``(stamp_ns, image)``.

    ``stamps_s`` maps a frame's key to its robot-clock time (s); ``attitude`` has columns
    ``t, roll_rad, pitch_rad``.
    ``counts`` gains the frames used and each reason a frame was skipped.
    """
    att_t = attitude["t"].to_numpy(np.float64)
    roll, pitch = attitude["roll_rad"].to_numpy(), attitude["pitch_rad"].to_numpy()
    t0, t1 = track.span
    for key, image in frames:
        t = stamps_s[key]
        if not (t0 <= t <= t1):
            counts["frames_outside_rtk"] = counts.get("frames_outside_rtk", 0) + 1
            continue
        if not (att_t[0] <= t <= att_t[-1]):
            counts["frames_outside_attitude"] = counts.get("frames_outside_attitude", 0) + 1
            continue
        (x, y), heading = track.position_at(t)[0], float(track.heading_at(t)[0])
        pose = RobotPose(float(x), float(y), heading, float(np.interp(t, att_t, roll)),
                         float(np.interp(t, att_t, pitch)), t)
        counts["frames_used"] = counts.get("frames_used", 0) + 1
        straight = track.is_straight(t)
        for cut, fields in frame_views(image, camera, pose, pois, patch, config):
            fields.update(t_frame=t, frame=int(key), straight=straight)
            yield cut, fields
