"""The calibration capture folder: ``capture.yaml``, the intrinsics file it names, the images.

Every error names the file it is about.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from uavterrain.calib.corners import Board
from uavterrain.calib.errors import CalibrationError
from uavterrain.calib.intrinsics import Intrinsics, read_intrinsics
from uavterrain.core.params import read_yaml_mapping

CAPTURE_FILE = "capture.yaml"


@dataclass(frozen=True)
class Capture:
    """One image (``name`` as capture.yaml lists it) and the board's taped placement."""

    name: str
    image: Path
    x_m: float
    y_m: float
    yaw_deg: float


@dataclass(frozen=True)
class CaptureSet:
    """Everything ``capture.yaml`` says; ``*_sigma_*`` is the tape's accuracy (1σ).

    ``intrinsics`` is None until known when they are to be calibrated from the captures
    (``calibration.intrinsics: calibrate``); ``intrinsics_file`` is the file capture.yaml names.
    """

    folder: Path
    board: Board
    intrinsics: Intrinsics | None
    captures: tuple[Capture, ...]
    position_sigma_m: float
    yaw_sigma_deg: float
    intrinsics_file: Path | None = None


def read_capture_set(folder: Path, position_sigma_m: float | None = None,
                     yaw_sigma_deg: float | None = None, intrinsics: str = "given") -> CaptureSet:
    """Parse ``folder/capture.yaml`` and, with ``intrinsics="given"``, the intrinsics it names.

    ``capture.yaml``'s ``camera_info`` (default ``camera_info.yaml``) is a ROS camera_info YAML
    or an OpenCV FileStorage YAML/XML. ``position_sigma_m``/``yaw_sigma_deg`` stand in where
    ``capture.yaml`` states no tape accuracy.
    """
    folder = Path(folder)
    path = folder / CAPTURE_FILE
    if not path.is_file():
        raise CalibrationError(f"no {CAPTURE_FILE} in {folder}: is this a calibration capture?")
    doc = read_yaml_mapping(path, CalibrationError)
    try:
        geometry = doc["board"]
        corners = geometry["inner_corners"]
        board = Board(int(corners["cols"]), int(corners["rows"]), float(geometry["square_m"]),
                      float(geometry.get("thickness_m", 0.0)))
        entries = doc["captures"]
        captures = tuple(Capture(str(c["image"]), folder / str(c["image"]), float(c["x_m"]),
                                 float(c["y_m"]), float(c["yaw_deg"])) for c in entries)
        measurement = doc.get("measurement") or {}
        sigmas = [measurement.get(key, default) for key, default in
                  (("position_sigma_m", position_sigma_m), ("yaw_sigma_deg", yaw_sigma_deg))]
        position_sigma_m, yaw_sigma_deg = (None if v is None else float(v) for v in sigmas)
        info = folder / str(doc.get("camera_info", "camera_info.yaml"))
    except (KeyError, TypeError, ValueError, AttributeError) as err:
        raise CalibrationError(f"{path}: malformed ({type(err).__name__}: {err}); it needs board "
                               "{inner_corners: {cols, rows}, square_m} and captures "
                               "[{image, x_m, y_m, yaw_deg}]") from err
    if board.cols < 2 or board.rows < 2 or not board.square_m > 0:
        raise CalibrationError(f"{path}: a board needs >= 2 x 2 inner corners and square_m > 0")
    if (board.cols + board.rows) % 2 == 0:
        # a 180° turn maps such a board onto itself: its pose, hence the tape, would be ambiguous
        raise CalibrationError(f"{path}: a {board.cols} x {board.rows} board looks the same turned "
                               "by 180°; use inner-corner counts of which one is odd, one even")
    if not captures:
        raise CalibrationError(f"{path}: lists no captures")
    if position_sigma_m is None or yaw_sigma_deg is None:
        raise CalibrationError(f"{path} states no tape accuracy (measurement: "
                               "{position_sigma_m, yaw_sigma_deg}) and none was given")
    if not (position_sigma_m > 0 and yaw_sigma_deg > 0):
        raise CalibrationError(f"{path}: tape accuracy must be > 0, got {position_sigma_m} m, "
                               f"{yaw_sigma_deg} deg")
    if intrinsics not in ("given", "calibrate"):
        raise CalibrationError(f"intrinsics must be 'given' or 'calibrate', got {intrinsics!r}")
    camera = read_intrinsics(info) if intrinsics == "given" else None
    return CaptureSet(folder, board, camera, captures, position_sigma_m, yaw_sigma_deg, info)


def read_capture_image(path: Path) -> np.ndarray:
    """(H, W, 3) uint8 RGB image of a capture."""
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise CalibrationError(f"cannot read calibration image {path} (missing or not an image)")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
