"""The drone video's clock offset to the robot clock, found from the robot's ArUco marker.

The paper synchronised the drone video by hand, from the frame where the robot starts to move.
Here it is automatic, with sub-frame precision even at 0.5–1 fps, as follows.

1. Marker: the ArUco marker (DICT_4X4_50 id 0, 0.35 m side) is detected in every frame of
   ``data/raw/<session>/drone/video.mp4`` (retried on a 2× upsampled frame: at low resolution a
   module is about two pixels); frames without it are counted.
2. Ego-motion: the drone lags behind the robot and drifts in the wind, so the marker's image
   motion is the robot's minus the drone's. Each frame is registered onto a keyframe through the
   ground, with the robot masked out: ORB matches and a MAGSAC homography, refined by pyramidal
   Lucas–Kanade on the keyframe's corners. Keyframes are chained, so every marker position lands
   in one ground-fixed image frame (a broken chain starts a new segment).
3. Parallax: the marker is 0.83 m above the ground, so the ground point behind it is moved toward
   the nadir by ``h / A`` (``A``: camera height above the ground, from the marker's perimeter,
   1.4 m at depth ``A − h``); metres per pixel follow from the same perimeter.
4. Offset: for a candidate offset ``δ`` the marker track at ``t_drone + δ`` is compared with the
   RTK track (interpolated) after a least-squares 2-D similarity per segment (rotation,
   translation, scale: the image axes are neither east nor metric exactly). A coarse grid over
   every offset that keeps the moving part of the track inside the RTK recording, then a bounded
   1-D minimisation; the robot moves 1.5 m/s, so position misfit resolves milliseconds.
5. Confidence: residual RMS (m), frames used, fitted scale, and a standard error from the cost
   curvature (Gauss–Newton, inflated for correlated residuals). A session that fails a check is
   reported as failed with its reason, never as a silent number.

Time convention (DESIGN.md): ``t_robot = t_drone + offset_s``. Output: ``data/sync.yaml``.
This module knows nothing of the simulator: it reads ``data/raw`` and ``data/interim`` only.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pandas as pd
import yaml
from scipy import optimize
from tqdm.auto import tqdm

from uavterrain import paths

VIDEO_FILE, VIDEO_META = "drone/video.mp4", "drone/video.yaml"
SYNC_FILE = "sync.yaml"
METHOD = ("aruco marker track in a ground-registered frame (ORB+MAGSAC homography, LK refined), "
          "height-corrected; similarity-aligned to the RTK track over the offset")
#: offsets closer than this to the best one belong to its basin, not to a rival minimum
BASIN_S = 3.0
#: the coarse search fits at most this many frames per candidate (evenly spread)
COARSE_MAX_FRAMES = 400


class SyncError(RuntimeError):
    """A drone video cannot be synchronised (missing files, bad parameters, a failed check)."""


@dataclass(frozen=True)
class SyncConfig:
    """``params.yaml`` ``sync`` (its ``attitude`` part belongs to :mod:`uavterrain.attitude`)."""

    marker_dictionary: str        # cv2.aruco predefined dictionary name
    marker_id: int
    marker_side_m: float          # black square, border included
    marker_height_m: float        # marker plane above the ground at rest
    upsample: int                 # retry factor for frames where the marker is not found
    mask_radius_m: float          # ground registration ignores this disc around the marker
    max_features: int             # ORB features per frame
    min_inliers: int              # a registration with fewer homography inliers fails
    keyframe_overlap: float       # a new keyframe when less of the old one stays in view
    coarse_step_s: float          # grid step of the coarse offset search
    min_speed_mps: float          # marker speed above which a frame counts as moving
    min_motion_overlap: float     # share of the moving frames an offset must keep in the RTK span
    min_frames: int               # fewest aligned frames for an estimate
    max_residual_m: float         # an aligned track RMS above this fails
    max_scale_error: float        # |fitted scale − 1| above this fails (marker scale is wrong)
    max_ambiguity: float          # best / second-best basin RMS above this fails

    @classmethod
    def from_params(cls, section: Mapping[str, Any]) -> SyncConfig:
        groups = {"marker": ("dictionary", "id", "side_m", "height_m", "upsample"),
                  "registration": ("mask_radius_m", "max_features", "min_inliers",
                                   "keyframe_overlap"),
                  "offset": ("coarse_step_s", "min_speed_mps", "min_motion_overlap",
                             "min_frames", "max_residual_m", "max_scale_error", "max_ambiguity")}
        values: dict[str, Any] = {}
        for group, keys in groups.items():
            part = section.get(group) if isinstance(section, Mapping) else None
            if not isinstance(part, Mapping) or set(part) != set(keys):
                raise SyncError(f"params sync.{group} must hold exactly {list(keys)}, got {part!r}")
            for key in keys:
                name = f"marker_{key}" if group == "marker" and key != "upsample" else key
                values[name] = part[key]
        if not hasattr(cv2.aruco, str(values["marker_dictionary"])):
            raise SyncError(f"params sync.marker.dictionary: no ArUco dictionary "
                            f"{values['marker_dictionary']!r}")
        for name, value in values.items():
            if name == "marker_dictionary":
                continue
            integer = name in ("marker_id", "upsample", "max_features", "min_inliers", "min_frames")
            ok = (not isinstance(value, bool) and isinstance(value, int if integer else (int, float))
                  and (value >= 0 if name == "marker_id" else value > 0))
            if not ok:
                raise SyncError(f"params sync: {name} must be a {'n integer' if integer else ' number'}"
                                f" > 0, got {value!r}")
            values[name] = int(value) if integer else float(value)
        return cls(**values)


@dataclass(frozen=True)
class DroneVideo:
    path: Path
    fps: float
    start_time_s: float           # drone clock at frame 0; frame k at start + k / fps
    camera_matrix: np.ndarray     # (3, 3) intrinsics of the video frames


def read_drone_video(session_dir: Path) -> DroneVideo:
    """The drone video of a session folder and its ``video.yaml`` (fps, intrinsics, start)."""
    video, meta_path = Path(session_dir) / VIDEO_FILE, Path(session_dir) / VIDEO_META
    if not video.is_file() or not meta_path.is_file():
        raise SyncError(f"no drone video: expected {video} and {meta_path.name}")
    try:
        meta = yaml.safe_load(meta_path.read_text(encoding="utf-8"))
        K = np.asarray(meta["camera_matrix"], dtype=np.float64)
        fps, start = float(meta["fps"]), float(meta["start_time_s"])
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError) as err:
        raise SyncError(f"{meta_path}: needs fps, start_time_s and camera_matrix ({err})") from err
    if K.shape != (3, 3) or not fps > 0:
        raise SyncError(f"{meta_path}: camera_matrix must be 3×3 and fps > 0")
    return DroneVideo(video, fps, start, K)


def iter_gray_frames(path: Path) -> Iterator[np.ndarray]:
    """(H, W) uint8 grey frames of a video, in order."""
    capture = cv2.VideoCapture(str(path))
    if not capture.isOpened():
        raise SyncError(f"OpenCV cannot open the video {path}")
    try:
        while True:
            ok, frame = capture.read()
            if not ok:
                return
            yield cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
    finally:
        capture.release()


def make_marker_detector(dictionary: str) -> cv2.aruco.ArucoDetector:
    """An ArUco detector tuned for small markers (a few pixels per module)."""
    params = cv2.aruco.DetectorParameters()
    # sample each bit at its cell's centre, many pixels per cell: blurred 2-px modules decode
    params.perspectiveRemovePixelPerCell = 8
    params.perspectiveRemoveIgnoredMarginPerCell = 0.3
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    return cv2.aruco.ArucoDetector(
        cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary)), params)


def detect_marker(gray: np.ndarray, detector: cv2.aruco.ArucoDetector, marker_id: int,
                  upsample: int = 2) -> np.ndarray | None:
    """(4, 2) pixel corners of marker ``marker_id`` in a grey frame, or None when not found.

    Tried at full resolution, then upsampled; of several detections the largest is kept (a false
    positive in ground texture is small).
    """
    for factor in dict.fromkeys((1, upsample)):
        image = gray if factor == 1 else cv2.resize(gray, None, fx=factor, fy=factor,
                                                     interpolation=cv2.INTER_CUBIC)
        corners, ids, _ = detector.detectMarkers(image)
        hits = [c.reshape(4, 2).astype(np.float64) for c, i in
                zip(corners, np.ravel(ids) if ids is not None else []) if i == marker_id]
        if hits:
            best = max(hits, key=marker_perimeter_px)
            # pixel centres at integers: x_src = (x_dst + 0.5) / factor − 0.5
            return (best + 0.5) / factor - 0.5
    return None


def marker_perimeter_px(corners: np.ndarray) -> float:
    c = np.asarray(corners, dtype=np.float64)
    return float(np.linalg.norm(np.roll(c, -1, axis=0) - c, axis=1).sum())


@dataclass
class _Keyframe:
    gray: np.ndarray
    keypoints: tuple
    descriptors: np.ndarray | None
    corners: np.ndarray           # (K, 1, 2) float32 Shi–Tomasi corners off the robot
    H_ref_key: np.ndarray         # (3, 3) keyframe pixels -> segment reference pixels


class GroundRegistration:
    """Homographies of successive frames onto one ground-fixed reference, through keyframes."""

    def __init__(self, config: SyncConfig) -> None:
        self.config = config
        self.orb = cv2.ORB_create(nfeatures=config.max_features, fastThreshold=10)
        self.matcher = cv2.BFMatcher(cv2.NORM_HAMMING)
        self.key: _Keyframe | None = None
        self.segment = -1

    def _keyframe(self, gray: np.ndarray, mask: np.ndarray, H_ref: np.ndarray) -> _Keyframe:
        keypoints, descriptors = self.orb.detectAndCompute(gray, mask)
        corners = cv2.goodFeaturesToTrack(gray, 500, 0.01, 7, mask=mask)
        return _Keyframe(gray, keypoints, descriptors,
                         np.zeros((0, 1, 2), np.float32) if corners is None else corners, H_ref)

    def _match(self, gray: np.ndarray, mask: np.ndarray) -> np.ndarray | None:
        """(3, 3) frame -> keyframe homography from ORB matches, or None."""
        keypoints, descriptors = self.orb.detectAndCompute(gray, mask)
        key = self.key
        if descriptors is None or key.descriptors is None or len(keypoints) < 2:
            return None
        pairs = self.matcher.knnMatch(descriptors, key.descriptors, k=2)
        good = [p[0] for p in pairs if len(p) == 2 and p[0].distance < 0.8 * p[1].distance]
        if len(good) < self.config.min_inliers:
            return None
        src = np.float32([keypoints[m.queryIdx].pt for m in good])
        dst = np.float32([key.keypoints[m.trainIdx].pt for m in good])
        H, inliers = cv2.findHomography(src, dst, cv2.USAC_MAGSAC, 2.0)
        if H is None or int(inliers.sum()) < self.config.min_inliers:
            return None
        return H

    def _refine(self, gray: np.ndarray, mask: np.ndarray, H: np.ndarray) -> np.ndarray:
        """Sub-pixel refinement: keyframe corners tracked by LK from their predicted places."""
        key = self.key
        if len(key.corners) < self.config.min_inliers:
            return H
        guess = cv2.perspectiveTransform(key.corners, np.linalg.inv(H)).astype(np.float32)
        tracked, status, _ = cv2.calcOpticalFlowPyrLK(
            key.gray, gray, key.corners, guess.copy(), winSize=(15, 15), maxLevel=2,
            flags=cv2.OPTFLOW_USE_INITIAL_FLOW)
        ok = status.ravel() == 1
        xy = np.rint(tracked.reshape(-1, 2)).astype(int)
        inside = ((xy[:, 0] >= 0) & (xy[:, 0] < gray.shape[1]) & (xy[:, 1] >= 0)
                  & (xy[:, 1] < gray.shape[0]))
        ok &= inside
        ok[inside] &= mask[xy[inside, 1], xy[inside, 0]] > 0
        if ok.sum() < self.config.min_inliers:
            return H
        refined, inliers = cv2.findHomography(tracked[ok], key.corners[ok], cv2.USAC_MAGSAC, 1.0)
        if refined is None or int(inliers.sum()) < self.config.min_inliers:
            return H
        return refined

    def add(self, gray: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, int]:
        """(3, 3) frame -> reference homography of the next frame, and its segment number."""
        H = self._match(gray, mask) if self.key is not None else None
        if H is None:
            self.segment += 1
            self.key = self._keyframe(gray, mask, np.eye(3))
            return np.eye(3), self.segment
        H = self._refine(gray, mask, H)
        H_ref = self.key.H_ref_key @ H
        h, w = gray.shape
        centre = cv2.perspectiveTransform(np.float32([[[w / 2, h / 2]]]), H)[0, 0]
        overlap = (1 - abs(centre[0] - w / 2) / w) * (1 - abs(centre[1] - h / 2) / h)
        if overlap < self.config.keyframe_overlap:
            self.key = self._keyframe(gray, mask, H_ref)
        return H_ref / H_ref[2, 2], self.segment


@dataclass
class MarkerTrack:
    """The marker through a drone video, in a ground-fixed frame (ENU-handed, metres)."""

    t_drone: np.ndarray       # (N,) s, drone clock, every frame
    corners_px: np.ndarray    # (N, 4, 2) detected corners (NaN: not detected)
    xy_m: np.ndarray          # (N, 2) marker ground position per segment frame (NaN: none)
    segment: np.ndarray       # (N,) registration segment of each frame
    altitude_m: np.ndarray    # (N,) camera height above the ground under the marker (NaN)

    @property
    def detected(self) -> np.ndarray:
        return np.isfinite(self.corners_px[:, 0, 0])

    @property
    def frames_total(self) -> int:
        return len(self.t_drone)


def _local_scale(H: np.ndarray, p: np.ndarray) -> float:
    """Area scale factor (square root of the Jacobian determinant) of ``H`` at pixel ``p``."""
    eps = 0.5
    q = cv2.perspectiveTransform(np.float64([[p, p + [eps, 0], p + [0, eps]]]), H)[0]
    return math.sqrt(abs(np.cross(q[1] - q[0], q[2] - q[0]))) / eps


def track_marker(video: DroneVideo, config: SyncConfig, progress: bool = False) -> MarkerTrack:
    """Detect the marker and register the ground in every frame; see the module docstring."""
    detector = make_marker_detector(config.marker_dictionary)
    registration = GroundRegistration(config)
    f = float(np.sqrt(video.camera_matrix[0, 0] * video.camera_matrix[1, 1]))
    principal = video.camera_matrix[:2, 2]
    corners, ref_px, nadir_px, gsd, segments, altitude = [], [], [], [], [], []
    last_centre, last_radius = None, None
    for gray in tqdm(iter_gray_frames(video.path), desc=video.path.parent.parent.name,
                     unit="frame", disable=not progress):
        found = detect_marker(gray, detector, config.marker_id, config.upsample)
        mask = np.full(gray.shape, 255, np.uint8)
        if found is not None:
            last_centre = found.mean(axis=0)
            depth = f * 4 * config.marker_side_m / marker_perimeter_px(found)
            altitude.append(depth + config.marker_height_m)
            last_radius = config.mask_radius_m * f / altitude[-1]
        else:
            altitude.append(np.nan)
        if last_centre is not None:
            # the robot moves against the ground: its pixels must not vote for the ego-motion
            cv2.circle(mask, tuple(int(v) for v in np.rint(last_centre)), int(last_radius), 0, -1)
        H_ref, seg = registration.add(gray, mask)
        segments.append(seg)
        corners.append(np.full((4, 2), np.nan) if found is None else found)
        if found is None:
            ref_px.append((np.nan, np.nan)), nadir_px.append((np.nan, np.nan)), gsd.append(np.nan)
            continue
        pts = cv2.perspectiveTransform(np.float64([[found.mean(axis=0), principal]]), H_ref)[0]
        ref_px.append(pts[0]), nadir_px.append(pts[1])
        gsd.append(altitude[-1] / f / _local_scale(H_ref, found.mean(axis=0)))
    n = len(corners)
    if n == 0:
        raise SyncError(f"{video.path}: the video has no readable frame")
    ground, nadir = np.asarray(ref_px, float), np.asarray(nadir_px, float)
    altitude_m, segment, gsd_m = np.asarray(altitude), np.asarray(segments), np.asarray(gsd)
    # the marker sits h above the ground: its ground-plane image point lies too far from nadir
    marker_px = nadir + (ground - nadir) * (1 - config.marker_height_m / altitude_m)[:, None]
    xy = np.full((n, 2), np.nan)
    for s in np.unique(segment):
        rows = (segment == s) & np.isfinite(gsd_m)
        if rows.any():
            # image y points down: flip it so the track is ENU-handed (a rotation away from ENU)
            xy[rows] = np.median(gsd_m[rows]) * marker_px[rows] * [1.0, -1.0]
    t = video.start_time_s + np.arange(n) / video.fps
    return MarkerTrack(t, np.stack(corners), xy, segment, altitude_m)


@dataclass
class AlignmentFit:
    rms_m: float
    scale: float              # median over segments of |a| (marker metres -> RTK metres)
    frames: int
    residual_m: np.ndarray    # (frames, 2)
    aligned_m: np.ndarray     # (frames, 2) marker positions mapped into ENU
    rows: np.ndarray          # (frames,) indices into the track


def fit_similarity(src: np.ndarray, dst: np.ndarray) -> tuple[complex, complex]:
    """Least-squares 2-D similarity ``dst ≈ a · src + b`` of complex points (N,) -> (a, b).

    ``|a|`` is the scale, ``arg a`` the rotation (no reflection).

    >>> a, b = fit_similarity(np.array([0, 1, 1j]), np.array([1, 1 + 2j, -1]))
    >>> round(abs(a), 9), round(np.angle(a) / np.pi * 180, 6), complex(np.round(b, 9))
    (2.0, 90.0, (1+0j))
    """
    mu_s, mu_d = src.mean(), dst.mean()
    s, d = src - mu_s, dst - mu_d
    a = np.vdot(s, d) / max(np.vdot(s, s).real, 1e-300)
    return complex(a), complex(mu_d - a * mu_s)


def align_tracks(offset_s: float, track: MarkerTrack, rtk_t: np.ndarray, rtk_xy: np.ndarray,
                 rows: np.ndarray | None = None) -> AlignmentFit:
    """The marker track at ``t_drone + offset_s`` fitted onto the RTK track, one similarity per
    segment. ``rows``: frames to use (default: every located frame within the RTK span)."""
    t = track.t_drone + offset_s
    if rows is None:
        rows = np.flatnonzero(np.isfinite(track.xy_m[:, 0]) & (t >= rtk_t[0]) & (t <= rtk_t[-1]))
    z_rtk = np.interp(t[rows], rtk_t, rtk_xy[:, 0]) + 1j * np.interp(t[rows], rtk_t, rtk_xy[:, 1])
    z_marker = track.xy_m[rows, 0] + 1j * track.xy_m[rows, 1]
    aligned = np.full(len(rows), np.nan + 0j)
    scales = []
    for s in np.unique(track.segment[rows]):
        part = track.segment[rows] == s
        if part.sum() < 3:
            continue  # a similarity fits any two points: they would only shrink the residual
        a, b = fit_similarity(z_marker[part], z_rtk[part])
        aligned[part] = a * z_marker[part] + b
        scales.append(abs(a))
    keep = np.isfinite(aligned)
    res = (z_rtk - aligned)[keep]
    rms = float(np.sqrt(np.mean(np.abs(res) ** 2))) if keep.any() else math.inf
    return AlignmentFit(rms, float(np.median(scales)) if scales else math.nan, int(keep.sum()),
                        np.column_stack([res.real, res.imag]),
                        np.column_stack([aligned[keep].real, aligned[keep].imag]), rows[keep])


def moving_frames(track: MarkerTrack, min_speed_mps: float) -> np.ndarray:
    """(N,) bool: located frames whose marker moves faster than ``min_speed_mps`` over ≥ 1 s.

    A span of at least a second keeps detection jitter at high frame rates from looking like
    motion.
    """
    moving = np.zeros(track.frames_total, bool)
    located = np.isfinite(track.xy_m[:, 0])
    for s in np.unique(track.segment[located]):
        rows = np.flatnonzero(located & (track.segment == s))
        t, xy = track.t_drone[rows], track.xy_m[rows]
        ahead = np.searchsorted(t, t + 1.0 - 1e-9)
        has = ahead < len(rows)
        speed = np.zeros(len(rows))
        speed[has] = (np.linalg.norm(xy[ahead[has]] - xy[has], axis=1)
                      / (t[ahead[has]] - t[has]))
        fast = speed > min_speed_mps
        # a step is motion for both of its ends
        moving[rows[fast]] = True
        moving[rows[ahead[has & fast]]] = True
    return moving


@dataclass
class OffsetEstimate:
    offset_s: float             # t_robot = t_drone + offset_s
    stderr_s: float             # from the cost curvature, inflated for correlated residuals
    residual_m: float           # RMS of the aligned track
    frames_used: int
    outliers: int               # frames dropped as outliers before the final fit
    scale: float                # fitted similarity scale (1: the marker's metres are right)
    ambiguity: float            # best RMS / best RMS outside the minimum's basin
    grid_s: np.ndarray          # (G,) coarse candidate offsets
    grid_rms_m: np.ndarray      # (G,) their RMS (NaN: not a valid candidate)
    fit: AlignmentFit


def _sse(offset_s: float, track: MarkerTrack, rtk_t: np.ndarray, rtk_xy: np.ndarray,
         rows: np.ndarray) -> float:
    fit = align_tracks(offset_s, track, rtk_t, rtk_xy, rows)
    return float(np.sum(fit.residual_m ** 2)) if fit.frames else math.inf


def estimate_offset(track: MarkerTrack, rtk_t: np.ndarray, rtk_xy: np.ndarray,
                    config: SyncConfig) -> OffsetEstimate:
    """The clock offset aligning the marker track with the RTK track (``rtk_t`` (M,) s robot
    clock, ``rtk_xy`` (M, 2) ENU m); raises :class:`SyncError` when nothing can be estimated."""
    located = np.isfinite(track.xy_m[:, 0])
    moving = moving_frames(track, config.min_speed_mps)
    if located.sum() < config.min_frames:
        raise SyncError(f"the marker is located in {located.sum()} of {track.frames_total} frames "
                        f"(at least {config.min_frames} needed)")
    if not moving.any():
        raise SyncError(f"the marker never moves faster than {config.min_speed_mps} m/s: no "
                        "motion to align")
    t_loc = track.t_drone[located]
    step = config.coarse_step_s
    grid = np.arange(rtk_t[0] - t_loc[-1], rtk_t[-1] - t_loc[0] + step, step)
    thin = np.flatnonzero(located)
    thin = thin[np.linspace(0, len(thin) - 1, min(len(thin), COARSE_MAX_FRAMES)).astype(int)]
    rms = np.full(len(grid), np.nan)
    for i, offset in enumerate(grid):
        t = track.t_drone + offset
        inside = (t >= rtk_t[0]) & (t <= rtk_t[-1])
        if (inside & moving).sum() < config.min_motion_overlap * moving.sum():
            continue
        rows = thin[inside[thin]]
        if len(rows) >= min(config.min_frames, len(thin)):
            rms[i] = align_tracks(offset, track, rtk_t, rtk_xy, rows).rms_m
    if not np.isfinite(rms).any():
        raise SyncError(f"no offset keeps {config.min_motion_overlap:.0%} of the marker's motion "
                        f"inside the RTK recording ({rtk_t[-1] - rtk_t[0]:.1f} s of fixes, "
                        f"{t_loc[-1] - t_loc[0]:.1f} s of video)")
    best = int(np.nanargmin(rms))
    valid = np.flatnonzero(np.isfinite(rms))
    if best in (valid[0], valid[-1]):
        raise SyncError(f"the best offset {grid[best]:.2f} s lies at the edge of the searchable "
                        f"range [{grid[valid[0]]:.2f}, {grid[valid[-1]]:.2f}] s")
    rivals = np.isfinite(rms) & (np.abs(grid - grid[best]) > BASIN_S)
    ambiguity = float(rms[best] / np.nanmin(rms[rivals])) if rivals.any() else 0.0

    margin = 2 * step
    t = track.t_drone + grid[best]
    rows = np.flatnonzero(located & (t >= rtk_t[0] + margin) & (t <= rtk_t[-1] - margin))
    outliers = 0
    for _ in range(2):
        # minimise over the step from the coarse best: Brent's tolerance is relative to |x|,
        # and offsets between clocks can be ~1e9 s
        result = optimize.minimize_scalar(
            lambda d: _sse(grid[best] + d, track, rtk_t, rtk_xy, rows),
            bounds=(-margin, margin), method="bounded", options={"xatol": 1e-5})
        offset = float(grid[best] + result.x)
        fit = align_tracks(offset, track, rtk_t, rtk_xy, rows)
        distance = np.linalg.norm(fit.residual_m, axis=1)
        # a false detection or a slipped registration: far outside the residual's spread
        bad = distance > max(4.0 * np.median(distance), 0.05)
        if not bad.any():
            break
        outliers += int(bad.sum())
        rows = fit.rows[~bad]
    fit = align_tracks(offset, track, rtk_t, rtk_xy, rows)
    return OffsetEstimate(offset, _stderr(offset, track, rtk_t, rtk_xy, fit), fit.rms_m,
                          fit.frames, outliers, fit.scale, ambiguity, grid, rms, fit)


def _stderr(offset: float, track: MarkerTrack, rtk_t: np.ndarray, rtk_xy: np.ndarray,
            fit: AlignmentFit, h: float = 0.02) -> float:
    """Gauss–Newton standard error of the offset: var = 2σ² / J'' (J: sum of squares)."""
    j0, jp, jm = (_sse(offset + d, track, rtk_t, rtk_xy, fit.rows) for d in (0.0, h, -h))
    curvature = (jp + jm - 2 * j0) / h**2
    params = 4 * len(np.unique(track.segment[fit.rows])) + 1
    dof = 2 * fit.frames - params
    if not curvature > 0 or dof <= 0:
        return math.inf
    sigma2 = j0 / dof
    # neighbouring frames share registration drift and RTK multipath: fewer independent samples
    r = fit.residual_m
    rho = np.mean([np.corrcoef(r[:-1, i], r[1:, i])[0, 1] for i in (0, 1)]) if len(r) > 3 else 0.0
    inflation = math.sqrt((1 + rho) / (1 - rho)) if np.isfinite(rho) and 0 < rho < 1 else 1.0
    return float(math.sqrt(2 * sigma2 / curvature) * inflation)


def check_estimate(estimate: OffsetEstimate, config: SyncConfig) -> list[str]:
    """Reasons to reject an estimate (empty when it passes every check)."""
    problems = []
    if estimate.frames_used < config.min_frames:
        problems.append(f"only {estimate.frames_used} frames aligned (at least "
                        f"{config.min_frames} needed)")
    if not estimate.residual_m <= config.max_residual_m:
        problems.append(f"aligned track residual {estimate.residual_m:.3f} m exceeds "
                        f"{config.max_residual_m} m")
    if not abs(estimate.scale - 1) <= config.max_scale_error:
        problems.append(f"fitted scale {estimate.scale:.3f} is not within {config.max_scale_error}"
                        " of the marker's (wrong marker size or intrinsics?)")
    if estimate.ambiguity > config.max_ambiguity:
        problems.append(f"ambiguous: another offset {BASIN_S} s or more away fits almost as well "
                        f"(RMS ratio {estimate.ambiguity:.2f} > {config.max_ambiguity})")
    if not np.isfinite(estimate.stderr_s):
        problems.append("the cost has no curvature at its minimum: the offset is not determined")
    return problems


@dataclass
class SessionSync:
    """One session's synchronisation: the estimate, or why there is none."""

    session: str
    status: str                          # ok | failed
    reason: str | None = None
    frames_total: int = 0
    frames_tracked: int = 0
    seconds: float = 0.0
    fps: float | None = None
    estimate: OffsetEstimate | None = None
    track: MarkerTrack | None = field(default=None, repr=False)

    def to_dict(self) -> dict[str, Any]:
        e = self.estimate if self.status == "ok" else None
        return {
            "status": self.status,
            "offset_s": None if e is None else round(e.offset_s, 6),
            "stderr_s": None if e is None else round(e.stderr_s, 6),
            "residual_m": None if e is None else round(e.residual_m, 5),
            "frames_tracked": self.frames_tracked, "frames_total": self.frames_total,
            "frames_used": None if e is None else e.frames_used,
            "outliers": None if e is None else e.outliers,
            "scale": None if e is None else round(e.scale, 5),
            "ambiguity": None if e is None else round(e.ambiguity, 5),
            "fps": self.fps, "seconds": round(self.seconds, 2),
            "method": METHOD, "reason": self.reason,
        }


