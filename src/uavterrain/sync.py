"""The drone video's clock offset to the robot clock, found from the robot's ArUco marker.

The paper synchronised the drone video by hand, from the frame where the robot starts to move.
Here it is automatic and sub-frame, even at 0.5–1 fps:

1. Marker: the ArUco marker (DICT_4X4_50 id 0, 0.35 m side) is detected in every frame of
   ``data/raw/<session>/drone/video.mp4`` (retried on a 2× upsampled frame: at low resolution
   a module is about two pixels); frames without it are counted.
2. Ego-motion: the drone lags behind the robot and drifts in the wind, so the marker's image
   motion is the robot's minus the drone's. Each frame is registered onto a keyframe (else the
   previous frame) through the ground, the robot masked out: ORB matches and a MAGSAC homography,
   refined by pyramidal Lucas–Kanade. Chaining puts every marker position in one ground-fixed
   image frame; a broken chain starts a new segment.
3. Parallax and metres: the marker is 0.83 m above the ground, so its ground-plane image point
   is pulled toward the nadir by ``h / A`` (``A``: camera height above the ground, from the
   marker's 1.4 m perimeter at depth ``A − h``); metres per pixel come from the same perimeter.
4. Evidence, two channels, both against robot-clock data at ``t_drone + δ``:
   *track*: the marker's ground track against the RTK track (interpolated), after a
   least-squares 2-D similarity (rotation, translation, scale) per piece of track;
   *heading*: the marker's angle in the image against the heading integrated from the IMU's
   z rate, after a constant per piece. Pieces are ``window_s`` windows of each registration
   segment: over a monocular chain on uneven ground, rotation and scale drift by about a degree
   and a few per cent per minute, and the heading reference (drone yaw, gyro bias) drifts too.
   The robot moves 1.5 m/s and spot-turns at 0.6 rad/s, so either misfit resolves milliseconds.
5. Offset: a coarse grid over every offset that keeps the moving part of the track inside the
   RTK recording (each channel's RMS relative to its best), then a bounded 1-D minimisation of
   Σ SSE/σ² with each channel's σ re-estimated from its residuals and gross outliers dropped.
6. Confidence: residual RMS (m, deg), frames used, fitted scale, both channels' own offsets, and
   a standard error from the cost curvature (Gauss–Newton, inflated for correlated residuals).
   A session that fails a check (too few frames, ambiguous minimum, large standard error,
   channels that disagree) is reported as failed with its reason, never as a silent number.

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
METHOD = ("ArUco marker in ground-registered drone frames (ORB + MAGSAC homography, LK refined, "
          "height-corrected) aligned over the offset with the RTK track (similarity per window) "
          "and the gyro heading (constant per window)")
#: offsets closer than this to the best one belong to its basin, not to a rival minimum
BASIN_S = 3.0
#: camera height assumed until the marker's perimeter gives one (Mavic flights: ~10 m), m
NOMINAL_ALTITUDE_M = 10.0
#: fewest frames of a piece of track that gets its own similarity
MIN_PIECE_FRAMES = 4
#: a residual beyond this many times the median residual is a gross error (false detection,
#: slipped registration), not noise
OUTLIER_FACTOR = 6.0
#: times the fine search may follow a minimum past its bracket
MAX_RECENTRE = 5
#: residual scales assumed before a fit measures them, and the least they may become
PRIOR_SIGMA = {"track": 0.05, "heading": math.radians(1.5)}
SIGMA_FLOOR = {"track": 0.01, "heading": math.radians(0.3)}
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
    ransac_threshold_m: float     # homography inlier threshold, as a ground distance
    window_s: float               # each window of the track gets its own similarity
    coarse_step_s: float          # grid step of the coarse offset search
    min_speed_mps: float          # marker speed above which a frame counts as moving
    min_motion_overlap: float     # share of the moving frames an offset must keep in the RTK span
    min_frames: int               # fewest aligned frames for an estimate
    max_residual_m: float         # a track channel whose RMS is above this is left out
    max_heading_residual_deg: float  # likewise for the heading channel
    max_stderr_s: float           # an estimate less certain than this fails
    max_ambiguity: float          # best / second-best basin cost above this fails

    @classmethod
    def from_params(cls, section: Mapping[str, Any]) -> SyncConfig:
        groups = {"marker": ("dictionary", "id", "side_m", "height_m", "upsample"),
                  "registration": ("mask_radius_m", "max_features", "min_inliers",
                                   "keyframe_overlap", "ransac_threshold_m"),
                  "offset": ("window_s", "coarse_step_s", "min_speed_mps", "min_motion_overlap",
                             "min_frames", "max_residual_m", "max_heading_residual_deg",
                             "max_stderr_s", "max_ambiguity")}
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
            integer = name in ("marker_id", "upsample", "max_features", "min_inliers",
                               "min_frames")
            kind = int if integer else (int, float)
            if (isinstance(value, bool) or not isinstance(value, kind)
                    or not (value >= 0 if name == "marker_id" else value > 0)):
                what = "an integer" if integer else "a number"
                raise SyncError(f"params sync: {name} must be {what} > 0, got {value!r}")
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


def _detect_near(gray: np.ndarray, detector: cv2.aruco.ArucoDetector, config: SyncConfig,
                 centre: np.ndarray | None, radius_px: float) -> np.ndarray | None:
    """:func:`detect_marker` in a window around the last sighting first (fast), then everywhere."""
    if centre is not None:
        x0, y0 = (max(0, int(v - radius_px)) for v in centre)
        x1, y1 = int(centre[0] + radius_px) + 1, int(centre[1] + radius_px) + 1
        found = detect_marker(gray[y0:y1, x0:x1], detector, config.marker_id, config.upsample)
        if found is not None:
            return found + [x0, y0]
    return detect_marker(gray, detector, config.marker_id, config.upsample)


def marker_perimeter_px(corners: np.ndarray) -> float:
    c = np.asarray(corners, dtype=np.float64)
    return float(np.linalg.norm(np.roll(c, -1, axis=0) - c, axis=1).sum())


@dataclass
class _Frame:
    """A registered frame that later frames may be registered onto."""

    gray: np.ndarray
    mask: np.ndarray
    keypoints: tuple
    descriptors: np.ndarray | None
    H_ref: np.ndarray                 # (3, 3) this frame's pixels -> segment reference pixels
    corners: np.ndarray | None = None  # (K, 1, 2) float32 Shi–Tomasi corners, made on demand

    def lk_corners(self) -> np.ndarray:
        if self.corners is None:
            found = cv2.goodFeaturesToTrack(self.gray, 500, 0.01, 7, mask=self.mask)
            self.corners = np.zeros((0, 1, 2), np.float32) if found is None else found
        return self.corners


class GroundRegistration:
    """Homographies of successive frames onto one ground-fixed reference, through keyframes.

    A frame is registered onto the current keyframe, else onto the previous frame (closer, so
    more overlap and less parallax); when neither works a new segment starts. ``add`` takes the
    robot mask (0 on the robot) and the RANSAC threshold in pixels.
    """

    def __init__(self, config: SyncConfig) -> None:
        self.config = config
        self.orb = cv2.ORB_create(nfeatures=config.max_features, fastThreshold=10)
        self.matcher = cv2.BFMatcher(cv2.NORM_HAMMING)
        self.key: _Frame | None = None
        self.prev: _Frame | None = None
        self.segment = -1

    def _match(self, frame: _Frame, onto: _Frame, threshold_px: float) -> np.ndarray | None:
        """(3, 3) frame -> ``onto`` homography from ORB matches, or None."""
        if frame.descriptors is None or onto.descriptors is None or len(frame.keypoints) < 2:
            return None
        pairs = self.matcher.knnMatch(frame.descriptors, onto.descriptors, k=2)
        good = [p[0] for p in pairs if len(p) == 2 and p[0].distance < 0.8 * p[1].distance]
        if len(good) < self.config.min_inliers:
            return None
        src = np.float32([frame.keypoints[m.queryIdx].pt for m in good])
        dst = np.float32([onto.keypoints[m.trainIdx].pt for m in good])
        H, inliers = cv2.findHomography(src, dst, cv2.USAC_MAGSAC, threshold_px)
        if H is None or int(inliers.sum()) < self.config.min_inliers:
            return None
        return H

    def _refine(self, frame: _Frame, onto: _Frame, H: np.ndarray,
                threshold_px: float) -> np.ndarray:
        """Sub-pixel refinement: ``onto``'s corners tracked by LK from their predicted places."""
        corners = onto.lk_corners()
        if len(corners) < self.config.min_inliers:
            return H
        guess = cv2.perspectiveTransform(corners, np.linalg.inv(H)).astype(np.float32)
        tracked, status, _ = cv2.calcOpticalFlowPyrLK(
            onto.gray, frame.gray, corners, guess.copy(), winSize=(15, 15), maxLevel=2,
            flags=cv2.OPTFLOW_USE_INITIAL_FLOW)
        xy = np.rint(tracked.reshape(-1, 2)).astype(int)
        h, w = frame.gray.shape
        ok = ((status.ravel() == 1) & (xy[:, 0] >= 0) & (xy[:, 0] < w) & (xy[:, 1] >= 0)
              & (xy[:, 1] < h))
        ok[ok] = frame.mask[xy[ok, 1], xy[ok, 0]] > 0
        if ok.sum() < self.config.min_inliers:
            return H
        refined, inliers = cv2.findHomography(tracked[ok], corners[ok], cv2.USAC_MAGSAC,
                                              threshold_px / 2)
        # where LK mostly fails (3-D canopy, parallax) the ORB estimate is the better one
        if refined is None or int(inliers.sum()) < max(self.config.min_inliers, ok.sum() / 2):
            return H
        return refined

    def add(self, gray: np.ndarray, mask: np.ndarray,
            threshold_px: float) -> tuple[np.ndarray, int]:
        """(3, 3) frame -> reference homography of the next frame, and its segment number."""
        keypoints, descriptors = self.orb.detectAndCompute(gray, mask)
        frame = _Frame(gray, mask, keypoints, descriptors, np.eye(3))
        onto, H = None, None
        candidates = [self.key] if self.prev is self.key else [self.key, self.prev]
        for candidate in (c for c in candidates if c is not None):
            H = self._match(frame, candidate, threshold_px)
            if H is not None:
                onto = candidate
                break
        if onto is None:
            self.segment += 1
            self.key = self.prev = frame
            return frame.H_ref, self.segment
        H = self._refine(frame, onto, H, threshold_px)
        H_ref = onto.H_ref @ H
        frame.H_ref = H_ref / H_ref[2, 2]
        h, w = gray.shape
        centre = cv2.perspectiveTransform(np.float32([[[w / 2, h / 2]]]), H)[0, 0]
        overlap = (1 - abs(centre[0] - w / 2) / w) * (1 - abs(centre[1] - h / 2) / h)
        if overlap < self.config.keyframe_overlap or onto is not self.key:
            self.key = frame
        self.prev = frame
        return frame.H_ref, self.segment


