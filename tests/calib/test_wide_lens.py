"""A board filling a wide-angle 640 x 480 frame (k1 = -0.3): corners, board poses, calibrateCamera.

The images are rendered here with OpenCV's camera model: every output sub-pixel is traced back
through ``cv2.undistortPoints`` (iterated to 1e-12) to a ray, intersected with the board plane
of a known pose and shaded; 2 x 2 box supersampling, Gaussian blur, noise and a JPEG round trip
follow. The truth is ``cv2.projectPoints`` of the board's corners through the same K and D.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

import uavterrain.calib as cal
from uavterrain.core.geometry import compose_transform
from uavterrain.core.params import load_section

SIZE = (640, 480)
K = np.array([[420.0, 0.0, 321.0], [0.0, 421.0, 241.0], [0.0, 0.0, 1.0]])
D = np.array([-0.3, 0.1, 0.0, 0.0, 0.0])   # monotonic over the whole frame
BOARD = cal.Board(cols=9, rows=6, square_m=0.025)      # the layout of OpenCV's sample photos
FACE_CAMERA = np.diag([1.0, -1.0, -1.0])                # board z towards the camera
#: (rvec rad, tvec m) of boards that fill 66-74 % of the frame, reaching into its rim
FILLING = [((0.33, 0.39, 0.08), (-0.01, 0.008, 0.158)),
           ((0.37, 0.13, 0.16), (-0.006, 0.001, 0.156)),
           ((-0.12, 0.0, -0.24), (0.0, 0.014, 0.167))]


def board_pose(rvec: tuple[float, ...], tvec: tuple[float, ...]) -> np.ndarray:
    """(4, 4) ``T_cam_board``: ``rvec`` applied to a board facing the camera."""
    R = cv2.Rodrigues(np.asarray(rvec, np.float64))[0] @ FACE_CAMERA
    return compose_transform(R, np.asarray(tvec, np.float64))


def render_board(T_cam_board: np.ndarray, K: np.ndarray = K, D: np.ndarray = D,
                 board: cal.Board = BOARD, margin_m: float = 0.008, blur_px: float = 1.2,
                 seed: int = 0, supersample: int = 2) -> tuple[np.ndarray, float]:
    """(480, 640) uint8 image of ``board`` at ``T_cam_board`` and the share of the frame its
    squares cover. The board: black where ``i + j`` is even (``canonical_order``'s convention),
    a white margin of ``margin_m``, on a grey background."""
    W, H = SIZE
    ss = supersample
    u, v = np.meshgrid((np.arange(W * ss) + 0.5) / ss - 0.5, (np.arange(H * ss) + 0.5) / ss - 0.5)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    xy = cv2.undistortPoints(np.column_stack([u.ravel(), v.ravel()]).reshape(-1, 1, 2), K, D,
                             None, None, None, crit).reshape(-1, 2)
    rays = np.column_stack([xy, np.ones(len(xy))])
    # k1 = -0.3 with no k2 folds back beyond r = 1/sqrt(0.9): pixels no ray reaches (or only
    # past the fold) lie outside the lens's image circle and stay black
    back, _ = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), K, D)
    sub = np.column_stack([u.ravel(), v.ravel()])
    seen = np.linalg.norm(back.reshape(-1, 2) - sub, axis=1) < 1e-3
    R, t = T_cam_board[:3, :3], T_cam_board[:3, 3]
    depth = (R[:, 2] @ t) / (rays @ R[:, 2])
    a, b = ((depth[:, None] * rays - t) @ R)[:, :2].T       # board-frame coordinates, m
    s = board.square_m
    i, j = np.floor(a / s + (board.cols - 1) / 2), np.floor(b / s + (board.rows - 1) / 2)
    squares = (i >= -1) & (i <= board.cols - 1) & (j >= -1) & (j <= board.rows - 1)
    on_board = ((np.abs(a) <= (board.cols + 1) / 2 * s + margin_m)
                & (np.abs(b) <= (board.rows + 1) / 2 * s + margin_m) & (depth > 0))
    value = np.where(on_board, 235.0, 60.0)
    value[squares & on_board & ((i + j) % 2 == 0)] = 25.0
    value[~seen] = 0.0
    image = value.reshape(H, ss, W, ss).mean(axis=(1, 3))
    covered = float((squares & on_board & seen).mean())
    image = cv2.GaussianBlur(image, (0, 0), blur_px)
    image = image + np.random.default_rng(seed).normal(0.0, 2.0, image.shape)
    ok, jpeg = cv2.imencode(".jpg", np.clip(image, 0, 255).astype(np.uint8),
                            [cv2.IMWRITE_JPEG_QUALITY, 85])
    assert ok
    return cv2.imdecode(jpeg, cv2.IMREAD_GRAYSCALE), covered


def true_corners(T_cam_board: np.ndarray, board: cal.Board = BOARD) -> np.ndarray:
    rvec = cv2.Rodrigues(T_cam_board[:3, :3])[0]
    uv, _ = cv2.projectPoints(board.corners_board(), rvec, T_cam_board[:3, 3], K, D)
    return uv.reshape(-1, 2)


def shipped_settings() -> cal.Settings:
    return cal.Settings.from_params(load_section("calibration"))


@pytest.fixture(scope="module")
def filling() -> list[tuple[np.ndarray, np.ndarray, float]]:
    out = []
    for k, (rvec, tvec) in enumerate(FILLING):
        T = board_pose(rvec, tvec)
        image, covered = render_board(T, seed=k)
        out.append((T, image, covered))
    return out


def test_renderer_agrees_with_project_points() -> None:
    # the renderer's inverse (undistortPoints) must be exact where the board is: re-projecting
    # the traced rays lands on the pixels they came from
    uv = np.array([[100.0, 80.0], [320.0, 240.0], [534.0, 410.0], [560.0, 130.0]])
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    xy = cv2.undistortPoints(uv.reshape(-1, 1, 2), K, D, None, None, None, crit).reshape(-1, 2)
    back, _ = cv2.projectPoints(np.column_stack([xy, np.ones(4)]), np.zeros(3), np.zeros(3), K, D)
    np.testing.assert_allclose(back.reshape(-1, 2), uv, atol=1e-6)


def test_board_poses_of_a_frame_filling_board(filling: list) -> None:
    settings, intr = shipped_settings(), cal.Intrinsics("wide", *SIZE, K, D, "plumb_bob")
    for T, image, covered in filling:
        assert covered >= 0.6
        corners = cal.detect_corners(image, BOARD, settings.upsample_factors,
                                     settings.subpix_window_spacing_frac,
                                     settings.subpix_min_window_px)
        assert corners is not None
        T_est, rms = cal.solve_board_pose(corners, BOARD, intr)
        assert rms < settings.max_board_rms_px
        angle = np.linalg.norm(cv2.Rodrigues(T_est[:3, :3] @ T[:3, :3].T)[0])
        assert angle < 1e-2
        assert np.linalg.norm(T_est[:3, 3] - T[:3, 3]) < 1e-3




def test_windows_never_reach_the_next_grid_line(filling: list) -> None:
    T, _, _ = filling[0]
    grid = true_corners(T).reshape(BOARD.rows, BOARD.cols, 2)
    spacing = cal.corner_spacing_px(grid)
    # independent bound: a parallelogram's height is at most its side, the neighbour distance
    right = np.linalg.norm(np.diff(grid, axis=1), axis=2)
    assert np.all(spacing[:, :-1] <= right + 1e-9) and np.all(spacing[:, 1:] <= right + 1e-9)
    win = cal.corner_windows_px(grid, 0.3, 3)
    assert np.all(win * np.sqrt(2) <= spacing + 1e-9)
    assert np.all(win == np.maximum(np.floor(0.3 * spacing), 3))   # no cap at these sizes


# -- calibrateCamera ---------------------------------------------------------------------------

TILTS = [((0.35 * np.cos(a), 0.35 * np.sin(a), 0.2 * np.sin(2 * a)),
          (0.01 * np.cos(a), 0.01 * np.sin(a), 0.19 + 0.02 * np.sin(3 * a)))
         for a in np.linspace(0.0, 2 * np.pi, 12, endpoint=False)]


@pytest.fixture(scope="module")
def tilted(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """12 views of the board at varied tilts, as a capture folder with no intrinsics file."""
    folder = tmp_path_factory.mktemp("wide") / "calibration"
    (folder / "images").mkdir(parents=True)
    captures = []
    for k, (rvec, tvec) in enumerate(TILTS):
        image, _ = render_board(board_pose(rvec, tvec), seed=100 + k)
        cv2.imwrite(str(folder / "images" / f"view_{k:02d}.png"), image)
        # the tape values are placeholders: these boards are not on the ground
        captures.append({"image": f"images/view_{k:02d}.png", "x_m": 0.3, "y_m": 0.0,
                         "yaw_deg": 0.0})
    doc = {"board": {"inner_corners": {"cols": BOARD.cols, "rows": BOARD.rows},
                     "square_m": BOARD.square_m},
           "camera_info": "camera_info.yaml", "captures": captures,
           "measurement": {"position_sigma_m": 0.005, "yaw_sigma_deg": 0.5}}
    (folder / "capture.yaml").write_text(yaml.safe_dump(doc))
    return folder


def test_calibrate_camera_recovers_k(tilted: Path, tmp_path: Path) -> None:
    settings = shipped_settings()
    settings = cal.Settings(**{**settings.__dict__, "intrinsics": "calibrate",
                               "max_board_rms_px": 5.0})
    result = cal.calibrate(tilted, settings)    # camera_info.yaml is absent: not needed
    fit = result.intrinsic_fit
    assert fit is not None and len(fit.per_view_rms_px) >= 10
    got = fit.intrinsics.K[[0, 1, 0, 1], [0, 1, 2, 2]]
    want = K[[0, 1, 0, 1], [0, 1, 2, 2]]
    np.testing.assert_allclose(got, want, rtol=5e-3)
    assert fit.intrinsics.D[0] == pytest.approx(-0.3, abs=0.03)
    assert fit.rms_px < 0.5 and max(fit.per_view_rms_px) < 0.7
    doc = yaml.safe_load(cal.write_calibration(result, tmp_path / "c.yaml", "src").read_text())
    calibration = doc["intrinsics"]["calibration"]
    assert calibration["reprojection_rms_px"] == pytest.approx(fit.rms_px, abs=1e-6)
    assert [v["image"] for v in calibration["per_view"]] == list(fit.images)
    assert doc["intrinsics"]["source"].startswith("calibrated")
    np.testing.assert_allclose(doc["intrinsics"]["camera_matrix"], fit.intrinsics.K)


def test_calibrating_needs_views(tilted: Path, tmp_path: Path) -> None:
    with pytest.raises(cal.CalibrationError, match=">= 3 views"):
        cal.calibrate_intrinsics([np.zeros((54, 2))] * 2, BOARD, *SIZE)
