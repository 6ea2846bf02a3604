"""The simulated calibration captures against projective geometry, and the files they leave.

The rendered board is checked with plain OpenCV (detector + sub-pixel refinement, no pipeline
code) against ``cv2.projectPoints`` of the board's true corners through the true mount.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from uavterrain.sim.record.calibration_capture import (
    DEFAULT_PLACEMENTS,
    TRUTH_FILE,
    CalibrationCaptureError,
    Chessboard,
    Placement,
    build_calibration_area,
    calibration_stream,
    paint_board,
    record_calibration,
    write_calibration_truth,
)
from uavterrain.sim.record.capture import GroundCameraMount
from uavterrain.sim.record.truth import list_truth_sessions
from uavterrain.sim.render.camera import zed_x_left

SCALE = 4


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    folder = tmp_path_factory.mktemp("calibration")
    truth = record_calibration(folder, SCALE, GroundCameraMount(), calibration_stream(7))
    return folder, truth


def _opencv_corners(path: Path, board: Chessboard) -> np.ndarray | None:
    """Plain OpenCV: detect on the image enlarged 2x, refine in a 5 x 5 window at full scale."""
    gray = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    big = cv2.resize(gray, None, fx=2, fy=2, interpolation=cv2.INTER_CUBIC)
    found, corners = cv2.findChessboardCorners(
        big, (board.cols, board.rows), cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
    if not found:
        return None
    pts = ((corners.reshape(-1, 2) + 0.5) / 2 - 0.5).astype(np.float32).reshape(-1, 1, 2)
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-4)
    return cv2.cornerSubPix(gray, pts, (2, 2), (-1, -1), criteria).reshape(-1, 2)


def _true_corners_px(placement: Placement, board: Chessboard, T_base_cam: np.ndarray) -> np.ndarray:
    T_cam_board = np.linalg.inv(T_base_cam) @ placement.transform()
    rvec, _ = cv2.Rodrigues(T_cam_board[:3, :3])
    uv, _ = cv2.projectPoints(board.corners_board(), rvec, T_cam_board[:3, 3],
                              zed_x_left(SCALE).K, None)
    return uv.reshape(-1, 2)


def test_board_is_found_in_every_capture_at_scale_4(recording) -> None:
    folder, _ = recording
    images = sorted((folder / "images").glob("capture_*.png"))
    assert len(images) == len(DEFAULT_PLACEMENTS) >= 6
    missed = [p.name for p in images if _opencv_corners(p, Chessboard()) is None]
    assert not missed, f"findChessboardCorners missed the board in {missed}"


def test_rendered_corners_reproject_where_opencv_projects_them(recording) -> None:
    folder, truth = recording
    board, T = Chessboard(), np.array(truth["T_base_cam"])
    for k, placement in enumerate(DEFAULT_PLACEMENTS):
        detected = _opencv_corners(folder / f"images/capture_{k:02d}.png", board)
        expected = _true_corners_px(placement, board, T)
        # match each detected corner to its nearest true one (OpenCV's numbering may be turned)
        dist = np.linalg.norm(detected[:, None] - expected[None], axis=2)
        nearest = dist.argmin(axis=1)
        assert len(set(nearest)) == len(expected), f"capture {k}: corners do not pair up"
        error = dist[np.arange(len(detected)), nearest]
        rms = float(np.sqrt(np.mean(error ** 2)))
        assert rms < 0.5, f"capture {k}: {rms:.3f} px RMS from cv2.projectPoints"
        assert error.max() < 1.0, f"capture {k}: worst corner {error.max():.2f} px off"


def test_camera_info_and_images_follow_ros_layout(recording) -> None:
    folder, _ = recording
    info = yaml.safe_load((folder / "camera_info.yaml").read_text())
    camera = zed_x_left(SCALE)
    size = (info["image_width"], info["image_height"])
    assert size == (camera.width, camera.height) == (480, 300)
    assert info["distortion_model"] == "plumb_bob"
    K = np.reshape(info["camera_matrix"]["data"], (info["camera_matrix"]["rows"],
                                                   info["camera_matrix"]["cols"]))
    np.testing.assert_allclose(K, [[185.4, 0, 239.5], [0, 185.4, 149.5], [0, 0, 1]])
    P = np.reshape(info["projection_matrix"]["data"], (3, 4))
    np.testing.assert_allclose(P[:, :3], K)
    assert info["distortion_coefficients"]["data"] == [0.0] * 5
    image = cv2.imread(str(folder / "images/capture_00.png"), cv2.IMREAD_UNCHANGED)
    assert image.shape == (300, 480, 3) and image.dtype == np.uint8


def test_capture_yaml_holds_taped_placements_not_the_truth(recording) -> None:
    folder, truth = recording
    doc = yaml.safe_load((folder / "capture.yaml").read_text())
    assert doc["board"]["inner_corners"] == {"cols": 4, "rows": 7}
    assert doc["board"]["square_m"] == 0.2
    measured = np.array([[c["x_m"], c["y_m"], c["yaw_deg"]] for c in doc["captures"]])
    true = np.array([[p.x_m, p.y_m, p.yaw_deg] for p in DEFAULT_PLACEMENTS])
    error = measured - true
    sigma = doc["measurement"]
    assert np.all(np.abs(error[:, :2]) < 4 * sigma["position_sigma_m"] + 5e-4)
    assert np.all(np.abs(error[:, 2]) < 4 * sigma["yaw_sigma_deg"] + 0.05)
    assert np.count_nonzero(error) > 12, "the tape must add measurement error"
    text = (folder / "capture.yaml").read_text()
    assert "T_base_cam" not in text and "truth" not in text
    assert [c["image"] for c in doc["captures"]] == [p["image"] for p in truth["placements"]]


def test_truth_is_the_mount_and_is_not_mistaken_for_a_session(recording, tmp_path: Path) -> None:
    _, truth = recording
    np.testing.assert_allclose(truth["T_base_cam"], GroundCameraMount().transform())
    assert truth["height_m"] == pytest.approx(0.80)
    assert truth["pitch_deg"] == pytest.approx(np.degrees(0.035))
    path = write_calibration_truth(tmp_path, truth)
    assert path == tmp_path / "calibration" / TRUTH_FILE
    assert yaml.safe_load(path.read_text())["T_base_cam"] == truth["T_base_cam"]
    assert list_truth_sessions(tmp_path) == []


def test_printed_edges_are_box_filtered_to_their_coverage() -> None:
    rng = np.random.default_rng(0)
    res, supersample = 0.01, 10
    area = build_calibration_area(res, rng, extent_m=(0.0, 3.0, -1.5, 1.5))
    board = Chessboard()
    placement = Placement(1.5037, 0.0, 0.0)
    painted = paint_board(area, board, placement, supersample=supersample).albedo[..., 0]
    # on the row y = 0.1 m (mid-square), the edge at board x = 0.1 m parts square i = 1 (left,
    # i + j = 1 + 3 even: black) from square i = 2 (white)
    edge = placement.x_m + 0.1
    i = int(round((0.1 - area.origin_xy_m[1]) / res))
    j = int(round((edge - area.origin_xy_m[0]) / res))
    left = (edge - (area.origin_xy_m[0] + (j - 0.5) * res)) / res
    expected = board.black * left + board.white * (1 - left)
    assert 0.1 < left < 0.9
    assert painted[i, j] == pytest.approx(expected, abs=(board.white - board.black) / supersample)
    assert painted[i, j - 2] == pytest.approx(board.black)
    assert painted[i, j + 2] == pytest.approx(board.white)


def test_same_seed_same_bytes(tmp_path: Path) -> None:
    kwargs = dict(placements=DEFAULT_PLACEMENTS[:1], resolution_m=0.01)
    for name in ("a", "b"):
        record_calibration(tmp_path / name, SCALE, GroundCameraMount(), calibration_stream(3),
                           **kwargs)
    for rel in ("images/capture_00.png", "capture.yaml", "camera_info.yaml"):
        assert (tmp_path / "a" / rel).read_bytes() == (tmp_path / "b" / rel).read_bytes()


def test_refuses_a_symmetric_board_and_an_unseen_placement(tmp_path: Path) -> None:
    with pytest.raises(CalibrationCaptureError, match="ambiguous"):
        Chessboard(cols=4, rows=6)
    with pytest.raises(CalibrationCaptureError, match="not wholly in view"):
        record_calibration(tmp_path, SCALE, GroundCameraMount(), np.random.default_rng(0),
                           placements=(Placement(1.2, 2.8, 0.0),), resolution_m=0.02)
    with pytest.raises(CalibrationCaptureError, match="leaves the calibration area"):
        record_calibration(tmp_path, SCALE, GroundCameraMount(), np.random.default_rng(0),
                           placements=(Placement(2.0, 3.9, 0.0),), resolution_m=0.02,
                           require_in_view=False)