@dataclass
class MarkerTrack:
    """The marker through a drone video, in a ground-fixed frame (ENU-handed, metres)."""

    t_drone: np.ndarray       # (N,) s, drone clock, every frame
    corners_px: np.ndarray    # (N, 4, 2) detected corners (NaN: not detected)
    xy_m: np.ndarray          # (N, 2) marker ground position per segment frame (NaN: none)
    segment: np.ndarray       # (N,) registration segment of each frame
    altitude_m: np.ndarray    # (N,) camera height above the ground under the marker (NaN)

    @property
    def angle_rad(self) -> np.ndarray:
        """(N,) marker direction in the image (ENU-handed), NaN where not detected.

        Deliberately not through the registration: the heading channel stays independent of it
        (mapped onto the reference frame, it was no better on the simulated sites).
        """
        return marker_angle_rad(self.corners_px)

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
    (ax, ay), (bx, by) = q[1] - q[0], q[2] - q[0]
    return math.sqrt(abs(ax * by - ay * bx)) / eps


def track_marker(video: DroneVideo, config: SyncConfig, progress: bool = False) -> MarkerTrack:
    """Detect the marker and register the ground in every frame; see the module docstring."""
    detector = make_marker_detector(config.marker_dictionary)
    registration = GroundRegistration(config)
    f = float(np.sqrt(video.camera_matrix[0, 0] * video.camera_matrix[1, 1]))
    principal = video.camera_matrix[:2, 2]
    corners, points, gsd, segments, altitude = [], [], [], [], []
    centre, height = None, NOMINAL_ALTITUDE_M
    for gray in tqdm(iter_gray_frames(video.path), desc=video.path.parent.parent.name,
                     unit="frame", disable=not progress):
        found = _detect_near(gray, detector, config, centre, 4 * f * config.marker_side_m / height)
        if found is not None:
            centre = found.mean(axis=0)
            height = f * 4 * config.marker_side_m / marker_perimeter_px(found) \
                + config.marker_height_m
        mask = np.full(gray.shape, 255, np.uint8)
        if centre is not None:
            # the robot moves against the ground: its pixels must not vote for the ego-motion
            cv2.circle(mask, tuple(int(v) for v in np.rint(centre)),
                       int(config.mask_radius_m * f / height), 0, -1)
        H_ref, seg = registration.add(gray, mask, config.ransac_threshold_m * f / height)
        segments.append(seg)
        corners.append(np.full((4, 2), np.nan) if found is None else found)
        altitude.append(np.nan if found is None else height)
        if found is None:
            points.append(np.full((2, 2), np.nan))
            gsd.append(np.nan)
        else:
            # the marker and the nadir in the segment's reference pixels; metres per reference
            # pixel there from the marker's own depth
            points.append(cv2.perspectiveTransform(np.float64([[centre, principal]]), H_ref)[0])
            gsd.append(height / f / _local_scale(H_ref, centre))
    n = len(corners)
    if n == 0:
        raise SyncError(f"{video.path}: the video has no readable frame")
    ground, nadir = np.asarray(points)[:, 0], np.asarray(points)[:, 1]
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


