"""Drone patches: cut from the nadir video around the robot's roof marker (paper Sec. III-B).

The paper takes the drone image as rectified and normal to a flat ground (the gimbal holds it
nadir), its ground sampling distance as the roof marker's (perimeter in pixels over its 1.4 m),
the robot's heading from the marker's orientation, and cuts the POIs' patches relative to the
robot's position. The marker, though, is on the roof, ``h`` = 0.83 m above the ground: from 10 m
its plane is seen ≈ 9 % larger than the ground, and its centre lies further from the nadir than
the ground point under it. Both ways are computed:

- ``paper``: ground scale = marker scale ``s = P / (4·side)`` px/m, the robot's ground point at
  the marker's centre;
- ``corrected``: the marker's depth is ``Z_m = f / s`` (pinhole, nadir), the ground's
  ``Z_g = Z_m + h``; ground points map to ``pp + k·(marker-plane image − pp)`` with
  ``k = Z_m / Z_g`` about the principal point ``pp`` (the nadir), so the ground scale is ``k·s``
  and the robot's ground point moves towards the nadir by the same factor.

``scale_method`` chooses which patches are cut (corrected by default); the index keeps both
ground sampling distances and the distance between the two methods' patch centres on the ground
(``paper_shift_m``). A patch is kept only when it lies wholly in the frame and does not meet the
robot's body (its footprint and its roof's image, grown by ``body_margin_m``).

The marker is 26 px across at the default scale (4 px per cell), where ArUco's own corners sit
0.3–1 px inside its black square: a perimeter 2–4 % short, as large an error as the height
effect. So the corners are refined (:func:`locate_marker`): the outer edges by sub-pixel
half-level crossings on the linearised image, then the whole known pattern aligned by ECC,
which lets every bit edge vote: perimeter within ~0.2 % and orientation within ~0.1° on the
simulator's renders (whose 2 × 2 samples per body pixel leave ±0.3° on four edges alone).

What the nadir model cannot know: a residual gimbal tilt τ moves the nadir by ``Z·τ`` and bends
the scale across the frame, so a patch ``r`` from the robot moves by about ``h·τ + τ·r²/Z``
(1.7 cm at 5 m for τ = 0.4°); ``robot_offset_m`` in the index lets a user keep near views.

Marker corners come in ArUco order (the marker image's top-left, top-right, bottom-right,
bottom-left); with ``marker_yaw_deg`` = 0 the marker's top edge faces the robot's front. Frame
times: ``t_robot = start_time_s + k / fps + offset_s`` (``data/sync.yaml``).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pandas as pd

from uavterrain.dataset.patches import (
    PatchError,
    PatchGeometry,
    UavConfig,
    map_points,
    patch_outline,
    patch_to_world,
    supersample_factor,
    warp_patch,
    world_to_robot,
)
from uavterrain.dataset.pois import RobotTrack
from uavterrain.sync import (
    DroneVideo,
    detect_marker,
    fit_similarity,
    make_marker_detector,
    marker_perimeter_px,
)
from uavterrain.sync.marker import read_marker_dictionary

#: the image's y axis points down: (u, v) -> (u, -v) makes the image frame ENU-handed
FLIP = np.diag([1.0, -1.0])


@dataclass(frozen=True)
class MarkerFix:
    """The roof marker in one frame."""

    corners_px: np.ndarray    # (4, 2) ArUco order
    perimeter_px: float
    rotation_rad: float       # the robot's x axis in the image, ENU-handed (y flipped)
    origin_px: np.ndarray     # (2,) image of base_link's vertical axis at the marker's height


@dataclass(frozen=True)
class DroneGroundMap:
    """How one drone frame sees the level ground around the robot."""

    H_img_robot: np.ndarray   # (3, 3) ground points (x fwd, y left, m) of the robot -> pixels
    H_img_roof: np.ndarray    # (3, 3) the same for points at the marker's height
    gsd_m: float              # ground metres per pixel
    altitude_m: float         # camera height above the ground (paper: above the marker)


def marker_corners_m(side_m: float, yaw_rad: float, xy_m: tuple[float, float]) -> np.ndarray:
    """(4,) complex: the marker's corners in base_link (x + iy, m), in ArUco order."""
    a = side_m / 2
    # top-left, top-right, bottom-right, bottom-left of the marker image, top edge forward
    corners = np.array([a + 1j * a, a - 1j * a, -a - 1j * a, -a + 1j * a])
    return corners * np.exp(1j * yaw_rad) + complex(*xy_m)