def read_rtk_track(interim_dir: Path, session: str) -> tuple[np.ndarray, np.ndarray]:
    """(M,) s and (M, 2) m of a session's ingested RTK table, finite rows only."""
    path = Path(interim_dir) / session / "rtk.parquet"
    if not path.is_file():
        raise SyncError(f"no RTK table at {path}; run the ingest stage")
    rtk = pd.read_parquet(path, columns=["t", "x", "y"]).dropna().sort_values("t")
    if len(rtk) < 2:
        raise SyncError(f"{path}: fewer than two RTK fixes")
    return rtk["t"].to_numpy(np.float64), rtk[["x", "y"]].to_numpy(np.float64)


def sync_session(session: str, session_dir: Path, interim_dir: Path, config: SyncConfig,
                 progress: bool = False) -> SessionSync:
    """Track, align and check one session; a failure is returned, not raised."""
    started = time.perf_counter()
    result = SessionSync(session, "failed")
    try:
        video = read_drone_video(session_dir)
        result.fps = video.fps
        rtk_t, rtk_xy = read_rtk_track(interim_dir, session)
        result.track = track_marker(video, config, progress)
        result.frames_total = result.track.frames_total
        result.frames_tracked = int(result.track.detected.sum())
        result.estimate = estimate_offset(result.track, rtk_t, rtk_xy, config)
        problems = check_estimate(result.estimate, config)
        result.status = "failed" if problems else "ok"
        result.reason = "; ".join(problems) or None
        if problems:
            result.reason += f" (rejected offset {result.estimate.offset_s:.3f} s)"
    except SyncError as err:
        result.reason = str(err)
    result.seconds = time.perf_counter() - started
    return result


