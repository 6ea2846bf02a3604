"""Pinhole geometry against OpenCV and closed forms.

Expected values were printed by OpenCV 5.1 with this snippet (and are pasted below, so a change
in either our maths or OpenCV's shows up):

    K = np.array([[741.6, 0, 959.5], [0, 741.6, 599.5], [0, 0, 1.0]])
    rvec = np.array([0.1, -0.2, 0.3]); tvec = np.array([0.5, -0.3, 2.0])
    pts = np.array([[0.0, 0.0, 0.0], [1.0, 0.5, 3.0], [-0.7, 0.2, 1.5], [0.3, -0.4, 8.0]])
    uv, _ = cv2.projectPoints(pts, rvec, tvec, K, None)
    ground = np.array([[0, 0, 0], [2, 0, 0], [2, 1.5, 0], [0, 1.5, 0], [1, 0.7, 0]], float)
    g, _ = cv2.projectPoints(ground, rvec, tvec, K, None)
    H, _ = cv2.findHomography(ground[:, :2], g.reshape(-1, 2)); H / H[2, 2]
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from uavterrain.core import geometry as geo

K_ZED = np.array([[741.6, 0, 959.5], [0, 741.6, 599.5], [0, 0, 1.0]])
RVEC = np.array([0.1, -0.2, 0.3])
TVEC = np.array([0.5, -0.3, 2.0])
POINTS = np.array([[0.0, 0.0, 0.0], [1.0, 0.5, 3.0], [-0.7, 0.2, 1.5], [0.3, -0.4, 8.0]])
OPENCV_UV = np.array([[1144.9, 488.26],
                      [1066.0288992449, 610.4662682858],
                      [851.1525564028, 488.3290320121],
                      [918.6123570482, 477.8399179379]])
OPENCV_GROUND_H = np.array([[447.8172768703, -79.6895159919, 1144.9000101117],
                            [168.0025179221, 372.8675995031, 488.2600184972],
                            [0.1050958318, 0.0340155802, 1.0]])


def _T_cam_world() -> np.ndarray:
    R, _ = cv2.Rodrigues(RVEC)
    return geo.compose_transform(R, TVEC)


def test_project_points_matches_opencv() -> None:
    uv = geo.project_points(K_ZED, _T_cam_world(), POINTS)
    np.testing.assert_allclose(uv, OPENCV_UV, atol=1e-6)


def test_points_behind_the_camera_have_no_pixel() -> None:
    uv = geo.project_points(K_ZED, np.eye(4), np.array([[0.0, 0.0, -1.0], [0.0, 0.0, 2.0]]))
    assert np.all(np.isnan(uv[0])) and np.allclose(uv[1], [959.5, 599.5])


def test_ground_plane_homography_matches_opencv() -> None:
    H = geo.homography_from_ground_plane(K_ZED, _T_cam_world())
    # findHomography is a least-squares fit: it agrees to ~1e-6 relative
    np.testing.assert_allclose(H, OPENCV_GROUND_H, rtol=1e-5, atol=1e-6)


def test_scale_intrinsics_keeps_the_image_edge_fixed() -> None:
    K4 = geo.scale_intrinsics(K_ZED, 4)
    assert K4[0, 0] == pytest.approx(185.4) and K4[1, 1] == pytest.approx(185.4)
    # the full-resolution image spans [-0.5, 1919.5]; scaled by 4 it must span [-0.5, 479.5]
    assert K4[0, 2] == pytest.approx(239.5) and K4[1, 2] == pytest.approx(149.5)
    # a ray through the full-res edge of pixel 1919 leaves the scaled image at 479.5 too
    x = (1919.5 - K_ZED[0, 2]) / K_ZED[0, 0]
    assert K4[0, 0] * x + K4[0, 2] == pytest.approx(479.5)


def test_pixel_rays_project_back_to_their_pixels() -> None:
    K = geo.scale_intrinsics(K_ZED, 8)
    rays = geo.pixel_rays(K, 240, 150)
    assert rays.shape == (150, 240, 3)
    np.testing.assert_allclose(np.linalg.norm(rays, axis=-1), 1.0, atol=1e-12)
    uv = geo.project_points(K, np.eye(4), rays.reshape(-1, 3) * 3.0)
    vv, uu = np.mgrid[0:150, 0:240]
    np.testing.assert_allclose(uv, np.column_stack([uu.ravel(), vv.ravel()]), atol=1e-9)


def test_rotation_from_rpy_matches_fixed_axis_convention() -> None:
    roll, pitch, yaw = 0.1, -0.4, 2.0
    Rx, _ = cv2.Rodrigues(np.array([roll, 0.0, 0.0]))
    Ry, _ = cv2.Rodrigues(np.array([0.0, pitch, 0.0]))
    Rz, _ = cv2.Rodrigues(np.array([0.0, 0.0, yaw]))
    R = geo.rotation_from_rpy(roll, pitch, yaw)
    np.testing.assert_allclose(R, Rz @ Ry @ Rx, atol=1e-12)
    np.testing.assert_allclose(geo.rpy_from_rotation(R), [roll, pitch, yaw], atol=1e-12)
    # REP 103: positive pitch points a z-up body's nose down
    assert (geo.rotation_from_rpy(0, 0.3, 0) @ [1, 0, 0])[2] < 0


def test_se3_inverse_and_transform_points() -> None:
    T = _T_cam_world()
    np.testing.assert_allclose(geo.se3_inverse(T) @ T, np.eye(4), atol=1e-12)
    back = geo.transform_points(geo.se3_inverse(T), geo.transform_points(T, POINTS))
    np.testing.assert_allclose(back, POINTS, atol=1e-12)


def test_optical_from_body_axes() -> None:
    R = geo.OPTICAL_FROM_BODY
    np.testing.assert_array_equal(R @ [1, 0, 0], [0, 0, 1])    # forward -> optical z
    np.testing.assert_array_equal(R @ [0, 1, 0], [-1, 0, 0])   # left -> minus optical x
    np.testing.assert_array_equal(R @ [0, 0, 1], [0, -1, 0])   # up -> minus optical y
    assert np.linalg.det(R) == pytest.approx(1.0)


def test_plane_homography_maps_projections_between_cameras() -> None:
    K1, K2 = K_ZED, geo.scale_intrinsics(K_ZED, 2)
    R21, _ = cv2.Rodrigues(np.array([0.05, 0.1, -0.02]))
    t21 = np.array([0.3, -0.1, 0.2])
    n, d = np.array([0.0, 0.6, 0.8]), 1.5            # the plane n·X1 = d in camera 1
    rng = np.random.default_rng(0)
    # points on the plane: any X1 with n·X1 = d, in front of both cameras
    a = rng.uniform(-1, 1, (20, 2))
    X1 = d * n + a[:, :1] * np.array([1.0, 0, 0]) + a[:, 1:] * np.array([0, 0.8, -0.6])
    uv1 = geo.project_points(K1, np.eye(4), X1)
    uv2 = geo.project_points(K2, geo.compose_transform(R21, t21), X1)
    H = geo.homography_from_plane(K1, K2, R21, t21, n, d)
    np.testing.assert_allclose(geo.apply_homography(H, uv1), uv2, atol=1e-8)
    H_cv, _ = cv2.findHomography(uv1, uv2)
    np.testing.assert_allclose(H, H_cv / H_cv[2, 2], rtol=1e-5, atol=1e-9)


def test_same_pose_homography_is_k2_k1_inverse() -> None:
    K2 = np.array([[500.0, 0, 300.0], [0, 500.0, 200.0], [0, 0, 1.0]])
    H = geo.homography_from_plane(K_ZED, K2, np.eye(3), np.zeros(3), [0, 0, 1.0], 5.0)
    np.testing.assert_allclose(H, K2 @ np.linalg.inv(K_ZED), atol=1e-12)


def test_bad_shapes_raise() -> None:
    with pytest.raises(geo.GeometryError):
        geo.project_points(np.eye(3), np.eye(4), np.zeros((3, 2)))
    with pytest.raises(geo.GeometryError):
        geo.se3_inverse(np.eye(3))