def fit_similarity(src: np.ndarray, dst: np.ndarray) -> tuple[complex, complex]:
    """Least-squares 2-D similarity ``dst ≈ a · src + b`` of complex points (N,) -> (a, b).

    ``|a|`` is the scale, ``arg a`` the rotation (no reflection).

    >>> a, b = fit_similarity(np.array([0, 1, 1j]), np.array([1, 1 + 2j, -1]))
    >>> round(abs(a), 9), round(float(np.degrees(np.angle(a))), 6), complex(np.round(b, 9))
    (2.0, 90.0, (1+0j))
    """
    mu_s, mu_d = src.mean(), dst.mean()
    s, d = src - mu_s, dst - mu_d
    a = np.vdot(s, d) / max(np.vdot(s, s).real, 1e-300)
    return complex(a), complex(mu_d - a * mu_s)


def yaw_from_gyro(t_s: np.ndarray, wz_radps: np.ndarray) -> np.ndarray:
    """(N,) rad: the robot's heading change since ``t_s[0]``, the integral of the z rate.

    The gyro's bias makes it drift slowly (~0.1 rad in 100 s); each piece of track gets its own
    constant, which absorbs that.
    """
    t, w = np.asarray(t_s, np.float64), np.asarray(wz_radps, np.float64)
    return np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * np.diff(t))])