def write_sync_yaml(results: list[SessionSync], path: Path) -> Path:
    """``data/sync.yaml``: the convention, then one entry per session."""
    doc = {"convention": "t_robot = t_drone + offset_s (seconds)",
           "sessions": {r.session: r.to_dict() for r in results}}
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(doc, sort_keys=False, allow_unicode=True), encoding="utf-8")
    return path


def sync_sessions(section: Mapping[str, Any], *, raw_dir: Path | None = None,
                  interim_dir: Path | None = None, output: Path | None = None,
                  progress: bool = True) -> list[SessionSync]:
    """The sync stage's clock part: every ingested session's offset into ``data/sync.yaml``."""
    from uavterrain.sessions import IngestError, discover_sessions

    config = SyncConfig.from_params(section)
    raw_dir = Path(raw_dir) if raw_dir is not None else paths.raw_dir()
    interim_dir = Path(interim_dir) if interim_dir is not None else paths.data_dir() / "interim"
    try:
        sources = discover_sessions(raw_dir)
    except IngestError as err:
        raise SyncError(str(err)) from err
    results = [sync_session(s.name, s.folder, interim_dir, config, progress) for s in sources
               if (interim_dir / s.name).is_dir()]
    if not results:
        raise SyncError(f"no session of {raw_dir} has been ingested into {interim_dir}")
    write_sync_yaml(results, Path(output) if output is not None else paths.data_dir() / SYNC_FILE)
    return results


def read_clock_offset(session: str, path: Path | None = None) -> float:
    """The offset (s, ``t_robot = t_drone + offset``) of a session from ``data/sync.yaml``.

    Raises :class:`SyncError` for a session that is absent or whose synchronisation failed.
    """
    path = Path(path) if path is not None else paths.data_dir() / SYNC_FILE
    try:
        entry = yaml.safe_load(path.read_text(encoding="utf-8"))["sessions"][session]
    except (OSError, yaml.YAMLError, KeyError, TypeError) as err:
        raise SyncError(f"{path}: no synchronisation for session {session!r}; run the sync "
                        "stage") from err
    if entry.get("status") != "ok" or entry.get("offset_s") is None:
        raise SyncError(f"session {session}: drone clock synchronisation failed: "
                        f"{entry.get('reason')}")
    return float(entry["offset_s"])
