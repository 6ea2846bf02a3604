"""The roof marker's dictionary: a cv2.aruco predefined name or an OpenCV dictionary file."""

from __future__ import annotations

import re
from pathlib import Path

import cv2
import numpy as np
import pytest

from uavterrain.sync.errors import SyncError
from uavterrain.sync.marker import detect_marker, make_marker_detector, read_marker_dictionary

SIDE_PX, OFFSET_PX = 120, 60


def _draw(dictionary: cv2.aruco.Dictionary, marker_id: int) -> tuple[np.ndarray, np.ndarray]:
    """(240, 240) uint8 frame with the marker on white, and its (4, 2) true corners (px).

    ``generateImageMarker`` fills pixel k with the module covering ``[k, k+1)``, so the
    marker's outer corners lie on pixel edges: at ``OFFSET_PX - 0.5`` with centres at integers.
    """
    frame = np.full((240, 240), 255, np.uint8)
    frame[OFFSET_PX:OFFSET_PX + SIDE_PX, OFFSET_PX:OFFSET_PX + SIDE_PX] = \
        dictionary.generateImageMarker(marker_id, SIDE_PX)
    lo, hi = OFFSET_PX - 0.5, OFFSET_PX + SIDE_PX - 0.5
    return frame, np.array([[lo, lo], [hi, lo], [hi, hi], [lo, hi]])   # ArUco order: TL, TR, BR, BL


def _write(dictionary: cv2.aruco.Dictionary, path: Path) -> Path:
    fs = cv2.FileStorage(str(path), cv2.FileStorage_WRITE)
    dictionary.writeDictionary(fs)
    fs.release()
    return path


@pytest.fixture()
def custom() -> cv2.aruco.Dictionary:
    # 6 x 6 bits: no predefined 4 x 4 detector can decode these markers
    return cv2.aruco.extendDictionary(12, 6, randomSeed=7)


@pytest.mark.parametrize("suffix", [".yml", ".xml"])
def test_dictionary_file_is_read_and_its_marker_detected(custom: cv2.aruco.Dictionary,
                                                         tmp_path: Path, suffix: str) -> None:
    path = _write(custom, tmp_path / f"roof{suffix}")
    read = read_marker_dictionary(path)
    assert read.markerSize == 6
    np.testing.assert_array_equal(read.bytesList, custom.bytesList)
    frame, truth = _draw(custom, 9)
    found = detect_marker(frame, make_marker_detector(path), 9)
    assert found is not None
    np.testing.assert_allclose(found, truth, atol=0.5)
    # the same frame is not the predefined dictionary's marker: the file is what decodes it
    assert detect_marker(frame, make_marker_detector("DICT_4X4_50"), 9) is None


def test_relative_dictionary_path_is_taken_from_the_project_root(custom: cv2.aruco.Dictionary,
                                                                 tmp_path: Path) -> None:
    (tmp_path / "config").mkdir()
    _write(custom, tmp_path / "config" / "roof.yml")
    frame, truth = _draw(custom, 3)
    found = detect_marker(frame, make_marker_detector("config/roof.yml", root=tmp_path), 3)
    assert found is not None and np.abs(found - truth).max() < 0.5
    with pytest.raises(SyncError, match=re.escape(str(tmp_path / "other" / "roof.yml"))):
        read_marker_dictionary("other/roof.yml", root=tmp_path)


def test_predefined_name_still_works() -> None:
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    frame, truth = _draw(dictionary, 17)
    found = detect_marker(frame, make_marker_detector("DICT_4X4_50"), 17)
    assert found is not None
    np.testing.assert_allclose(found, truth, atol=0.5)
    assert detect_marker(frame, make_marker_detector("DICT_4X4_50"), 16) is None


@pytest.mark.parametrize("text", ["just: [a, mapping]\n", "not yaml at all: [\n",
                                  "%YAML:1.0\n---\nnmarkers: 2\nmarkersize: 4\n"])
def test_unreadable_dictionary_file_names_it(tmp_path: Path, text: str) -> None:
    path = tmp_path / "bad.yml"
    path.write_text(text)
    with pytest.raises(SyncError, match=re.escape(str(path))):
        make_marker_detector(path)


def test_params_and_the_drone_patches_take_a_dictionary_file(custom, tmp_path: Path) -> None:
    """robot.marker.dictionary may name the file; the drone patches then model its 6 x 6 bits."""
    from uavterrain.core.params import ParamsError
    from uavterrain.core.robot import RoofMarker
    from uavterrain.dataset.uav import marker_modules

    path = _write(custom, tmp_path / "lab_markers.yml")
    section = {"dictionary": str(path), "id": 3, "side_m": 0.2, "height_m": 0.5,
               "xy_m": [0.0, 0.0], "yaw_deg": 0.0}
    assert RoofMarker.from_params(section).dictionary == str(path)
    assert marker_modules(str(path)) == 6 + 2 and marker_modules("DICT_4X4_50") == 4 + 2
    with pytest.raises(ParamsError, match="neither a cv2.aruco predefined name nor a file"):
        RoofMarker.from_params({**section, "dictionary": str(tmp_path / "absent.yml")})
