"""Camera→robot extrinsics ``^R_C T`` from a chessboard lying on flat ground (paper Sec. III-B).

The robot stands at rest; a chessboard is laid on the ground in front of it at several placements,
each taped in base_link (``x_m, y_m`` of the board frame's origin, ``yaw_deg`` of its x axis). In
every image the board is detected (``cv2.findChessboardCorners`` + ``cv2.cornerSubPix``) and its
pose solved (``cv2.solvePnP``). A board on the ground fixes the camera's height, roll and pitch on
its own; x, y and yaw come only from the tape. Since the camera does not move between captures,
one pose ``T_cam_base`` must explain every board: it is solved jointly, with a small in-plane
correction per board (x, y, yaw) held to the tape's stated accuracy, so that the images, not the
tape, decide what they can. Frames are REP 103 (base_link x forward, y left, z up, on the
ground plane) and the optical frame (z forward, x right, y down); ``T_a_b`` maps points of ``b``
into ``a``.

Reads ``data/raw/calibration/`` (``capture.yaml``, ``camera_info.yaml``, images); knows nothing of
the simulator.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml
from scipy.optimize import least_squares

from uavterrain.core.geometry import (
    OPTICAL_FROM_BODY,
    compose_transform,
    rpy_from_rotation,
    se3_inverse,
)
from uavterrain.core.params import read_yaml_mapping

CAPTURE_FILE = "capture.yaml"


class CalibrationError(ValueError):
    """A calibration capture folder is unreadable or malformed, or no capture yields a board."""


@dataclass(frozen=True)
class Board:
    """``cols x rows`` inner corners of ``square_m``; printed face ``thickness_m`` above ground."""

    cols: int
    rows: int
    square_m: float
    thickness_m: float = 0.0

    def corners_board(self) -> np.ndarray:
        """(cols*rows, 3) inner corners in the board frame (m), detection order ``j*cols + i``."""
        i, j = np.meshgrid(np.arange(self.cols), np.arange(self.rows))
        return np.column_stack([(i.ravel() - (self.cols - 1) / 2) * self.square_m,
                                (j.ravel() - (self.rows - 1) / 2) * self.square_m,
                                np.zeros(i.size)])


@dataclass(frozen=True)
class Intrinsics:
    """A camera from ROS camera_info: ``(3, 3)`` K, distortion coefficients, image size (px)."""

    name: str
    width: int
    height: int
    K: np.ndarray
    D: np.ndarray
    distortion_model: str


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
    """Everything ``capture.yaml`` says; ``*_sigma_*`` is the tape's accuracy (1σ)."""

    folder: Path
    board: Board
    intrinsics: Intrinsics
    captures: tuple[Capture, ...]
    position_sigma_m: float
    yaw_sigma_deg: float


def board_transform(x_m: float, y_m: float, yaw_deg: float, z_m: float = 0.0) -> np.ndarray:
    """(4, 4) ``T_base_board`` of a board face up at ``(x_m, y_m, z_m)``, turned ``yaw_deg``."""
    yaw = np.radians(yaw_deg)
    R = np.array([[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0, 0, 1.0]])
    return compose_transform(R, np.array([x_m, y_m, z_m]))


def mount_angles(T_base_cam: np.ndarray) -> dict[str, float]:
    """Position (m) and roll, pitch, yaw (deg, REP 103: pitch > 0 looks down) of an optical frame.

    The angles are those of the camera's viewing frame (x along the optical axis, z up), so a
    level camera looking forward has all three zero; ``z_m`` is its height above the ground.
    """
    T = np.asarray(T_base_cam, dtype=np.float64)
    roll, pitch, yaw = np.degrees(rpy_from_rotation(T[:3, :3] @ OPTICAL_FROM_BODY))
    return {"x_m": float(T[0, 3]), "y_m": float(T[1, 3]), "height_m": float(T[2, 3]),
            "roll_deg": float(roll), "pitch_deg": float(pitch), "yaw_deg": float(yaw)}