def marker_angle_rad(corners_px: np.ndarray) -> np.ndarray:
    """(N,) rad: direction of the marker's first edge in the image, y flipped (ENU-handed).

    ``corners_px`` (N, 4, 2) in ArUco order; the two parallel edges are averaged. It equals the
    robot's heading minus the drone's, plus a constant (how the marker was glued on).
    """
    c = np.asarray(corners_px, np.float64)
    d = (c[:, 1] - c[:, 0]) + (c[:, 2] - c[:, 3])
    return np.arctan2(-d[:, 1], d[:, 0])


@dataclass(frozen=True)
class RobotMotion:
    """What the drone's track is aligned with, in the robot clock."""

    rtk_t: np.ndarray     # (M,) s
    rtk_xy: np.ndarray    # (M, 2) ENU m
    yaw_t: np.ndarray     # (K,) s, IMU stamps
    yaw_rad: np.ndarray   # (K,) heading change integrated from the gyro


@dataclass
class ChannelFit:
    """One kind of evidence aligned at one offset: ``track`` (m) or ``heading`` (rad)."""

    name: str
    rows: np.ndarray        # (n,) frames used
    residual: np.ndarray    # (n, 2) m or (n, 1) rad
    model: np.ndarray       # (n, 2) track mapped into ENU, or (n, 1) heading + piece constant
    scale: float = math.nan  # track: fitted similarity scale (1: the marker's metres are right)
    pieces: int = 0

    @property
    def rms(self) -> float:
        return float(np.sqrt(np.mean(np.sum(self.residual**2, axis=1)))) if len(self.rows) \
            else math.inf

    @property
    def sse(self) -> float:
        return float(np.sum(self.residual**2))


def track_pieces(track: MarkerTrack, window_s: float) -> np.ndarray:
    """(N,) piece id of each frame: its registration segment cut into windows of ~``window_s``.

    Each piece gets its own similarity (and heading constant), which absorbs what builds up
    slowly: registration drift, the scale changing with the ground height under a monocular
    camera, the drone's yaw drift, the gyro's bias.
    """
    t = track.t_drone - track.t_drone[0]
    span = max(float(t[-1]), 1e-9)
    count = max(1, int(round(span / window_s)))
    window = np.minimum((t / span * count).astype(int), count - 1)
    return track.segment * count + window


