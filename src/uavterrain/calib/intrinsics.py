"""The camera model: intrinsics given in a file, or calibrated from the chessboard captures.

Two file layouts are read: a ROS ``camera_info`` YAML (camera_calibration_parsers) and an OpenCV
FileStorage file (YAML ``%YAML:1.0``/``%YAML 1.2`` or XML, ``!!opencv-matrix`` nodes, as
``cv2.FileStorage`` and OpenCV's calibration samples write them). Calibrating runs
``cv2.calibrateCamera`` over every view whose board was found; it needs boards seen at several
tilts, which boards lying on one ground plane are not (they share one plane: see docs/design.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from uavterrain.calib.corners import Board
from uavterrain.calib.errors import CalibrationError
from uavterrain.core.geometry import compose_transform
from uavterrain.core.params import read_yaml_mapping

#: FileStorage names tried in turn for each quantity (OpenCV samples, Kalibr-style exports)
K_KEYS = ("camera_matrix", "K", "cameraMatrix", "intrinsic_matrix")
D_KEYS = ("distortion_coefficients", "D", "dist_coeffs", "distCoeffs", "distortion")
SIZE_KEYS = (("image_width", "image_height"), ("width", "height"))


@dataclass(frozen=True)
class Intrinsics:
    """A camera: ``(3, 3)`` K (px), distortion coefficients (OpenCV order), image size (px)."""

    name: str
    width: int
    height: int
    K: np.ndarray
    D: np.ndarray
    distortion_model: str


@dataclass(frozen=True)
class IntrinsicFit:
    """What ``cv2.calibrateCamera`` found: the camera, its overall and per-view RMS (px)."""

    intrinsics: Intrinsics
    rms_px: float
    per_view_rms_px: tuple[float, ...]
    images: tuple[str, ...]            # the views used, in the order of ``per_view_rms_px``


def _check(K: np.ndarray, width: int, height: int, path: Path) -> None:
    if K.shape != (3, 3) or not (K[0, 0] > 0 and K[1, 1] > 0) or width < 1 or height < 1:
        raise CalibrationError(f"{path}: the camera matrix must be 3 x 3 with fx, fy > 0 and a "
                               f"positive image size, got {K.tolist()} at {width} x {height}")


# -- ROS camera_info ---------------------------------------------------------------------------

def _matrix(doc: dict[str, Any], key: str, path: Path) -> np.ndarray:
    try:
        entry = doc[key]
        data = np.asarray(entry["data"], dtype=np.float64)
        return data.reshape(int(entry["rows"]), int(entry["cols"]))
    except (KeyError, TypeError, ValueError) as err:
        raise CalibrationError(f"{path}: {key} must be {{rows, cols, data}}: {err}") from err


def read_camera_info(path: Path) -> Intrinsics:
    """Intrinsics from a ROS camera_info YAML (camera_calibration_parsers layout)."""
    path = Path(path)
    doc = read_yaml_mapping(path, CalibrationError)
    K = _matrix(doc, "camera_matrix", path)
    D = _matrix(doc, "distortion_coefficients", path).ravel() if "distortion_coefficients" in doc \
        else np.zeros(5)
    try:
        width, height = int(doc["image_width"]), int(doc["image_height"])
    except (KeyError, TypeError, ValueError) as err:
        raise CalibrationError(f"{path}: image_width and image_height are required: {err}") from err
    _check(K, width, height, path)
    model = str(doc.get("distortion_model", "plumb_bob"))
    if model not in ("plumb_bob", "rational_polynomial") and np.any(D):
        raise CalibrationError(f"{path}: distortion model {model!r} is not an OpenCV one")
    return Intrinsics(str(doc.get("camera_name", "camera")), width, height, K, D, model)


# -- OpenCV FileStorage ------------------------------------------------------------------------

def _node(fs: cv2.FileStorage, keys: tuple[str, ...]) -> cv2.FileNode | None:
    for key in keys:
        node = fs.getNode(key)
        if not node.empty():
            return node
    return None


def read_opencv_intrinsics(path: Path) -> Intrinsics:
    """Intrinsics from an OpenCV FileStorage YAML or XML file (``!!opencv-matrix`` nodes).

    K under one of :data:`K_KEYS`, distortion under one of :data:`D_KEYS` (none: zero), the image
    size as ``image_width``/``image_height`` (or ``width``/``height``) or ``image_size: [w, h]``.
    """
    path = Path(path)
    try:
        fs = cv2.FileStorage(str(path), cv2.FileStorage_READ)
    except (cv2.error, SystemError) as err:  # a parse error surfaces as SystemError
        raise CalibrationError(f"cannot read {path} as an OpenCV FileStorage file: {err}") from err
    try:
        if not fs.isOpened():
            raise CalibrationError(f"cannot read {path} as an OpenCV FileStorage file")
        k_node, d_node = _node(fs, K_KEYS), _node(fs, D_KEYS)
        if k_node is None:
            raise CalibrationError(f"{path}: no camera matrix (one of {', '.join(K_KEYS)})")
        K = k_node.mat()
        D = np.zeros(5) if d_node is None else d_node.mat()
        if K is None or D is None:
            raise CalibrationError(f"{path}: the camera matrix and distortion coefficients must "
                                   "be !!opencv-matrix nodes")
        size = None
        for wk, hk in SIZE_KEYS:
            w, h = fs.getNode(wk), fs.getNode(hk)
            if not w.empty() and not h.empty():
                size = (int(w.real()), int(h.real()))
                break
        node = _node(fs, ("image_size", "imageSize"))
        if size is None and node is not None:
            values = node.mat() if node.isMap() else [node.at(i).real() for i in range(node.size())]
            size = tuple(int(v) for v in np.ravel(values))[:2]
        if size is None or len(size) != 2:
            raise CalibrationError(f"{path}: no image size (image_width and image_height, or "
                                   "image_size: [width, height])")
        name_node = fs.getNode("camera_name")
        name = name_node.string() if not name_node.empty() and name_node.isString() else "camera"
        model_node = fs.getNode("distortion_model")
        model = model_node.string() if not model_node.empty() else "plumb_bob"
    finally:
        fs.release()
    K = np.asarray(K, np.float64).reshape(K.shape[0], -1)
    _check(K, size[0], size[1], path)
    return Intrinsics(name, size[0], size[1], K, np.asarray(D, np.float64).ravel(), model)


def write_opencv_intrinsics(intrinsics: Intrinsics, path: Path) -> Path:
    """Write ``intrinsics`` as OpenCV FileStorage; ``.xml`` gives XML, anything else YAML."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fs = cv2.FileStorage(str(path), cv2.FileStorage_WRITE)
    if not fs.isOpened():
        raise CalibrationError(f"cannot write {path}")
    try:
        fs.write("camera_name", intrinsics.name)
        fs.write("image_width", int(intrinsics.width))
        fs.write("image_height", int(intrinsics.height))
        fs.write("camera_matrix", np.asarray(intrinsics.K, np.float64))
        fs.write("distortion_model", intrinsics.distortion_model)
        fs.write("distortion_coefficients",
                 np.asarray(intrinsics.D, np.float64).reshape(1, -1))
    finally:
        fs.release()
    return path


