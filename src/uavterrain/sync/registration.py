"""Drone frames registered through the ground, and the marker's ground-fixed track."""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from tqdm.auto import tqdm

from uavterrain.sync.config import SyncConfig
from uavterrain.sync.errors import SyncError
from uavterrain.sync.marker import (
    detect_marker_near,
    make_marker_detector,
    marker_angle_rad,
    marker_perimeter_px,
)
from uavterrain.sync.video import DroneVideo, iter_gray_frames

#: camera height assumed until the marker's perimeter gives one (Mavic flights: ~10 m), m
NOMINAL_ALTITUDE_M = 10.0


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
        found = detect_marker_near(gray, detector, config, centre,
                                   4 * f * config.marker_side_m / height)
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