def _piece_groups(pieces: np.ndarray) -> Iterator[np.ndarray]:
    for p in np.unique(pieces):
        part = pieces == p
        if part.sum() >= MIN_PIECE_FRAMES:
            yield part  # fewer frames fit a piece's own model too easily: they only hide misfit


def fit_track(offset_s: float, track: MarkerTrack, motion: RobotMotion, rows: np.ndarray,
              pieces: np.ndarray) -> ChannelFit:
    """Marker track at ``t_drone + offset_s`` onto the RTK track, one similarity per piece."""
    t = track.t_drone[rows] + offset_s
    z_rtk = (np.interp(t, motion.rtk_t, motion.rtk_xy[:, 0])
             + 1j * np.interp(t, motion.rtk_t, motion.rtk_xy[:, 1]))
    z = track.xy_m[rows, 0] + 1j * track.xy_m[rows, 1]
    model = np.full(len(rows), np.nan + 0j)
    scales = []
    for part in _piece_groups(pieces[rows]):
        a, b = fit_similarity(z[part], z_rtk[part])
        model[part] = a * z[part] + b
        if np.std(z_rtk[part]) > 1.0:
            scales.append(abs(a))  # a piece where the robot stands still says nothing of scale
    keep = np.isfinite(model)
    res = z_rtk[keep] - model[keep]
    return ChannelFit("track", rows[keep], np.column_stack([res.real, res.imag]),
                      np.column_stack([model[keep].real, model[keep].imag]),
                      float(np.median(scales)) if scales else math.nan,
                      len(np.unique(pieces[rows[keep]])))


def fit_heading(offset_s: float, track: MarkerTrack, motion: RobotMotion, rows: np.ndarray,
                pieces: np.ndarray) -> ChannelFit:
    """Marker angle against the gyro heading at ``t_drone + offset_s``, a constant per piece."""
    gap = track.angle_rad[rows] - np.interp(track.t_drone[rows] + offset_s, motion.yaw_t,
                                            motion.yaw_rad)
    res = np.full(len(rows), np.nan)
    for part in _piece_groups(pieces[rows]):
        res[part] = np.angle(np.exp(1j * (gap[part] - np.angle(np.exp(1j * gap[part]).sum()))))
    keep = np.isfinite(res)
    return ChannelFit("heading", rows[keep], res[keep, None],
                      (track.angle_rad[rows] - res)[keep, None], pieces=len(
                          np.unique(pieces[rows[keep]])))


CHANNELS = {"track": fit_track, "heading": fit_heading}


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
        moving[rows[fast]] = True  # a step is motion for both of its ends
        moving[rows[ahead[has & fast]]] = True
    return moving


def _channel_rows(name: str, track: MarkerTrack, motion: RobotMotion, offset: float,
                  margin: float = 0.0) -> np.ndarray:
    t = track.t_drone + offset
    span = motion.rtk_t if name == "track" else motion.yaw_t
    usable = np.isfinite(track.xy_m[:, 0]) if name == "track" else track.detected
    return np.flatnonzero(usable & (t >= span[0] + margin) & (t <= span[-1] - margin))


@dataclass
class OffsetEstimate:
    offset_s: float             # t_robot = t_drone + offset_s
    stderr_s: float             # from the cost curvature, inflated for correlated residuals
    channels: dict[str, ChannelFit]
    sigma: dict[str, float]     # residual scale of each channel used (m, rad)
    alone_s: dict[str, tuple[float, float]]  # each channel's own (offset, stderr)
    dropped: dict[str, str]     # channel -> why it was left out
    outliers: int               # frames dropped as outliers before the final fit
    ambiguity: float            # best coarse cost / best outside the minimum's basin
    grid_s: np.ndarray          # (G,) coarse candidate offsets
    grid_cost: np.ndarray       # (G,) their normalised RMS (NaN: not a valid candidate)
    pieces: np.ndarray          # (N,) piece of each frame in the fine fit

    @property
    def frames_used(self) -> int:
        return len(set().union(*(set(c.rows.tolist()) for c in self.channels.values())))

    @property
    def residual_m(self) -> float:
        return self.channels["track"].rms if "track" in self.channels else math.nan