def is_opencv_storage(path: Path) -> bool:
    """Whether ``path`` looks like OpenCV FileStorage (XML, or YAML with a ``%YAML`` directive).

    A ``%YAML:1.0`` header is no valid YAML for PyYAML, and ``!!opencv-matrix`` tags are unknown
    to it, so such files go to ``cv2.FileStorage``.
    """
    path = Path(path)
    if path.suffix.lower() in (".xml", ".json"):
        return True
    try:
        with path.open("r", encoding="utf-8", errors="replace") as fh:
            head = fh.read(4096)
    except OSError as err:
        raise CalibrationError(f"cannot read intrinsics file {path}: {err}") from err
    return head.lstrip().startswith(("%YAML", "<?xml")) or "!!opencv-matrix" in head


CAMERA_INFO_TYPE = "sensor_msgs/msg/CameraInfo"


def read_bag_camera_info(path: Path) -> Intrinsics:
    """Intrinsics from the first ``sensor_msgs/CameraInfo`` of a bag: a ROS 1 ``.bag`` file or a
    ROS 2 bag folder holding exactly one CameraInfo topic (the camera's driver publishes it)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    path = Path(path)
    store = Stores.ROS1_NOETIC if path.suffix == ".bag" else Stores.ROS2_HUMBLE
    try:
        with AnyReader([path], default_typestore=get_typestore(store)) as reader:
            topics = sorted({c.topic for c in reader.connections if c.msgtype == CAMERA_INFO_TYPE})
            if len(topics) != 1:
                raise CalibrationError(f"{path}: expected one {CAMERA_INFO_TYPE} topic to take "
                                       f"the intrinsics from, found {topics}")
            connections = [c for c in reader.connections if c.topic == topics[0]]
            for connection, _, raw in reader.messages(connections=connections):
                info = reader.deserialize(raw, connection.msgtype)
                break
    except CalibrationError:
        raise
    except Exception as err:
        raise CalibrationError(f"cannot read camera info from bag {path}: {err}") from err
    # ROS 2 spells the matrices k, d; ROS 1 K, D
    K = np.asarray(info.k if hasattr(info, "k") else info.K, float).reshape(3, 3)
    D = np.asarray(info.d if hasattr(info, "d") else info.D, float).ravel()
    width, height = int(info.width), int(info.height)
    _check(K, width, height, path)
    model = str(info.distortion_model or "plumb_bob")
    if model not in ("plumb_bob", "rational_polynomial") and np.any(D):
        raise CalibrationError(f"{path}: distortion model {model!r} is not an OpenCV one")
    return Intrinsics(f"{topics[0]} in {path.name}", width, height, K, D, model)


def read_intrinsics(path: Path) -> Intrinsics:
    """Intrinsics from a ROS camera_info YAML, an OpenCV FileStorage file (told by content), or
    a bag's CameraInfo (a ``.bag`` file, or a folder with a rosbag2 ``metadata.yaml``)."""
    path = Path(path)
    if path.suffix == ".bag" and path.is_file() or (path / "metadata.yaml").is_file():
        return read_bag_camera_info(path)
    if not path.is_file():
        raise CalibrationError(f"no intrinsics file {path}")
    return read_opencv_intrinsics(path) if is_opencv_storage(path) else read_camera_info(path)


