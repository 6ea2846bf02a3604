"""The calibration stage: extrinsics from the chessboard captures, errors, and pure geometry.

Expected values of the OpenCV test were printed by OpenCV 5.1 with this snippet:

    K = np.array([[185.4, 0, 239.5], [0, 185.4, 149.5], [0, 0, 1.0]])
    i, j = np.meshgrid(np.arange(4), np.arange(7))
    obj = np.column_stack([(i.ravel() - 1.5) * 0.2, (j.ravel() - 3) * 0.2, np.zeros(28)])
    rvec = np.array([2.2, 0.15, -0.1]); tvec = np.array([0.1, 0.35, 1.8])
    uv, _ = cv2.projectPoints(obj, rvec, tvec, K, None); uv.reshape(-1, 2)[[0, 3, 24, 27]]
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

import uavterrain.calib as cal
from uavterrain.core.geometry import compose_transform
from uavterrain.sim.record.calibration_capture import (
    DEFAULT_PLACEMENTS,
    Placement,
    calibration_stream,
    record_calibration,
)
from uavterrain.sim.record.capture import GroundCameraMount

K4 = np.array([[185.4, 0, 239.5], [0, 185.4, 149.5], [0, 0, 1.0]])
INTRINSICS = cal.Intrinsics("zed_x_left", 480, 300, K4, np.zeros(5), "plumb_bob")
BOARD = cal.Board(cols=4, rows=7, square_m=0.2)
OPENCV_RVEC, OPENCV_TVEC = np.array([2.2, 0.15, -0.1]), np.array([0.1, 0.35, 1.8])
OPENCV_UV = np.array([[200.8597006025, 242.3022168841],
                      [284.2817357452, 253.992499433],
                      [230.6812090578, 147.6012770038],
                      [279.5160946498, 151.0905817031]])
#: not the default mount: higher, pitched 5.7° down, rolled and yawed a little
MOUNT = GroundCameraMount(xyz_m=(0.78, -0.04, 0.92), rpy_rad=(-0.012, 0.10, 0.015))
UNSEEN = Placement(1.2, 2.8, 0.0)  # beside the robot, outside the camera's field of view


@pytest.fixture(scope="module")
def captures(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("raw") / "calibration"
    record_calibration(folder, 4, MOUNT, calibration_stream(11),
                       placements=DEFAULT_PLACEMENTS + (UNSEEN,), require_in_view=False)
    return folder


@pytest.fixture(scope="module")
def result(captures: Path) -> cal.CalibrationResult:
    return cal.calibrate(captures)


def _copy(captures: Path, tmp_path: Path) -> Path:
    target = tmp_path / "calibration"
    shutil.copytree(captures, target)
    return target


# -- against the simulated mount ---------------------------------------------------------------

def test_recovers_the_true_mount(result: cal.CalibrationResult) -> None:
    est, true = cal.mount_angles(result.T_base_cam), cal.mount_angles(MOUNT.transform())
    assert abs(est["height_m"] - true["height_m"]) < 0.01
    assert abs(est["pitch_deg"] - true["pitch_deg"]) < 0.3
    assert abs(est["roll_deg"] - true["roll_deg"]) < 0.3
    # x, y and yaw rest on the tape (σ 5 mm, 0.5° per placement)
    assert abs(est["x_m"] - true["x_m"]) < 0.03 and abs(est["y_m"] - true["y_m"]) < 0.03
    assert abs(est["yaw_deg"] - true["yaw_deg"]) < 1.0
    R = result.T_base_cam[:3, :3]
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-9)


def test_unseen_board_is_skipped_and_reported(result: cal.CalibrationResult,
                                              tmp_path: Path) -> None:
    assert len(result.views) == len(DEFAULT_PLACEMENTS)
    assert [s["image"] for s in result.skipped] == ["images/capture_08.png"]
    assert "not found" in result.skipped[0]["reason"]
    doc = yaml.safe_load(cal.write_calibration(result, tmp_path / "calibration.yaml",
                                               "data/raw/calibration").read_text())
    assert doc["captures"] == {"listed": 9, "used": 8, "skipped": 1,
                               "skipped_files": result.skipped}


def test_calibration_yaml_reports_errors_and_spread(result: cal.CalibrationResult,
                                                    tmp_path: Path) -> None:
    doc = yaml.safe_load(cal.write_calibration(result, tmp_path / "c.yaml", "src").read_text())
    assert np.shape(doc["T_base_cam"]) == (4, 4)
    assert doc["mount"]["height_m"] == pytest.approx(doc["T_base_cam"][2][3], abs=1e-6)
    np.testing.assert_allclose(doc["intrinsics"]["camera_matrix"], K4)
    assert doc["reprojection_rms_px"]["overall"] < 0.3
    assert all(c["rms_px"] < 0.5 and c["corners"] == 28 for c in doc["per_capture"])
    for key in ("height_m", "pitch_deg", "roll_deg"):
        s = doc["spread"][key]
        assert s["min"] <= doc["mount"][key] + 3 * doc["mount_standard_error"][key] + 1e-3
        assert s["std"] >= 0
    assert doc["spread"]["height_m"]["max"] - doc["spread"]["height_m"]["min"] < 0.01


def test_every_board_is_numbered_as_printed(captures: Path, result: cal.CalibrationResult) -> None:
    # the board's own PnP pose, carried by the tape, lands near the taped placement and face up
    for view in result.views:
        T_base_board = result.T_base_cam @ view.T_cam_board
        c = view.capture
        assert T_base_board[:2, 3] == pytest.approx([c.x_m, c.y_m], abs=0.05)
        assert T_base_board[2, 2] > 0.999
        yaw = np.degrees(np.arctan2(T_base_board[1, 0], T_base_board[0, 0]))
        assert yaw == pytest.approx(c.yaw_deg, abs=2.0)


def test_canonical_order_undoes_opencv_mirrors_and_turns(captures: Path,
                                                         result: cal.CalibrationResult) -> None:
    view = result.views[0]
    gray = cv2.cvtColor(cal.read_capture_image(view.capture.image), cv2.COLOR_RGB2GRAY)
    g = view.corners_px.reshape(BOARD.rows, BOARD.cols, 2)
    for permuted in (g, g[::-1], g[:, ::-1], g[::-1, ::-1]):
        got = cal.canonical_order(gray, permuted.reshape(-1, 2), BOARD)
        np.testing.assert_array_equal(got, view.corners_px)


# -- bad input ---------------------------------------------------------------------------------

def test_missing_capture_yaml_names_the_file(tmp_path: Path) -> None:
    with pytest.raises(cal.CalibrationError, match=re.escape(f"no capture.yaml in {tmp_path}")):
        cal.calibrate(tmp_path)


@pytest.mark.parametrize("text, message", [
    ("board: [unclosed\n", "is not valid YAML"),
    ("- just\n- a list\n", "must hold a mapping"),
    ("board: {square_m: 0.2}\ncaptures: []\n", "malformed"),
])
def test_garbled_capture_yaml_names_the_file(captures: Path, tmp_path: Path, text: str,
                                             message: str) -> None:
    folder = _copy(captures, tmp_path)
    (folder / "capture.yaml").write_text(text)
    with pytest.raises(cal.CalibrationError, match=message) as info:
        cal.calibrate(folder)
    assert str(folder / "capture.yaml") in str(info.value)


def test_missing_image_and_camera_info_name_the_file(captures: Path, tmp_path: Path) -> None:
    folder = _copy(captures, tmp_path)
    (folder / "images/capture_03.png").unlink()
    with pytest.raises(cal.CalibrationError, match="capture_03.png"):
        cal.calibrate(folder)
    (folder / "camera_info.yaml").unlink()
    with pytest.raises(cal.CalibrationError, match="camera_info.yaml"):
        cal.calibrate(folder)


def test_all_captures_failing_is_an_error(captures: Path, tmp_path: Path) -> None:
    folder = _copy(captures, tmp_path)
    doc = yaml.safe_load((folder / "capture.yaml").read_text())
    doc["captures"] = doc["captures"][-1:]
    (folder / "capture.yaml").write_text(yaml.safe_dump(doc))
    with pytest.raises(cal.CalibrationError, match="0 usable captures of 1.*capture_08.png"):
        cal.calibrate(folder)


def test_settings_take_every_key_from_params() -> None:
    section = {k: getattr(cal.Settings(), k) for k in cal.Settings.__dataclass_fields__}
    assert cal.Settings.from_params(section) == cal.Settings()
    with pytest.raises(cal.CalibrationError, match=r"unknown keys \['extra'\]"):
        cal.Settings.from_params({**section, "extra": 1})
    with pytest.raises(cal.CalibrationError, match=r"missing keys \['min_captures'\]"):
        cal.Settings.from_params({k: v for k, v in section.items() if k != "min_captures"})


# -- pure geometry -----------------------------------------------------------------------------

def _camera(height_m: float, pitch_deg: float) -> np.ndarray:
    """(4, 4) T_base_cam of a camera at (0.7, 0.1, h) looking forward, pitched down, by hand."""
    p = np.radians(pitch_deg)
    z = np.array([np.cos(p), 0.0, -np.sin(p)])    # optical axis: forward and down
    x = np.array([0.0, -1.0, 0.0])                # image right = robot right
    return compose_transform(np.column_stack([x, np.cross(z, x), z]), [0.7, 0.1, height_m])


def test_mount_angles_of_a_hand_built_camera() -> None:
    m = cal.mount_angles(_camera(0.85, 7.0))
    assert m == pytest.approx({"x_m": 0.7, "y_m": 0.1, "height_m": 0.85, "roll_deg": 0.0,
                               "pitch_deg": 7.0, "yaw_deg": 0.0}, abs=1e-12)


def test_project_matches_pasted_opencv_values() -> None:
    T = compose_transform(cv2.Rodrigues(OPENCV_RVEC)[0], OPENCV_TVEC)
    uv = cal.project(BOARD.corners_board(), T, INTRINSICS)
    np.testing.assert_allclose(uv[[0, 3, 24, 27]], OPENCV_UV, atol=1e-8)
    T_back, rms = cal.solve_board_pose(uv, BOARD, INTRINSICS)
    np.testing.assert_allclose(T_back, T, atol=1e-8)
    assert rms < 1e-8


def _synthetic_views(T_base_cam: np.ndarray, tape_error: np.ndarray) -> list[cal.BoardView]:
    """Corners projected by cv2.projectPoints from true placements; taped ones are off."""
    T_cam_base = np.linalg.inv(T_base_cam)
    views = []
    for k, p in enumerate(DEFAULT_PLACEMENTS[:5]):
        T_cam_board = T_cam_base @ cal.board_transform(p.x_m, p.y_m, p.yaw_deg)
        rvec = cv2.Rodrigues(T_cam_board[:3, :3])[0]
        uv, _ = cv2.projectPoints(BOARD.corners_board(), rvec, T_cam_board[:3, 3], K4, None)
        dx, dy, dyaw = tape_error[k]
        capture = cal.Capture(f"c{k}.png", Path(f"c{k}.png"), p.x_m + dx, p.y_m + dy,
                              p.yaw_deg + dyaw)
        pose, rms = cal.solve_board_pose(uv.reshape(-1, 2), BOARD, INTRINSICS)
        views.append(cal.BoardView(capture, uv.reshape(-1, 2), pose, rms))
    return views


def _capture_set(views: list[cal.BoardView]) -> cal.CaptureSet:
    return cal.CaptureSet(Path("."), BOARD, INTRINSICS, tuple(v.capture for v in views), 0.005, 0.5)


def test_joint_solve_recovers_an_exact_setup() -> None:
    T = _camera(0.9, 8.0)
    views = _synthetic_views(T, np.zeros((5, 3)))
    solved = cal.solve_extrinsics(views, _capture_set(views))
    np.testing.assert_allclose(solved.T_base_cam, T, atol=1e-7)
    np.testing.assert_allclose(solved.T_base_cam_tape, T, atol=1e-7)
    assert max(v.rms_px for v in views) < 1e-6


def test_tape_errors_move_only_x_y_and_yaw() -> None:
    # a board on the ground fixes height, roll and pitch; the tape only x, y and yaw
    T = _camera(0.9, 8.0)
    error = np.random.default_rng(5).normal(0.0, [0.01, 0.01, 1.0], (5, 3))
    views = _synthetic_views(T, error)
    solved = cal.solve_extrinsics(views, _capture_set(views))
    est, true = cal.mount_angles(solved.T_base_cam), cal.mount_angles(T)
    tape_only = cal.mount_angles(solved.T_base_cam_tape)
    for key, tol in (("height_m", 1e-5), ("roll_deg", 1e-3), ("pitch_deg", 1e-3)):
        assert est[key] == pytest.approx(true[key], abs=tol), key
    # one PnP over the boards at their taped placements lets the tape tilt the camera
    # (printed: height +10.1 mm, roll +0.30°, pitch +0.11°)
    assert abs(tape_only["height_m"] - true["height_m"]) > 0.005
    assert abs(tape_only["roll_deg"] - true["roll_deg"]) > 0.1
    # each board's own estimate has exact height, roll and pitch as well
    for view in views:
        m = cal.mount_angles(view.T_base_cam)
        assert (m["height_m"], m["roll_deg"], m["pitch_deg"]) == pytest.approx(
            (true["height_m"], true["roll_deg"], true["pitch_deg"]), abs=1e-6)
    shift = np.hypot(est["x_m"] - true["x_m"], est["y_m"] - true["y_m"])
    assert 1e-4 < shift < 0.03 and abs(est["yaw_deg"] - true["yaw_deg"]) < 2.0
