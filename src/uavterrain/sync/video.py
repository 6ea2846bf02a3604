"""The drone's video as recorded: its metadata and its greyscale frames."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import yaml

from uavterrain.sync.config import VIDEO_FILE, VIDEO_META
from uavterrain.sync.errors import SyncError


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