class _Objective:
    """Σ over channels of SSE / σ², at fixed frames per channel."""

    def __init__(self, track: MarkerTrack, motion: RobotMotion, pieces: np.ndarray,
                 rows: Mapping[str, np.ndarray], sigma: Mapping[str, float]) -> None:
        self.track, self.motion, self.pieces = track, motion, pieces
        self.rows, self.sigma = dict(rows), dict(sigma)

    def fits(self, offset: float) -> dict[str, ChannelFit]:
        return {c: CHANNELS[c](offset, self.track, self.motion, r, self.pieces)
                for c, r in self.rows.items()}

    def __call__(self, offset: float) -> float:
        return sum(f.sse / self.sigma[c] ** 2 for c, f in self.fits(offset).items())

    def minimise(self, centre: float, half_width: float) -> float:
        """The minimum near ``centre``, following it when it sits on the bracket's edge."""
        for _ in range(MAX_RECENTRE):
            # over the step from ``centre``: Brent's tolerance is relative to |x|, and clock
            # offsets can be ~1e9 s
            step = optimize.minimize_scalar(lambda d: self(centre + d), method="bounded",
                                            bounds=(-half_width, half_width),
                                            options={"xatol": 1e-5}).x
            centre += float(step)
            if abs(step) < 0.9 * half_width:
                break
        return float(centre)

    def stderr(self, offset: float, h: float = 0.02) -> float:
        """Gauss–Newton: var = 2 / J'' with unit-variance residuals, each channel's share of
        J'' shrunk for its correlated neighbours (registration drift, RTK multipath)."""
        information = 0.0
        for channel, rows in self.rows.items():
            one = _Objective(self.track, self.motion, self.pieces, {channel: rows}, self.sigma)
            curvature = (one(offset + h) + one(offset - h) - 2 * one(offset)) / h**2
            r = one.fits(offset)[channel].residual
            r = r - r.mean(axis=0)
            lag1 = float(np.sum(r[1:] * r[:-1]) / max(np.sum(r * r), 1e-300)) if len(r) > 3 else 0
            information += max(curvature, 0.0) * (1 - lag1) / (1 + lag1) if 0 < lag1 < 1 \
                else max(curvature, 0.0)
        return math.sqrt(2 / information) if information > 0 else math.inf


