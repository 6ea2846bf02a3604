"""Camera→robot extrinsics ``^R_C T`` from a chessboard lying on flat ground (paper Sec. III-B).

The robot stands at rest; a chessboard is laid on the ground in front of it at several placements,
each taped in base_link (``x_m, y_m`` of the board frame's origin, ``yaw_deg`` of its x axis). In
every image the board is detected (:mod:`uavterrain.calib.corners`) and its pose solved
(``cv2.solvePnP``) through intrinsics either given in a file or calibrated from the same
captures (:mod:`uavterrain.calib.intrinsics`). A board on the ground fixes the camera's height,
roll and pitch on its own; x, y and yaw come only from the tape. Since the camera does not move
between captures, one pose ``T_cam_base`` must explain every board: it is solved jointly, with a
small in-plane correction per board (x, y, yaw) held to the tape's stated accuracy, so that the
images, not the tape, decide what they can. Frames are REP 103 (base_link x forward, y left,
z up, on the ground plane) and the optical frame (z forward, x right, y down); ``T_a_b`` maps
points of ``b`` into ``a``.

Reads ``data/raw/calibration/`` (``capture.yaml``, the intrinsics file, images); knows nothing of
the simulator.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from scipy.optimize import least_squares

from uavterrain.calib.captures import Capture, CaptureSet, read_capture_image, read_capture_set
from uavterrain.calib.corners import Board, detect_corners
from uavterrain.calib.errors import CalibrationError
from uavterrain.calib.intrinsics import (
    IntrinsicFit,
    Intrinsics,
    calibrate_intrinsics,
    project,
    reprojection_rms,
    solve_board_pose,
)
from uavterrain.calib.intrinsics import transform_from_rvec as _transform
from uavterrain.core.geometry import (
    OPTICAL_FROM_BODY,
    compose_transform,
    rpy_from_rotation,
    se3_inverse,
)

INTRINSICS_MODES = ("given", "calibrate")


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


# -- the joint solve ---------------------------------------------------------------------------

@dataclass(frozen=True)
class Settings:
    """The ``calibration`` section of params.yaml (see there for what each key does).

    The defaults are the values params.yaml ships, for use from code; :meth:`from_params`
    takes every key from the section, so params.yaml stays the one source of truth.
    """

    upsample_factors: tuple[int, ...] = (2, 3, 1)
    subpix_window_spacing_frac: float = 0.3
    subpix_min_window_px: int = 3
    intrinsics: str = "given"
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
        try:
            values["upsample_factors"] = tuple(int(f) for f in values["upsample_factors"])
            values["subpix_min_window_px"] = int(values["subpix_min_window_px"])
            values["subpix_window_spacing_frac"] = float(values["subpix_window_spacing_frac"])
        except (TypeError, ValueError) as err:
            raise CalibrationError(f"params calibration: {err}") from err
        settings = cls(**values)
        if not settings.upsample_factors or min(settings.upsample_factors) < 1:
            raise CalibrationError("params calibration.upsample_factors must be integers >= 1")
        # beyond 1/sqrt(2) the window's corners reach the next grid line whatever the floor
        if not 0 < settings.subpix_window_spacing_frac <= 0.7:
            raise CalibrationError("params calibration.subpix_window_spacing_frac must be in "
                                   f"(0, 0.7], got {settings.subpix_window_spacing_frac}")
        if settings.subpix_min_window_px < 1:
            raise CalibrationError("params calibration.subpix_min_window_px must be >= 1")
        if settings.intrinsics not in INTRINSICS_MODES:
            raise CalibrationError(f"params calibration.intrinsics must be one of "
                                   f"{INTRINSICS_MODES}, got {settings.intrinsics!r}")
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
    intrinsic_fit: IntrinsicFit | None = None   # set where the intrinsics were calibrated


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
    if intr is None:
        raise CalibrationError(f"{captures.folder}: no intrinsics to solve the extrinsics with")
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


def _detect_all(captures: CaptureSet, settings: Settings
                ) -> tuple[list[tuple[Capture, np.ndarray]], list[dict[str, str]], tuple[int, int]]:
    """Corners of every capture whose board is found, the skipped ones, and the image size."""
    intr, found, skipped, size = captures.intrinsics, [], [], None
    for capture in captures.captures:
        image = read_capture_image(capture.image)
        shape = (image.shape[1], image.shape[0])
        expected = (intr.width, intr.height) if intr is not None else size
        if expected is not None and shape != expected:
            source = captures.intrinsics_file if intr is not None else "the first capture"
            raise CalibrationError(f"{capture.image} is {shape[0]} x {shape[1]} px; {source} "
                                   f"says {expected[0]} x {expected[1]}")
        size = shape
        corners = detect_corners(image, captures.board, settings.upsample_factors,
                                 settings.subpix_window_spacing_frac,
                                 settings.subpix_min_window_px)
        if corners is None:
            skipped.append({"image": capture.name, "reason": "chessboard not found (or its "
                                                             "orientation could not be told)"})
        else:
            found.append((capture, corners))
    assert size is not None  # read_capture_set refuses an empty capture list
    return found, skipped, size


def calibrate(folder: Path, settings: Settings = Settings()) -> CalibrationResult:
    """Read ``folder``, detect every board, solve ``T_base_cam``; skipped captures are reported.

    With ``settings.intrinsics == "calibrate"`` the camera is first calibrated
    (:func:`~uavterrain.calib.intrinsics.calibrate_intrinsics`) from every capture whose board
    was found, and the extrinsics are solved through the result. A capture whose board is not
    found, cannot be oriented, or fits its own pose worse than ``max_board_rms_px`` is skipped
    (named, with the reason); fewer than ``min_captures`` used captures is an error.
    """
    captures = read_capture_set(folder, settings.tape_position_sigma_m,
                                settings.tape_yaw_sigma_deg, settings.intrinsics)
    found, skipped, (width, height) = _detect_all(captures, settings)
    fit = None
    if captures.intrinsics is None:
        try:
            fit = calibrate_intrinsics([c for _, c in found], captures.board, width, height,
                                       tuple(capture.name for capture, _ in found))
        except CalibrationError as err:
            raise CalibrationError(f"{captures.folder}: {err}") from err
        captures = dataclasses.replace(captures, intrinsics=fit.intrinsics)
    intr: Intrinsics = captures.intrinsics  # type: ignore[assignment]
    views = []
    for capture, corners in found:
        T_cam_board, rms = solve_board_pose(corners, captures.board, intr)
        if rms > settings.max_board_rms_px:
            skipped.append({"image": capture.name, "reason": f"board pose residual {rms:.2f} px "
                            f"> max_board_rms_px {settings.max_board_rms_px}"})
            continue
        views.append(BoardView(capture, corners, T_cam_board, rms))
    # the listed order, whatever the order of the two kinds of skip
    order = {c.name: k for k, c in enumerate(captures.captures)}
    skipped.sort(key=lambda s: order[s["image"]])
    if len(views) < max(1, settings.min_captures):
        reasons = "; ".join(f"{s['image']}: {s['reason']}" for s in skipped) or "none skipped"
        raise CalibrationError(f"{captures.folder}: {len(views)} usable captures of "
                               f"{len(captures.captures)}, min_captures is "
                               f"{settings.min_captures} ({reasons})")
    result = solve_extrinsics(views, captures)
    result.skipped = skipped
    result.intrinsic_fit = fit
    return result
