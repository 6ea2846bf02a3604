"""Intrinsics files: OpenCV FileStorage YAML/XML written and read back, and ROS camera_info."""

from __future__ import annotations

import re
from pathlib import Path

import cv2
import numpy as np
import pytest

import uavterrain.calib as cal

K = np.array([[612.5, 0.0, 318.25], [0.0, 611.75, 242.5], [0.0, 0.0, 1.0]])
D = np.array([-0.291, 0.107, 0.0012, -0.0004, -0.021])
CAMERA = cal.Intrinsics("lab_cam", 640, 480, K, D, "plumb_bob")


@pytest.mark.parametrize("name", ["intrinsics.yaml", "intrinsics.xml"])
def test_writer_round_trips(tmp_path: Path, name: str) -> None:
    path = cal.write_opencv_intrinsics(CAMERA, tmp_path / name)
    got = cal.read_intrinsics(path)
    np.testing.assert_array_equal(got.K, K)
    np.testing.assert_array_equal(got.D, D)
    assert (got.width, got.height, got.name) == (640, 480, "lab_cam")


@pytest.mark.parametrize("suffix, keys", [(".yml", ("camera_matrix", "distortion_coefficients")),
                                          (".xml", ("K", "D"))])
def test_file_written_by_cv2_filestorage_is_read(tmp_path: Path, suffix: str,
                                                 keys: tuple[str, str]) -> None:
    path = tmp_path / f"opencv{suffix}"
    fs = cv2.FileStorage(str(path), cv2.FileStorage_WRITE)
    fs.write("image_width", 640)
    fs.write("image_height", 480)
    fs.write(keys[0], K)
    fs.write(keys[1], D.reshape(-1, 1))       # a column, as calibrateCamera returns it
    fs.release()
    got = cal.read_intrinsics(path)
    np.testing.assert_array_equal(got.K, K)
    np.testing.assert_array_equal(got.D, D)
    assert (got.width, got.height) == (640, 480)


def test_yaml_1_0_text_as_opencv_samples_ship_it(tmp_path: Path) -> None:
    path = tmp_path / "out_camera_data.yml"
    path.write_text("%YAML:1.0\n---\nimage_size: [640, 480]\ncamera_matrix: !!opencv-matrix\n"
                    "   rows: 3\n   cols: 3\n   dt: d\n"
                    "   data: [612.5, 0., 318.25, 0., 611.75, 242.5, 0., 0., 1.]\n"
                    "distortion_coefficients: !!opencv-matrix\n   rows: 5\n   cols: 1\n   dt: d\n"
                    "   data: [-0.291, 0.107, 0.0012, -0.0004, -0.021]\n")
    got = cal.read_intrinsics(path)
    np.testing.assert_array_equal(got.K, K)
    np.testing.assert_array_equal(got.D, D)
    assert (got.width, got.height) == (640, 480)


def test_ros_camera_info_still_read(tmp_path: Path) -> None:
    path = tmp_path / "camera_info.yaml"
    path.write_text("image_width: 640\nimage_height: 480\ncamera_name: c\ncamera_matrix:\n"
                    "  rows: 3\n  cols: 3\n  data: [612.5, 0, 318.25, 0, 611.75, 242.5, 0, 0, 1]\n"
                    "distortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n"
                    "  data: [-0.291, 0.107, 0.0012, -0.0004, -0.021]\n")
    got = cal.read_intrinsics(path)
    np.testing.assert_array_equal(got.K, K)
    np.testing.assert_array_equal(got.D, D)


@pytest.mark.parametrize("text, message", [
    ("%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\n", "no camera matrix"),
    ("%YAML:1.0\n---\ncamera_matrix: [unclosed\n", "cannot read"),
])
def test_bad_opencv_file_names_it(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "bad.yml"
    path.write_text(text)
    with pytest.raises(cal.CalibrationError, match=message) as info:
        cal.read_intrinsics(path)
    assert str(path) in str(info.value)
    with pytest.raises(cal.CalibrationError, match=re.escape(str(tmp_path / "none.xml"))):
        cal.read_intrinsics(tmp_path / "none.xml")


@pytest.mark.parametrize("robot", ["warthog", "husky"])
def test_the_bags_camera_info_gives_the_intrinsics(tmp_path: Path, robot: str) -> None:
    """A ROS 2 bag folder (Warthog) or a ROS 1 .bag (Husky) written by the simulator's recorder:
    capture.yaml may name the bag instead of an intrinsics file."""
    from uavterrain.sim.record.bag import BagRecorder
    from uavterrain.sim.record.robots import recording_from_params

    preset = recording_from_params({"robot": robot, "imu_mount_rpy_deg": [0, 0, 0],
                                    "cameras": True})
    with BagRecorder(tmp_path / "bag", robot=preset) as recorder:
        recorder.write_camera_info("/camera/camera_info", "camera", [1.0, 2.0], 640, 480, K, D)
    path = tmp_path / "bag"
    path = next(path.glob("*.bag")) if robot == "husky" else path
    got = cal.read_intrinsics(path)
    np.testing.assert_array_equal(got.K, K)
    np.testing.assert_array_equal(got.D, D)
    assert (got.width, got.height) == (640, 480) and "/camera/camera_info" in got.name