# -- reading the capture folder ----------------------------------------------------------------

def _load_yaml(path: Path) -> dict[str, Any]:
    return read_yaml_mapping(path, CalibrationError)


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
    doc = _load_yaml(path)
    K = _matrix(doc, "camera_matrix", path)
    D = _matrix(doc, "distortion_coefficients", path).ravel() if "distortion_coefficients" in doc \
        else np.zeros(5)
    try:
        width, height = int(doc["image_width"]), int(doc["image_height"])
    except (KeyError, TypeError, ValueError) as err:
        raise CalibrationError(f"{path}: image_width and image_height are required: {err}") from err
    if K.shape != (3, 3) or not (K[0, 0] > 0 and K[1, 1] > 0) or width < 1 or height < 1:
        raise CalibrationError(f"{path}: camera_matrix must be 3 x 3 with fx, fy > 0 and a "
                               f"positive image size, got {K.tolist()} at {width} x {height}")
    model = str(doc.get("distortion_model", "plumb_bob"))
    if model not in ("plumb_bob", "rational_polynomial") and np.any(D):
        raise CalibrationError(f"{path}: distortion model {model!r} is not an OpenCV one")
    return Intrinsics(str(doc.get("camera_name", "camera")), width, height, K, D, model)


def read_capture_set(folder: Path, position_sigma_m: float | None = None,
                     yaw_sigma_deg: float | None = None) -> CaptureSet:
    """Parse ``folder/capture.yaml`` and the camera_info it names; every error names the file.

    ``position_sigma_m``/``yaw_sigma_deg`` stand in where ``capture.yaml`` states no tape accuracy.
    """
    folder = Path(folder)
    path = folder / CAPTURE_FILE
    if not path.is_file():
        raise CalibrationError(f"no {CAPTURE_FILE} in {folder}: is this a calibration capture?")
    doc = _load_yaml(path)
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
    return CaptureSet(folder, board, read_camera_info(info), captures, position_sigma_m,
                      yaw_sigma_deg)


def read_capture_image(path: Path) -> np.ndarray:
    """(H, W, 3) uint8 RGB image of a capture."""
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise CalibrationError(f"cannot read calibration image {path} (missing or not an image)")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


# -- detection ---------------------------------------------------------------------------------

def canonical_order(gray: np.ndarray, corners: np.ndarray, board: Board) -> np.ndarray | None:
    """(N, 2) pixels reordered to the board's own numbering, or None if it cannot be told.

    OpenCV may return the grid mirrored or turned by 180°. Seen from above, a face-up board
    turns from its x axis to its y axis counter-clockwise on the screen, which is a negative
    shoelace area in pixel coordinates (v down): a positive one is a mirror, undone by reversing
    the rows. Then the interior squares with ``i + j`` even must be the dark ones; if they are
    light, the grid is turned by 180° (``cols + rows`` odd makes that test decisive).
    """
    g = np.asarray(corners, dtype=np.float64).reshape(board.rows, board.cols, 2)
    quad = np.array([g[0, 0], g[0, -1], g[-1, -1], g[-1, 0]])
    area = 0.5 * np.sum(quad[:, 0] * np.roll(quad[:, 1], -1) - np.roll(quad[:, 0], -1) * quad[:, 1])
    if area > 0:
        g = g[::-1]
    centres = 0.25 * (g[:-1, :-1] + g[1:, :-1] + g[:-1, 1:] + g[1:, 1:])
    values = cv2.remap(gray.astype(np.float32), centres[..., 0].astype(np.float32),
                       centres[..., 1].astype(np.float32), cv2.INTER_LINEAR)
    j, i = np.mgrid[0:board.rows - 1, 0:board.cols - 1]
    even = (i + j) % 2 == 0
    contrast = float(values[~even].mean() - values[even].mean())
    spread = float(np.std(values))
    if spread == 0 or abs(contrast) < 0.5 * spread:
        return None
    if contrast < 0:
        g = g[::-1, ::-1]
    return g.reshape(-1, 2)