def srgb_to_linear(gray: np.ndarray) -> np.ndarray:
    """(H, W) float32 linear intensity (0..1) of 8-bit sRGB-encoded values.

    Edge positions are found where the intensity is half-way between the marker's black border
    and its white margin; in gamma-encoded values that point sits ~0.1 px inside the edge, which
    shrinks the perimeter by ~1 % at 4 px per module (the scale error this module corrects).
    """
    v = np.asarray(gray, dtype=np.float32) / 255.0
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4).astype(np.float32)


def refine_marker_edges(linear: np.ndarray, corners_px: np.ndarray, modules: int,
                        samples: int = 24, passes: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """``(corners (4, 2), directions (4, 2))``: the marker's outer edges, refined.

    ArUco's corner refinement puts the corners 0.3–1 px inside the black square at a few pixels
    per module (a 2–4 % short perimeter, so a ground scale that many per cent off). Here each
    side is found from ``samples`` intensity profiles across it (bilinear, on the linearised
    image ``linear`` (H, W)): the sub-pixel point where the profile crosses half-way between the
    border's black and the margin's white, then a total-least-squares line through them; corners
    are the lines' intersections. ``modules``: cells across the marker, its border included.
    """
    c = np.asarray(corners_px, dtype=np.float64).reshape(4, 2)
    directions = np.zeros((4, 2))
    for _ in range(passes):
        centre = c.mean(axis=0)
        module = float(np.mean(np.linalg.norm(np.roll(c, -1, axis=0) - c, axis=1))) / modules
        offsets = np.arange(-0.7 * module, 0.9 * module, 0.05)
        along = np.linspace(0.12, 0.88, samples)    # clear of the corners
        lines = []
        for i in range(4):
            a, b = c[i], c[(i + 1) % 4]
            t = (b - a) / np.linalg.norm(b - a)
            n = np.array([t[1], -t[0]])
            n = n if np.dot((a + b) / 2 - centre, n) > 0 else -n      # outward
            P = (a + along[:, None, None] * (b - a) + offsets[None, :, None] * n)
            profiles = cv2.remap(linear, P[..., 0].astype(np.float32),
                                 P[..., 1].astype(np.float32), cv2.INTER_LINEAR,
                                 borderMode=cv2.BORDER_REPLICATE)
            points = [a + f * (b - a) + e * n for f, e in zip(along, _crossings(profiles, offsets,
                                                                                  module))
                      if np.isfinite(e)]
            if len(points) < 3:
                raise PatchError(f"marker edge {i} could not be refined ({len(points)} profiles)")
            points = np.asarray(points)
            mean = points.mean(axis=0)
            d = np.linalg.svd(points - mean)[2][0]
            lines.append((mean, d if np.dot(d, t) > 0 else -d))
        c = np.array([_intersect(*lines[(i - 1) % 4], *lines[i]) for i in range(4)])
        directions = np.array([d for _, d in lines])
    return c, directions


def _crossings(profiles: np.ndarray, offsets: np.ndarray, module: float) -> np.ndarray:
    """(S,) offset of each profile's last rise through mid-level before its white peak (NaN).

    ``profiles`` (S, N) sampled at ``offsets`` (N,) across the edge, outward positive.
    """
    # the border's middle: nearer the bits, a white bit's blur would lift "black"
    black = np.median(profiles[:, (offsets > -0.6 * module) & (offsets < -0.4 * module)], axis=1)
    outside = np.flatnonzero(offsets > 0)
    peak = outside[np.argmax(profiles[:, outside], axis=1)]
    white = profiles[np.arange(len(profiles)), peak]
    level = 0.5 * (black + white)[:, None]
    k = np.arange(profiles.shape[1] - 1)[None, :]
    rise = (profiles[:, :-1] < level) & (profiles[:, 1:] >= level) & (k < peak[:, None])
    last = profiles.shape[1] - 2 - np.argmax(rise[:, ::-1], axis=1)
    rows = np.arange(len(profiles))
    p0, p1 = profiles[rows, last], profiles[rows, last + 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        out = offsets[last] + (offsets[last + 1] - offsets[last]) * (level[:, 0] - p0) / (p1 - p0)
    return np.where(rise.any(axis=1) & (white > black), out, np.nan)


def _intersect(p1: np.ndarray, d1: np.ndarray, p2: np.ndarray, d2: np.ndarray) -> np.ndarray:
    s = np.linalg.solve(np.column_stack([d1, -d2]), p2 - p1)
    return p1 + s[0] * d1


def align_marker_pattern(linear: np.ndarray, corners_px: np.ndarray, dictionary: str,
                         marker_id: int, texels: int = 16) -> np.ndarray | None:
    """(4, 2) corners of the marker's black square from aligning its known pattern, or None.

    The pattern (its bits, border and half a cell of the white margin) is drawn at the image's
    scale and aligned with the linearised image ``linear`` by ``cv2.findTransformECC`` (affine,
    started from ``corners_px``). Every internal bit edge then votes for the orientation, not
    only the four outer edges: at a few pixels per cell that halves the marker angle's error.
    """
    c = np.asarray(corners_px, dtype=np.float64).reshape(4, 2)
    modules = marker_modules(dictionary)
    cell_px = float(np.mean(np.linalg.norm(np.roll(c, -1, axis=0) - c, axis=1))) / modules
    pattern = cv2.aruco.generateImageMarker(
        read_marker_dictionary(dictionary), marker_id,
        modules * texels, borderBits=1).astype(np.float32) / 255.0
    pattern = np.pad(pattern, texels // 2, constant_values=1.0)
    size = max(8, round((modules + 1) * cell_px))
    template = cv2.resize(pattern, (size, size), interpolation=cv2.INTER_AREA)
    # black-square corners in template pixels (centres at integers)
    cells = size / (modules + 1)
    square = np.array([[0.5, 0.5], [modules + 0.5, 0.5], [modules + 0.5, modules + 0.5],
                       [0.5, modules + 0.5]]) * cells - 0.5
    affine = np.linalg.lstsq(np.column_stack([square, np.ones(4)]), c, rcond=None)[0].T
    warp = np.ascontiguousarray(affine, dtype=np.float32)
    criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 100, 1e-6)
    try:
        _, warp = cv2.findTransformECC(template, np.ascontiguousarray(linear, np.float32), warp,
                                       cv2.MOTION_AFFINE, criteria, None, 1)
    except cv2.error:
        return None
    aligned = np.column_stack([square, np.ones(4)]) @ np.asarray(warp, np.float64).T
    # a runaway alignment (another dark square, a shadow) is no refinement
    if not np.isfinite(aligned).all() or np.abs(aligned - c).max() > cell_px:
        return None
    return aligned


def fit_marker(corners_px: np.ndarray, side_m: float, yaw_rad: float = 0.0,
               xy_m: tuple[float, float] = (0.0, 0.0),
               rotation_corners_px: np.ndarray | None = None) -> MarkerFix:
    """:class:`MarkerFix` of (4, 2) corners: a 2-D similarity from the marker's corners in
    base_link onto them gives where base_link's axis pierces the image and its rotation, the
    latter from ``rotation_corners_px`` (4, 2) when given (a better-oriented estimate)."""
    c = np.asarray(corners_px, dtype=np.float64).reshape(4, 2)
    if not np.isfinite(c).all():
        raise PatchError("marker corners must be finite")
    w = marker_corners_m(side_m, yaw_rad, xy_m)
    z = c[:, 0] - 1j * c[:, 1]
    a, b = fit_similarity(w, z)
    if rotation_corners_px is not None:
        r = np.asarray(rotation_corners_px, dtype=np.float64).reshape(4, 2)
        a = abs(a) * np.exp(1j * np.angle(fit_similarity(w, r[:, 0] - 1j * r[:, 1])[0]))
        b = z.mean() - a * w.mean()
    return MarkerFix(c, marker_perimeter_px(c), float(np.angle(a)),
                     np.array([b.real, -b.imag]))


def drone_ground_map(fix: MarkerFix, K: np.ndarray, side_m: float, marker_height_m: float,
                     method: str) -> DroneGroundMap:
    """The frame's :class:`DroneGroundMap` by ``method`` ``corrected`` or ``paper``."""
    if method not in ("corrected", "paper"):
        raise PatchError(f"scale method must be corrected or paper, got {method!r}")
    K = np.asarray(K, dtype=np.float64)
    f = float(np.sqrt(K[0, 0] * K[1, 1]))
    scale = fix.perimeter_px / (4 * side_m)                     # px per m at the marker plane
    depth = f / scale                                             # camera -> marker plane, m
    k = 1.0 if method == "paper" else depth / (depth + marker_height_m)
    c, s = np.cos(fix.rotation_rad), np.sin(fix.rotation_rad)
    M = scale * FLIP @ np.array([[c, -s], [s, c]])                # robot metres -> px offsets
    pp = K[:2, 2]
    roof = np.eye(3)
    roof[:2, :2], roof[:2, 2] = M, fix.origin_px
    ground = np.eye(3)
    ground[:2, :2], ground[:2, 2] = k * M, k * fix.origin_px + (1 - k) * pp
    altitude = depth if method == "paper" else depth + marker_height_m
    return DroneGroundMap(ground, roof, 1.0 / (k * scale), altitude)


def body_outline_px(ground_map: DroneGroundMap, body_size_m: tuple[float, float],
                    margin_m: float) -> np.ndarray:
    """(N, 2) convex outline of the image the robot's body hides: footprint and roof."""
    L, W = body_size_m[0] / 2 + margin_m, body_size_m[1] / 2 + margin_m
    box = np.array([[L, W], [L, -W], [-L, -W], [-L, W]])
    points = np.vstack([map_points(ground_map.H_img_robot, box)[0],
                        map_points(ground_map.H_img_roof, box)[0]])
    return cv2.convexHull(points.astype(np.float32)).reshape(-1, 2)


def covered_fraction(quad_px: np.ndarray, body_px: np.ndarray) -> float:
    """Fraction of a convex (4, 2) patch outline that the body outline covers."""
    quad = np.ascontiguousarray(quad_px, dtype=np.float32)
    area = abs(cv2.contourArea(quad))
    if area == 0:
        return 1.0
    overlap, _ = cv2.intersectConvexConvex(quad, np.ascontiguousarray(body_px, np.float32))
    return float(max(overlap, 0.0) / area)


def frame_views(image: np.ndarray, fix: MarkerFix, K: np.ndarray, x_m: float, y_m: float,
                heading_rad: float, pois: pd.DataFrame, patch: PatchGeometry, config: UavConfig,
                counts: dict[str, int]) -> Iterator[tuple[np.ndarray, dict[str, Any]]]:
    """``(patch (P, P, 3) uint8, fields)`` of every POI wholly in this frame, off the body.

    ``x_m, y_m, heading_rad``: the robot's pose at the frame (ENU); ``pois`` with columns
    ``poi_id, t, x, y, heading``. ``counts`` gains the views dropped and why.
    """
    height, width = image.shape[:2]
    maps = {m: drone_ground_map(fix, K, config.marker_side_m, config.marker_height_m, m)
            for m in ("corrected", "paper")}
    use = maps[config.scale_method]
    body = body_outline_px(use, config.body_size_m, config.body_margin_m)
    R_w = world_to_robot(x_m, y_m, heading_rad)
    ids, t_poi = pois["poi_id"].to_numpy(), pois["t"].to_numpy(np.float64)
    wx, wy, wh = (pois[c].to_numpy(np.float64) for c in ("x", "y", "heading"))
    reach = np.hypot(width, height) * use.gsd_m + patch.size_m
    near = np.flatnonzero(np.hypot(wx - x_m, wy - y_m) <= reach)
    pp = np.asarray(K, dtype=np.float64)[:2, 2]
    centre = np.full((1, 2), (patch.size_px - 1) / 2)
    outline = patch_outline(patch.size_px)
    for k in near:
        A = R_w @ patch_to_world(wx[k], wy[k], wh[k], patch.size_m, patch.size_px)
        H = use.H_img_robot @ A
        quad = map_points(H, outline)[0]
        if not ((quad >= 0).all() and (quad[:, 0] <= width - 1).all()
                and (quad[:, 1] <= height - 1).all()):
            u, v = map_points(H, centre)[0][0]
            if 0 <= u <= width - 1 and 0 <= v <= height - 1:   # seen, but cut by the border
                counts["views_partly_out_of_frame"] = counts.get("views_partly_out_of_frame", 0) + 1
            continue
        covered = covered_fraction(quad, body)
        if covered > config.max_covered:
            counts["views_covered_by_robot"] = counts.get("views_covered_by_robot", 0) + 1
            continue
        ss = supersample_factor(H, patch.size_px, patch.max_supersample)
        cut = warp_patch(image, H, patch.size_px, ss)
        uv = {m: map_points(g.H_img_robot @ A, centre)[0][0] for m, g in maps.items()}
        corrected = maps["corrected"]
        offset_m = np.hypot(*(uv["corrected"] - pp)) * corrected.gsd_m
        yield cut, {"poi_id": ids[k], "dt_poi_s": float(t_poi[k]), "in_view": 1.0,
                    "robot_offset_m": float(np.hypot(wx[k] - x_m, wy[k] - y_m)),
                    "distance_m": float(np.hypot(corrected.altitude_m, offset_m)),
                    "u_px": float(uv[config.scale_method][0]),
                    "v_px": float(uv[config.scale_method][1]), "supersample": ss,
                    "covered": covered, "gsd_m": corrected.gsd_m,
                    "gsd_paper_m": maps["paper"].gsd_m, "altitude_m": corrected.altitude_m,
                    "marker_perimeter_px": fix.perimeter_px,
                    "paper_shift_m": float(np.hypot(*(uv["paper"] - uv["corrected"]))
                                           * corrected.gsd_m)}


def iter_rgb_frames(path: Path) -> Iterator[np.ndarray]:
    """(H, W, 3) RGB uint8 frames of a video, in order."""
    capture = cv2.VideoCapture(str(path))
    if not capture.isOpened():
        raise PatchError(f"OpenCV cannot open the video {path}")
    try:
        while True:
            ok, frame = capture.read()
            if not ok:
                return
            yield cv2.cvtColor(frame, cv2.COLOR_BGR2RGB)
    finally:
        capture.release()


def marker_modules(dictionary: str) -> int:
    """Cells across a marker of an ArUco dictionary: its bits plus a one-cell border each side."""
    return read_marker_dictionary(dictionary).markerSize + 2


def locate_marker(gray: np.ndarray, detector: cv2.aruco.ArucoDetector,
                  config: UavConfig) -> MarkerFix | None:
    """The marker of an (H, W) uint8 frame; None when not found.

    Detected by ArUco, its outer edges refined for the perimeter (scale, range) and centre
    (:func:`refine_marker_edges`), its pattern aligned for the orientation
    (:func:`align_marker_pattern`; the edges' own when the alignment fails).

    Raises :class:`PatchError` when it is found but its edges cannot be refined.
    """
    found = detect_marker(gray, detector, config.marker_id, config.upsample)
    if found is None:
        return None
    # only the marker's surroundings are linearised and searched: a tenth of a frame's work
    reach = 2 * marker_perimeter_px(found) / 4
    x0, y0 = (max(0, int(v)) for v in found.min(axis=0) - reach)
    x1, y1 = (int(v) + 1 for v in found.max(axis=0) + reach)
    linear = srgb_to_linear(gray[y0:y1, x0:x1])
    local = found - [x0, y0]
    corners, _ = refine_marker_edges(linear, local, marker_modules(config.marker_dictionary))
    aligned = align_marker_pattern(linear, corners, config.marker_dictionary, config.marker_id)
    best = corners if aligned is None else aligned
    return fit_marker(best + [x0, y0], config.marker_side_m, config.marker_yaw_rad,
                      config.marker_xy_m)


def session_views(video: DroneVideo, offset_s: float, track: RobotTrack, pois: pd.DataFrame,
                  patch: PatchGeometry, config: UavConfig, counts: dict[str, int]
                  ) -> Iterator[tuple[np.ndarray, dict[str, Any]]]:
    """Every drone view of one session's video; ``offset_s`` is its clock offset (``t_robot =
    t_drone + offset_s``). ``counts`` gains the frames used and each reason a frame or view was
    skipped."""
    detector = make_marker_detector(config.marker_dictionary)
    t0, t1 = track.span
    for k, image in enumerate(iter_rgb_frames(video.path)):
        counts["frames_total"] = counts.get("frames_total", 0) + 1
        t = video.start_time_s + k / video.fps + offset_s
        if not (t0 <= t <= t1):
            counts["frames_outside_rtk"] = counts.get("frames_outside_rtk", 0) + 1
            continue
        try:
            fix = locate_marker(cv2.cvtColor(image, cv2.COLOR_RGB2GRAY), detector, config)
        except PatchError:
            counts["frames_marker_unrefined"] = counts.get("frames_marker_unrefined", 0) + 1
            continue
        if fix is None:
            counts["frames_without_marker"] = counts.get("frames_without_marker", 0) + 1
            continue
        counts["frames_used"] = counts.get("frames_used", 0) + 1
        (x, y), heading = track.position_at(t)[0], float(track.heading_at(t)[0])
        straight = track.is_straight(t)
        for cut, fields in frame_views(image, fix, video.camera_matrix, float(x), float(y),
                                       heading, pois, patch, config, counts):
            fields.update(t_frame=t, frame=k, straight=straight,
                          dt_poi_s=fields["dt_poi_s"] - t)
            yield cut, fields