# -- the camera model --------------------------------------------------------------------------

def transform_from_rvec(rvec: np.ndarray, tvec: np.ndarray) -> np.ndarray:
    """(4, 4) transform of an OpenCV rotation vector (rad) and translation."""
    return compose_transform(cv2.Rodrigues(np.asarray(rvec, np.float64))[0], np.ravel(tvec))


def project(points: np.ndarray, T_cam_x: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """(N, 2) pixels of (N, 3) points of frame x, through OpenCV's camera model."""
    rvec = cv2.Rodrigues(np.asarray(T_cam_x, np.float64)[:3, :3])[0]
    uv, _ = cv2.projectPoints(np.asarray(points, np.float64), rvec, T_cam_x[:3, 3],
                              intrinsics.K, intrinsics.D)
    return uv.reshape(-1, 2)


def reprojection_rms(points: np.ndarray, corners_px: np.ndarray, T_cam_x: np.ndarray,
                     intrinsics: Intrinsics) -> float:
    """RMS distance (px) between (N, 2) ``corners_px`` and the projections of (N, 3) points."""
    d = project(points, T_cam_x, intrinsics) - np.asarray(corners_px).reshape(-1, 2)
    return float(np.sqrt(np.mean(np.sum(d * d, axis=1))))


def solve_board_pose(corners_px: np.ndarray, board: Board,
                     intrinsics: Intrinsics) -> tuple[np.ndarray, float]:
    """(4, 4) ``T_cam_board`` and the RMS reprojection error (px) of one detected board."""
    obj = board.corners_board()
    img = np.asarray(corners_px, dtype=np.float64).reshape(-1, 1, 2)
    ok, rvec, tvec = cv2.solvePnP(obj, img, intrinsics.K, intrinsics.D, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        raise CalibrationError("solvePnP found no pose for a detected board")
    rvec, tvec = cv2.solvePnPRefineLM(obj, img, intrinsics.K, intrinsics.D, rvec, tvec)
    T = transform_from_rvec(rvec, tvec)
    return T, reprojection_rms(obj, corners_px, T, intrinsics)


def calibrate_intrinsics(corners_px: list[np.ndarray], board: Board, width: int, height: int,
                         images: tuple[str, ...] = (), name: str = "camera") -> IntrinsicFit:
    """K and plumb-bob D (k1, k2, p1, p2, k3) by ``cv2.calibrateCamera`` over detected boards.

    ``corners_px``: one (N, 2) pixel array per view, board numbering; ``width x height`` px.
    """
    if len(corners_px) < 3:
        raise CalibrationError(f"calibrating intrinsics needs >= 3 views with a board, got "
                               f"{len(corners_px)}")
    obj = [board.corners_board().astype(np.float32)] * len(corners_px)
    img = [np.asarray(c, np.float32).reshape(-1, 1, 2) for c in corners_px]
    try:
        rms, K, D, _, _, _, _, per_view = cv2.calibrateCameraExtended(
            obj, img, (int(width), int(height)), None, None)
    except cv2.error as err:
        raise CalibrationError(f"cv2.calibrateCamera failed on {len(img)} views: {err}") from err
    intr = Intrinsics(name, int(width), int(height), np.asarray(K, np.float64),
                      np.asarray(D, np.float64).ravel(), "plumb_bob")
    return IntrinsicFit(intr, float(rms), tuple(float(e) for e in np.ravel(per_view)),
                        tuple(images) or tuple(f"view_{k}" for k in range(len(img))))