def detect_corners(image: np.ndarray, board: Board, upsample_factors: tuple[int, ...] = (2, 3, 1),
                   subpix_window_frac: float = 0.5) -> np.ndarray | None:
    """(cols*rows, 2) pixels of the inner corners in the board's numbering, or None.

    Small, slanted squares (a few pixels deep at a distance) defeat the detector's quad finder,
    so it runs on the image enlarged by each factor in turn until the board is found. The corners
    are refined on the image at its own scale (:func:`refine_corners`).
    """
    gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) if image.ndim == 3 else image
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    for factor in upsample_factors:
        big = gray if factor == 1 else cv2.resize(gray, None, fx=factor, fy=factor,
                                                  interpolation=cv2.INTER_CUBIC)
        found, corners = cv2.findChessboardCorners(big, (board.cols, board.rows), flags)
        if found:
            break
    else:
        return None
    # cv2.resize keeps pixel centres at integers on both grids: x = (X + 0.5) / f - 0.5
    pts = (corners.reshape(-1, 2).astype(np.float64) + 0.5) / factor - 0.5
    refined = refine_corners(gray, pts.reshape(board.rows, board.cols, 2), subpix_window_frac)
    return canonical_order(gray, refined.reshape(-1, 2), board)


def refine_corners(gray: np.ndarray, grid: np.ndarray, window_frac: float) -> np.ndarray:
    """(rows, cols, 2) pixels refined by ``cv2.cornerSubPix``, each with its own window.

    A board on the ground is seen at grazing angles: its far squares are a few pixels deep and
    sheared, its near ones tens of pixels, so one window size would either take in a far
    corner's neighbouring edges or starve a near one. Each corner's half-window is
    ``window_frac`` of the smaller height of its local square (the distance between opposite
    edges of the parallelogram spanned by its grid steps), at least 2 px (a 5 x 5 window).
    """
    rows, cols = grid.shape[:2]
    # grid steps along i and j at every corner (one-sided at the borders)
    step_i = np.gradient(grid, axis=1)
    step_j = np.gradient(grid, axis=0)
    area = np.abs(step_i[..., 0] * step_j[..., 1] - step_i[..., 1] * step_j[..., 0])
    height = area / np.maximum(np.maximum(np.linalg.norm(step_i, axis=2),
                                          np.linalg.norm(step_j, axis=2)), 1e-9)
    win = np.maximum(2, np.floor(window_frac * height)).astype(int).ravel()
    pts = grid.reshape(-1, 2).astype(np.float32)
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-4)
    for w in np.unique(win):
        sel = win == w
        pts[sel] = cv2.cornerSubPix(gray, pts[sel].reshape(-1, 1, 2).copy(), (int(w), int(w)),
                                    (-1, -1), criteria).reshape(-1, 2)
    return pts.reshape(rows, cols, 2).astype(np.float64)


