"""The robot's roof marker in a drone frame: detection, perimeter and angle."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from uavterrain.core import paths
from uavterrain.sync.config import SyncConfig
from uavterrain.sync.errors import SyncError


def read_marker_dictionary(dictionary: str | Path, root: Path | None = None
                           ) -> cv2.aruco.Dictionary:
    """A cv2.aruco predefined dictionary by name (``DICT_4X4_50``) or one read from a file.

    A file is OpenCV's dictionary format (``nmarkers``, ``markersize``, ``maxCorrectionBits``,
    ``marker_<k>`` bit strings), as ``cv2.aruco.Dictionary.writeDictionary`` writes it through
    ``cv2.FileStorage``, YAML or XML; a relative path is taken from the project root (``root``).
    """
    name = str(dictionary)
    if name.startswith("DICT_") and hasattr(cv2.aruco, name):
        return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name))
    path = Path(name)
    if not path.is_absolute():
        path = paths.project_path(path, root=root)
    if not path.is_file():
        raise SyncError(f"marker dictionary {name!r} is no cv2.aruco predefined name and no "
                        f"file {path}")
    try:
        fs = cv2.FileStorage(str(path), cv2.FileStorage_READ)
    except (cv2.error, SystemError) as err:  # a parse error surfaces as SystemError
        raise SyncError(f"cannot read marker dictionary file {path}: {err}") from err
    try:
        result = cv2.aruco.Dictionary()
        ok = fs.isOpened() and result.readDictionary(fs.root())
    except cv2.error as err:
        raise SyncError(f"cannot read marker dictionary file {path}: {err}") from err
    finally:
        fs.release()
    if not ok or result.markerSize < 1 or result.bytesList is None or len(result.bytesList) == 0:
        raise SyncError(f"{path} is no OpenCV ArUco dictionary file (nmarkers, markersize, "
                        "maxCorrectionBits, marker_<k>)")
    return result


def make_marker_detector(dictionary: str | Path | cv2.aruco.Dictionary,
                         root: Path | None = None) -> cv2.aruco.ArucoDetector:
    """An ArUco detector tuned for small markers (a few pixels per module).

    ``dictionary``: a predefined name, a dictionary file (:func:`read_marker_dictionary`) or a
    ``cv2.aruco.Dictionary``.
    """
    if not isinstance(dictionary, cv2.aruco.Dictionary):
        dictionary = read_marker_dictionary(dictionary, root)
    params = cv2.aruco.DetectorParameters()
    # sample each bit at its cell's centre, many pixels per cell: blurred 2-px modules decode
    params.perspectiveRemovePixelPerCell = 8
    params.perspectiveRemoveIgnoredMarginPerCell = 0.3
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    return cv2.aruco.ArucoDetector(dictionary, params)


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


def detect_marker_near(gray: np.ndarray, detector: cv2.aruco.ArucoDetector, config: SyncConfig,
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


def marker_angle_rad(corners_px: np.ndarray) -> np.ndarray:
    """(N,) rad: direction of the marker's first edge in the image, y flipped (ENU-handed).

    ``corners_px`` (N, 4, 2) in ArUco order; the two parallel edges are averaged. It equals the
    robot's heading minus the drone's, plus a constant (how the marker was glued on).
    """
    c = np.asarray(corners_px, np.float64)
    d = (c[:, 1] - c[:, 0]) + (c[:, 2] - c[:, 3])
    return np.arctan2(-d[:, 1], d[:, 0])