def _coarse_search(track: MarkerTrack, motion: RobotMotion, config: SyncConfig,
                   moving: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(G,) candidate offsets and (G,) their cost (NaN where not valid).

    The cost is the mean over channels of (RMS / that channel's best RMS)²: each channel
    counts by how sharply it prefers an offset, not by its units or noise. Whole registration
    segments, not windows: a short window alone can fit a wrong offset.
    """
    located = np.flatnonzero(track.detected)
    t_loc = track.t_drone[located]
    step = config.coarse_step_s
    grid = motion.rtk_t[0] - t_loc[-1] + step * np.arange(
        int(np.ceil((np.ptp(motion.rtk_t) + np.ptp(t_loc)) / step)) + 1)
    thin = np.zeros(track.frames_total, bool)
    thin[located[np.linspace(0, len(located) - 1,
                             min(len(located), COARSE_MAX_FRAMES)).astype(int)]] = True
    rms = np.full((len(CHANNELS), len(grid)), np.nan)
    for i, offset in enumerate(grid):
        t = track.t_drone + offset
        inside = (t >= motion.rtk_t[0]) & (t <= motion.rtk_t[-1])
        if (inside & moving).sum() < config.min_motion_overlap * moving.sum():
            continue
        for j, (name, fit) in enumerate(CHANNELS.items()):
            rows = _channel_rows(name, track, motion, offset)
            rows = rows[thin[rows]]
            if len(rows) >= min(config.min_frames, thin.sum()):
                result = fit(offset, track, motion, rows, track.segment)
                if len(result.rows) >= MIN_PIECE_FRAMES:
                    rms[j, i] = result.rms
    usable = np.isfinite(rms).any(axis=1)
    if not usable.any():
        return grid, np.full(len(grid), np.nan)
    ratio = rms[usable] / np.nanmin(rms[usable], axis=1, keepdims=True)
    cost = np.mean(ratio**2, axis=0)  # NaN where any usable channel is missing
    return grid, cost


def estimate_offset(track: MarkerTrack, motion: RobotMotion, config: SyncConfig) -> OffsetEstimate:
    """The clock offset aligning the marker with the robot's motion; raises :class:`SyncError`
    when nothing can be estimated (see the module docstring)."""
    moving = moving_frames(track, config.min_speed_mps)
    if track.detected.sum() < config.min_frames:
        raise SyncError(f"the marker is detected in {track.detected.sum()} of "
                        f"{track.frames_total} frames (at least {config.min_frames} needed)")
    if not moving.any():
        raise SyncError(f"the marker never moves faster than {config.min_speed_mps} m/s: no "
                        "motion to align")
    grid, cost = _coarse_search(track, motion, config, moving)
    valid = np.flatnonzero(np.isfinite(cost))
    if not len(valid):
        raise SyncError(f"no offset keeps {config.min_motion_overlap:.0%} of the marker's motion "
                        f"inside the RTK recording ({np.ptp(motion.rtk_t):.1f} s of fixes, "
                        f"{np.ptp(track.t_drone[track.detected]):.1f} s of tracked video)")
    best = int(np.nanargmin(cost))
    if best in (valid[0], valid[-1]):
        raise SyncError(f"the best offset {grid[best]:.2f} s lies at the edge of the searchable "
                        f"range [{grid[valid[0]]:.2f}, {grid[valid[-1]]:.2f}] s")
    rivals = np.isfinite(cost) & (np.abs(grid - grid[best]) > BASIN_S)
    ambiguity = float(cost[best] / np.nanmin(cost[rivals])) if rivals.any() else 0.0

    pieces, margin = track_pieces(track, config.window_s), 2 * config.coarse_step_s
    rows = {c: _channel_rows(c, track, motion, grid[best], margin) for c in CHANNELS}
    rows = {c: r for c, r in rows.items() if len(r) >= config.min_frames}
    objective = _Objective(track, motion, pieces, rows, PRIOR_SIGMA)
    limits = {"track": config.max_residual_m,
              "heading": math.radians(config.max_heading_residual_deg)}
    dropped: dict[str, str] = {c: f"fewer than {config.min_frames} frames" for c in CHANNELS
                               if c not in rows}
    outliers, offset = 0, grid[best]
    for _ in range(4):
        offset = objective.minimise(grid[best], margin)
        fits, changed = objective.fits(offset), False
        for c, fit in fits.items():
            dof = fit.residual.size - (4 if c == "track" else 1) * fit.pieces
            objective.sigma[c] = max(fit.rms * math.sqrt(fit.residual.size / max(dof, 1)),
                                     SIGMA_FLOOR[c])
            # a false detection or a slipped registration: far outside the residual's spread
            distance = np.linalg.norm(fit.residual, axis=1)
            bad = distance > max(OUTLIER_FACTOR * np.median(distance), 3 * SIGMA_FLOOR[c])
            if bad.any():
                objective.rows[c], changed = fit.rows[~bad], True
                outliers += int(bad.sum())
        for c, fit in objective.fits(offset).items():
            if fit.rms > limits[c] and len(objective.rows) > 1:
                unit = "m" if c == "track" else "rad"
                dropped[c] = f"residual {fit.rms:.3g} {unit} above {limits[c]:.3g} {unit}"
                del objective.rows[c], objective.sigma[c]
                changed = True
        if not changed:
            break
    offset = objective.minimise(grid[best], margin)
    alone = {}
    for c, r in objective.rows.items():
        one = _Objective(track, motion, pieces, {c: r}, objective.sigma)
        x = one.minimise(grid[best], margin)
        alone[c] = (x, one.stderr(x))
    return OffsetEstimate(offset, objective.stderr(offset), objective.fits(offset),
                          dict(objective.sigma), alone, dropped, outliers, ambiguity, grid, cost,
                          pieces)


def fine_cost(estimate: OffsetEstimate, track: MarkerTrack, motion: RobotMotion,
              offsets_s: np.ndarray) -> np.ndarray:
    """(G,) the final objective Σ SSE/σ² at ``offsets_s`` (its frames, pieces and σ fixed)."""
    objective = _Objective(track, motion, estimate.pieces,
                           {c: f.rows for c, f in estimate.channels.items()}, estimate.sigma)
    return np.array([objective(float(x)) for x in np.atleast_1d(offsets_s)])


def check_estimate(estimate: OffsetEstimate, config: SyncConfig) -> list[str]:
    """Reasons to reject an estimate (empty when it passes every check)."""
    problems = []
    if estimate.frames_used < config.min_frames:
        problems.append(f"only {estimate.frames_used} frames aligned (at least "
                        f"{config.min_frames} needed)")
    for c, fit in estimate.channels.items():
        limit = config.max_residual_m if c == "track" else math.radians(
            config.max_heading_residual_deg)
        if fit.rms > limit:
            problems.append(f"{c} residual {fit.rms:.3g} exceeds {limit:.3g}")
    if estimate.ambiguity > config.max_ambiguity:
        problems.append(f"ambiguous: an offset {BASIN_S} s or more away fits almost as well "
                        f"(cost ratio {estimate.ambiguity:.2f} > {config.max_ambiguity})")
    if not estimate.stderr_s <= config.max_stderr_s:
        problems.append(f"standard error {estimate.stderr_s:.3g} s above {config.max_stderr_s} s")
    if len(estimate.alone_s) == 2:
        (a, sa), (b, sb) = estimate.alone_s.values()
        if abs(a - b) > max(4 * math.hypot(sa, sb), config.max_stderr_s):
            problems.append(f"track and heading disagree: {a - b:+.3f} s apart "
                            f"(stderrs {sa:.3f}, {sb:.3f} s)")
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
    motion: RobotMotion | None = field(default=None, repr=False)

    def to_dict(self) -> dict[str, Any]:
        """The ``data/sync.yaml`` entry; a failed session has no offset, only its reason."""
        e = self.estimate if self.status == "ok" else None
        entry: dict[str, Any] = {
            "status": self.status,
            "offset_s": None if e is None else round(e.offset_s, 6),
            "stderr_s": None if e is None else round(e.stderr_s, 6),
            "residual_m": None if e is None or "track" not in e.channels
            else round(e.residual_m, 5),
            "residual_heading_deg": None if e is None or "heading" not in e.channels
            else round(math.degrees(e.channels["heading"].rms), 4),
            "frames_tracked": self.frames_tracked, "frames_total": self.frames_total,
            "frames_used": None if e is None else e.frames_used,
        }
        if e is not None:
            entry |= {
                "outliers": e.outliers,
                "track_scale": None if "track" not in e.channels
                else round(e.channels["track"].scale, 5),
                "ambiguity": round(e.ambiguity, 5),
                "channels": {c: {"offset_s": round(x, 6), "stderr_s": round(se, 6)}
                             for c, (x, se) in e.alone_s.items()},
                "channels_dropped": dict(e.dropped) or None,
            }
        # no wall-clock time here: it would give the same estimate a new DVC hash on every run
        # and re-run every stage downstream (``seconds`` stays on this object for the notebook)
        return entry | {"fps": self.fps, "method": METHOD, "reason": self.reason}


def read_robot_motion(interim_dir: Path, session: str) -> RobotMotion:
    """A session's RTK track and gyro heading from its ingested ``rtk`` and ``imu`` tables."""
    tables = {}
    for name, columns in (("rtk", ["t", "x", "y"]), ("imu", ["t", "wz"])):
        path = Path(interim_dir) / session / f"{name}.parquet"
        if not path.is_file():
            raise SyncError(f"no {name} table at {path}; run the ingest stage")
        table = pd.read_parquet(path, columns=columns).dropna().sort_values("t")
        if len(table) < 2:
            raise SyncError(f"{path}: fewer than two rows with finite {columns}")
        tables[name] = table
    rtk, imu = tables["rtk"], tables["imu"]
    return RobotMotion(rtk["t"].to_numpy(np.float64), rtk[["x", "y"]].to_numpy(np.float64),
                       imu["t"].to_numpy(np.float64),
                       yaw_from_gyro(imu["t"].to_numpy(), imu["wz"].to_numpy()))


def sync_session(session: str, session_dir: Path, interim_dir: Path, config: SyncConfig,
                 progress: bool = False) -> SessionSync:
    """Track, align and check one session; a failure is returned, not raised."""
    started = time.perf_counter()
    result = SessionSync(session, "failed")
    try:
        video = read_drone_video(session_dir)
        result.fps = video.fps
        result.motion = read_robot_motion(interim_dir, session)
        result.track = track_marker(video, config, progress)
        result.frames_total = result.track.frames_total
        result.frames_tracked = int(result.track.detected.sum())
        result.estimate = estimate_offset(result.track, result.motion, config)
        problems = check_estimate(result.estimate, config)
        result.status = "failed" if problems else "ok"
        if problems:
            result.reason = "; ".join(problems) + \
                f" (rejected offset {result.estimate.offset_s:.3f} s)"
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
    ingested = [s for s in sources if (interim_dir / s.name).is_dir()]
    results = [sync_session(s.name, s.folder, interim_dir, config)
               for s in tqdm(ingested, desc="sync", unit="session", disable=not progress)]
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