def solve_board_pose(corners_px: np.ndarray, board: Board,
                     intrinsics: Intrinsics) -> tuple[np.ndarray, float]:
    """(4, 4) ``T_cam_board`` and the RMS reprojection error (px) of one detected board."""
    obj = board.corners_board()
    img = np.asarray(corners_px, dtype=np.float64).reshape(-1, 1, 2)
    ok, rvec, tvec = cv2.solvePnP(obj, img, intrinsics.K, intrinsics.D, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        raise CalibrationError("solvePnP found no pose for a detected board")
    rvec, tvec = cv2.solvePnPRefineLM(obj, img, intrinsics.K, intrinsics.D, rvec, tvec)
    return _transform(rvec, tvec), reprojection_rms(obj, corners_px, _transform(rvec, tvec),
                                                    intrinsics)


def _transform(rvec: np.ndarray, tvec: np.ndarray) -> np.ndarray:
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


# -- the joint solve ---------------------------------------------------------------------------

@dataclass(frozen=True)
class Settings:
    """The ``calibration`` section of params.yaml (see there for what each key does).

    The defaults are the values params.yaml ships, for use from code; :meth:`from_params`
    takes every key from the section, so params.yaml stays the one source of truth.
    """

    upsample_factors: tuple[int, ...] = (2, 3, 1)
    subpix_window_frac: float = 0.5
    max_board_rms_px: float = 1.0
    min_captures: int = 3
    tape_position_sigma_m: float = 0.005
    tape_yaw_sigma_deg: float = 0.5

    @classmethod
    def from_params(cls, section: dict[str, Any]) -> Settings:
        known = set(cls.__dataclass_fields__)
        unknown, missing = sorted(set(section) - known), sorted(known - set(section))
        if unknown or missing:
            raise CalibrationError(f"params calibration: unknown keys {unknown}, missing keys "
                                   f"{missing}; expected {sorted(known)}")
        values = dict(section)
        if "upsample_factors" in values:
            values["upsample_factors"] = tuple(int(f) for f in values["upsample_factors"])
        settings = cls(**values)
        if not settings.upsample_factors or min(settings.upsample_factors) < 1:
            raise CalibrationError("params calibration.upsample_factors must be integers >= 1")
        return settings


@dataclass
class BoardView:
    """One used capture: detected corners, its own board pose, and how the joint model fits it."""

    capture: Capture
    corners_px: np.ndarray            # (N, 2) pixels, board numbering
    T_cam_board: np.ndarray           # (4, 4) this board's own PnP pose
    board_rms_px: float               # residual of that pose
    T_base_cam: np.ndarray = field(default_factory=lambda: np.eye(4))  # (4, 4) own pose + tape
    rms_px: float = float("nan")      # residual of the joint model
    correction: tuple[float, float, float] = (0.0, 0.0, 0.0)  # fitted (dx m, dy m, dyaw deg)


@dataclass
class CalibrationResult:
    """The joint solution, the tape-only cross-check, and what each capture contributed."""

    captures: CaptureSet
    T_base_cam: np.ndarray            # (4, 4) joint solution
    T_base_cam_tape: np.ndarray       # (4, 4) one PnP over all boards at their taped placements
    pixel_sigma_px: float
    standard_error: dict[str, float]
    views: list[BoardView]
    skipped: list[dict[str, str]]


def _board_residuals(theta: np.ndarray, views: list[BoardView], board: Board,
                     intrinsics: Intrinsics, sigmas: tuple[float, float, float]) -> np.ndarray:
    T_cam_base = _transform(theta[:3], theta[3:6])
    obj = board.corners_board()
    out = []
    for k, view in enumerate(views):
        dx, dy, dyaw = theta[6 + 3 * k: 9 + 3 * k]
        c = view.capture
        T = T_cam_base @ board_transform(c.x_m + dx, c.y_m + dy, c.yaw_deg + np.degrees(dyaw),
                                         board.thickness_m)
        out.append(((project(obj, T, intrinsics) - view.corners_px) / sigmas[0]).ravel())
        out.append(np.array([dx / sigmas[1], dy / sigmas[1], dyaw / sigmas[2]]))
    return np.concatenate(out)


MOUNT_KEYS = ("x_m", "y_m", "height_m", "roll_deg", "pitch_deg", "yaw_deg")


def _mount_vector(theta6: np.ndarray) -> np.ndarray:
    m = mount_angles(se3_inverse(_transform(theta6[:3], theta6[3:6])))
    return np.array([m[k] for k in MOUNT_KEYS])


def solve_extrinsics(views: list[BoardView], captures: CaptureSet) -> CalibrationResult:
    """Joint ``T_base_cam`` over all boards (see the module docstring), with formal errors."""
    board, intr = captures.board, captures.intrinsics
    obj = board.corners_board()
    tape = [board_transform(v.capture.x_m, v.capture.y_m, v.capture.yaw_deg, board.thickness_m)
            for v in views]
    for view, T_base_board in zip(views, tape):
        view.T_base_cam = T_base_board @ se3_inverse(view.T_cam_board)
    # the camera never moves, so every board's corners, placed by the tape, are one PnP problem
    pts = np.concatenate([(T[:3, :3] @ obj.T).T + T[:3, 3] for T in tape])
    img = np.concatenate([v.corners_px for v in views]).reshape(-1, 1, 2)
    guess = se3_inverse(min(views, key=lambda v: v.board_rms_px).T_base_cam)
    rvec0 = cv2.Rodrigues(guess[:3, :3])[0]
    ok, rvec, tvec = cv2.solvePnP(pts, img, intr.K, intr.D, rvec0, guess[:3, 3].copy(),
                                  useExtrinsicGuess=True, flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok:
        raise CalibrationError(f"{captures.folder}: the joint solvePnP over all boards failed")
    T_base_cam_tape = se3_inverse(_transform(rvec, tvec))
    # pixel noise from the boards' own fits: 2N coordinates, 6 pose parameters each
    rss = sum(v.board_rms_px ** 2 * len(obj) for v in views)
    dof = sum(2 * len(obj) - 6 for v in views)
    sigma_px = max(float(np.sqrt(rss / dof)), 0.02)
    sigmas = (sigma_px, captures.position_sigma_m, np.radians(captures.yaw_sigma_deg))
    theta0 = np.concatenate([np.ravel(rvec), np.ravel(tvec), np.zeros(3 * len(views))])
    fit = least_squares(_board_residuals, theta0, args=(views, board, intr, sigmas), method="lm",
                        x_scale="jac")
    T_cam_base = _transform(fit.x[:3], fit.x[3:6])
    for k, view in enumerate(views):
        dx, dy, dyaw = fit.x[6 + 3 * k: 9 + 3 * k]
        c = view.capture
        T = T_cam_base @ board_transform(c.x_m + dx, c.y_m + dy, c.yaw_deg + np.degrees(dyaw),
                                         board.thickness_m)
        view.rms_px = reprojection_rms(obj, view.corners_px, T, intr)
        view.correction = (float(dx), float(dy), float(np.degrees(dyaw)))
    # formal errors: Gauss-Newton covariance of the normalised problem, through mount_angles
    cov = np.linalg.pinv(fit.jac.T @ fit.jac)[:6, :6]
    J = np.empty((6, 6))
    for i in range(6):
        step = np.zeros(6)
        step[i] = 1e-6
        J[:, i] = (_mount_vector(fit.x[:6] + step) - _mount_vector(fit.x[:6] - step)) / 2e-6
    se = np.sqrt(np.clip(np.diag(J @ cov @ J.T), 0.0, None))
    return CalibrationResult(captures, se3_inverse(T_cam_base), T_base_cam_tape, sigma_px,
                             {k: float(v) for k, v in zip(MOUNT_KEYS, se)}, views, [])


def calibrate(folder: Path, settings: Settings = Settings()) -> CalibrationResult:
    """Read ``folder``, detect every board, solve ``T_base_cam``; skipped captures are reported.

    A capture whose board is not found, cannot be oriented, or fits its own pose worse than
    ``max_board_rms_px`` is skipped (named, with the reason); fewer than ``min_captures`` used
    captures is an error.
    """
    captures = read_capture_set(folder, settings.tape_position_sigma_m, settings.tape_yaw_sigma_deg)
    intr, board = captures.intrinsics, captures.board
    views, skipped = [], []
    for capture in captures.captures:
        image = read_capture_image(capture.image)
        if image.shape[:2] != (intr.height, intr.width):
            raise CalibrationError(f"{capture.image} is {image.shape[1]} x {image.shape[0]} px; "
                                   f"camera_info says {intr.width} x {intr.height}")
        corners = detect_corners(image, board, settings.upsample_factors,
                                 settings.subpix_window_frac)
        name = capture.name
        if corners is None:
            skipped.append({"image": name, "reason": "chessboard not found (or its orientation "
                                                     "could not be told)"})
            continue
        T_cam_board, rms = solve_board_pose(corners, board, intr)
        if rms > settings.max_board_rms_px:
            skipped.append({"image": name, "reason": f"board pose residual {rms:.2f} px > "
                            f"max_board_rms_px {settings.max_board_rms_px}"})
            continue
        views.append(BoardView(capture, corners, T_cam_board, rms))
    if len(views) < max(1, settings.min_captures):
        reasons = "; ".join(f"{s['image']}: {s['reason']}" for s in skipped) or "none skipped"
        raise CalibrationError(f"{captures.folder}: {len(views)} usable captures of "
                               f"{len(captures.captures)}, min_captures is "
                               f"{settings.min_captures} ({reasons})")
    result = solve_extrinsics(views, captures)
    result.skipped = skipped
    return result


# -- reporting ---------------------------------------------------------------------------------

def spread(result: CalibrationResult) -> dict[str, dict[str, float]]:
    """Mean, std, min and max over the used captures of each per-capture mount estimate."""
    table = np.array([[mount_angles(v.T_base_cam)[k] for k in MOUNT_KEYS] for v in result.views])
    return {k: {"mean": float(col.mean()), "std": float(col.std(ddof=1)) if len(col) > 1 else 0.0,
                "min": float(col.min()), "max": float(col.max())}
            for k, col in zip(MOUNT_KEYS, table.T)}


def calibration_document(result: CalibrationResult, source: str) -> dict[str, Any]:
    """What ``data/calibration.yaml`` holds: extrinsics, intrinsics, errors, captures used."""
    intr, n = result.captures.intrinsics, len(result.views[0].corners_px)
    squared = [v.rms_px ** 2 for v in result.views]
    r = lambda x: round(float(x), 6)  # noqa: E731 - one rounding rule for the whole document
    return {
        "source": source,
        # full precision: rounding would leave the rotation visibly non-orthonormal
        "T_base_cam": [[float(x) for x in row] for row in result.T_base_cam],
        "frames": {"parent": "base_link (REP 103, on the ground plane)",
                   "child": "camera optical frame (z forward, x right, y down)",
                   "meaning": "p_base = T_base_cam @ p_cam"},
        "mount": {k: r(v) for k, v in mount_angles(result.T_base_cam).items()},
        "mount_standard_error": {k: r(v) for k, v in result.standard_error.items()},
        "mount_tape_only": {k: r(v) for k, v in mount_angles(result.T_base_cam_tape).items()},
        "angles": "roll, pitch, yaw (deg, REP 103, pitch > 0 looks down) of the frame with x "
                  "along the optical axis and z up; height_m = camera centre above the ground",
        "intrinsics": {"camera_name": intr.name, "image_width": intr.width,
                       "image_height": intr.height,
                       "camera_matrix": [[float(x) for x in row] for row in intr.K],
                       "distortion_model": intr.distortion_model,
                       "distortion_coefficients": [r(x) for x in intr.D]},
        "reprojection_rms_px": {"overall": r(np.sqrt(np.mean(squared))),
                                "pixel_sigma_px": r(result.pixel_sigma_px)},
        "per_capture": [{"image": v.capture.name,
                         "corners": n, "rms_px": r(v.rms_px), "board_rms_px": r(v.board_rms_px),
                         "tape_correction": dict(zip(("x_m", "y_m", "yaw_deg"),
                                                     (r(c) for c in v.correction))),
                         **{k: r(x) for k, x in mount_angles(v.T_base_cam).items()}}
                        for v in result.views],
        "spread": {k: {s: r(x) for s, x in d.items()} for k, d in spread(result).items()},
        "captures": {"listed": len(result.captures.captures), "used": len(result.views),
                     "skipped": len(result.skipped), "skipped_files": list(result.skipped)},
    }


def write_calibration(result: CalibrationResult, path: Path, source: str) -> Path:
    """Write :func:`calibration_document` as YAML to ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = yaml.safe_dump(calibration_document(result, source), sort_keys=False,
                          default_flow_style=None, width=100)
    path.write_text(text, encoding="utf-8")
    return path
