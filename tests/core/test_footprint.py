"""The pixel footprints against the paper's numbers and against projected 3-D points."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from uavterrain.core import CoreError
from uavterrain.core.footprint import (
    FootprintError,
    ifov_ground_footprint_m,
    nadir_gsd_m,
    pinhole_ground_footprint_m,
    pinhole_lateral_footprint_m,
)

H_M = 0.80             # the paper's ground camera height
IFOV_RAD = 1.141e-3    # the paper's IFOV
F_PX = 876.0           # 1 / IFOV


def test_paper_ifov_footprints() -> None:
    """Sec. IV-B: 2.34 mm at 1 m and 14.38 cm at 10 m."""
    assert ifov_ground_footprint_m(1.0, H_M, IFOV_RAD) == pytest.approx(2.34e-3, rel=0.01)
    assert ifov_ground_footprint_m(10.0, H_M, IFOV_RAD) == pytest.approx(0.1438, rel=0.01)


def test_drone_gsd_at_10_m() -> None:
    assert nadir_gsd_m(10.0, 2732.0) == pytest.approx(3.66e-3, rel=0.01)


def test_exact_pinhole_agrees_with_the_first_order_formula() -> None:
    exact = pinhole_ground_footprint_m(1.0, H_M, F_PX)
    first_order = (1.0 ** 2 + H_M ** 2) / (F_PX * H_M)
    assert abs(exact / first_order - 1) < 1e-3
    # a level camera: cos²φ = d² / (d² + h²), so d² / (f·h)
    level = pinhole_ground_footprint_m(5.0, H_M, F_PX, pitch_rad=0.0)
    assert level == pytest.approx(5.0 ** 2 / (F_PX * H_M), rel=1e-3)


def _rows_and_columns(points: np.ndarray, pitch_rad: float, f_px: float) -> np.ndarray:
    """(N, 2) pixels of world points (x forward, y left, z up) seen by a camera at (0, 0, h)
    looking forward, pitched ``pitch_rad`` down, projected by OpenCV."""
    forward = np.array([np.cos(pitch_rad), 0.0, -np.sin(pitch_rad)])
    right = np.array([0.0, -1.0, 0.0])
    down = np.cross(forward, right)
    R = np.stack([right, down, forward])            # rows: the optical axes in world
    tvec = -R @ np.array([0.0, 0.0, H_M])
    K = np.array([[f_px, 0.0, 320.0], [0.0, f_px, 240.0], [0.0, 0.0, 1.0]])
    uv, _ = cv2.projectPoints(points.astype(np.float64), cv2.Rodrigues(R)[0], tvec, K, None)
    return uv.reshape(-1, 2)


@pytest.mark.parametrize("distance_m", [1.0, 5.0, 10.0])
@pytest.mark.parametrize("level", [False, True])
def test_footprints_match_projected_ground_points(distance_m: float, level: bool) -> None:
    """Two ground points δ apart along (or across) the ray's foot are δ / footprint rows (or
    columns) apart in an OpenCV projection, with the optical axis on the point or level."""
    pitch = 0.0 if level else np.arctan2(H_M, distance_m)
    delta = 1e-3
    along = np.array([[distance_m - delta / 2, 0, 0], [distance_m + delta / 2, 0, 0]])
    across = np.array([[distance_m, delta / 2, 0], [distance_m, -delta / 2, 0]])
    uv_along = _rows_and_columns(along, pitch, F_PX)
    uv_across = _rows_and_columns(across, pitch, F_PX)
    if not level:   # the point sits on the optical axis
        assert _rows_and_columns(np.array([[distance_m, 0, 0]]), pitch, F_PX)[0] == (
            pytest.approx([320.0, 240.0], abs=1e-9))
    rows = uv_along[0, 1] - uv_along[1, 1]          # the nearer point is lower in the image
    columns = uv_across[1, 0] - uv_across[0, 0]
    kw = {"pitch_rad": 0.0} if level else {}
    assert rows == pytest.approx(
        delta / pinhole_ground_footprint_m(distance_m, H_M, F_PX, **kw), rel=1e-4)
    assert columns == pytest.approx(
        delta / pinhole_lateral_footprint_m(distance_m, H_M, F_PX, **kw), rel=1e-6)


def test_vectorised_and_monotonic_in_distance() -> None:
    d = np.linspace(0.5, 20.0, 60).reshape(3, 20)
    for kw in ({}, {"pitch_rad": 0.0}, {"pitch_rad": 0.035}):
        along = pinhole_ground_footprint_m(d, H_M, F_PX, **kw)
        lateral = pinhole_lateral_footprint_m(d, H_M, F_PX, **kw)
        assert along.shape == lateral.shape == d.shape
        assert np.all(np.diff(along.ravel()) > 0) and np.all(np.diff(lateral.ravel()) > 0)
        assert np.all(lateral[d > 1.0] < along[d > 1.0])
    paper = ifov_ground_footprint_m(d, H_M, IFOV_RAD)
    assert paper.shape == d.shape and np.all(np.diff(paper.ravel()) > 0)
    assert isinstance(pinhole_ground_footprint_m(1.0, H_M, F_PX), float)


def test_a_pixel_reaching_the_horizon_has_an_infinite_footprint() -> None:
    # a level camera's pixel row straddles the horizon beyond d = 2·f·h
    assert pinhole_ground_footprint_m(2.1 * F_PX * H_M, H_M, F_PX, pitch_rad=0.0) == np.inf


@pytest.mark.parametrize("call", [
    lambda: pinhole_ground_footprint_m(1.0, 0.0, F_PX),
    lambda: pinhole_ground_footprint_m(1.0, -0.8, F_PX),
    lambda: pinhole_ground_footprint_m(1.0, H_M, 0.0),
    lambda: pinhole_ground_footprint_m(-1.0, H_M, F_PX),
    lambda: pinhole_ground_footprint_m(np.array([1.0, np.nan]), H_M, F_PX),
    lambda: pinhole_ground_footprint_m(1.0, H_M, F_PX, pitch_rad=2.0),
    lambda: pinhole_ground_footprint_m(0.0, H_M, F_PX, pitch_rad=0.0),   # straight below
    lambda: pinhole_lateral_footprint_m(1.0, H_M, -1.0),
    lambda: pinhole_lateral_footprint_m(-0.1, H_M, F_PX),
    lambda: ifov_ground_footprint_m(1.0, 0.0, IFOV_RAD),
    lambda: ifov_ground_footprint_m(1.0, H_M, 0.0),
    lambda: ifov_ground_footprint_m(np.array([1.0, -2.0]), H_M, IFOV_RAD),
    lambda: nadir_gsd_m(0.0, 2732.0),
    lambda: nadir_gsd_m(10.0, 0.0),
])
def test_bad_input_raises(call) -> None:
    with pytest.raises(FootprintError):
        call()
    assert issubclass(FootprintError, CoreError) and issubclass(FootprintError, ValueError)
