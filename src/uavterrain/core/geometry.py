"""Rigid transforms, pinhole projection and plane homographies (kornia-style verb_noun functions).

Conventions (docs/design.md): a transform ``T_a_b`` (4, 4) maps points from frame ``b`` into frame
``a`` (``p_a = T_a_b @ p_b``); body frames are x forward, y left, z up; camera optical frames are
z forward, x right, y down; pixel centres sit at integer coordinates (OpenCV), so the pixel
``(u, v)`` covers ``[u - 0.5, u + 0.5] x [v - 0.5, v + 0.5]``. Rotations from roll, pitch, yaw
are ``Rz·Ry·Rx`` (REP 103: a positive pitch lowers the nose of a z-up body).
"""

from __future__ import annotations

import numpy as np

from uavterrain.core.errors import CoreError

#: (3, 3) rotation taking vectors of a body frame whose x axis is the viewing direction (x forward,
#: y left, z up) into the camera optical frame (z forward, x right, y down): ``v_opt = R @ v_body``.
OPTICAL_FROM_BODY = np.array([[0.0, -1.0, 0.0],
                              [0.0, 0.0, -1.0],
                              [1.0, 0.0, 0.0]])


class GeometryError(CoreError, ValueError):
    """A matrix or point array has the wrong shape, or a projection is degenerate."""


def _as_matrix(a: np.ndarray, shape: tuple[int, ...], name: str) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    if a.shape != shape:
        raise GeometryError(f"{name} must have shape {shape}, got {a.shape}")
    return a


def _as_points(points: np.ndarray, dim: int, name: str = "points") -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != dim:
        raise GeometryError(f"{name} must have shape (N, {dim}), got {p.shape}")
    return p


def scale_intrinsics(K: np.ndarray, scale: float) -> np.ndarray:
    """(3, 3) intrinsics of the same camera with its image shrunk ``scale`` times.

    Focal lengths become ``f / s`` and the principal point ``(c + 0.5) / s - 0.5``: pixel
    centres are at integer coordinates, so the image's outer edge (-0.5) stays fixed.

    >>> scale_intrinsics(np.array([[800., 0, 959.5], [0, 800., 599.5], [0, 0, 1]]), 4)[:2].tolist()
    [[200.0, 0.0, 239.5], [0.0, 200.0, 149.5]]
    """
    K = _as_matrix(K, (3, 3), "K")
    if not scale > 0:
        raise GeometryError(f"scale must be > 0, got {scale}")
    out = K.copy()
    out[0, 0], out[0, 1], out[1, 1] = K[0, 0] / scale, K[0, 1] / scale, K[1, 1] / scale
    out[0, 2] = (K[0, 2] + 0.5) / scale - 0.5
    out[1, 2] = (K[1, 2] + 0.5) / scale - 0.5
    return out


def rotation_from_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """(3, 3) rotation ``Rz(yaw)·Ry(pitch)·Rx(roll)`` from angles in radians (fixed-axis x, y, z).

    >>> np.round(rotation_from_rpy(0.0, 0.0, np.pi / 2) @ [1.0, 0.0, 0.0], 12).tolist()
    [0.0, 1.0, 0.0]
    """
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def rpy_from_rotation(R: np.ndarray) -> np.ndarray:
    """(3,) ``(roll, pitch, yaw)`` radians of a (3, 3) rotation.

    Inverse of :func:`rotation_from_rpy` for ``|pitch| < pi/2``.
    """
    R = _as_matrix(R, (3, 3), "R")
    pitch = -np.arcsin(np.clip(R[2, 0], -1.0, 1.0))
    return np.array([np.arctan2(R[2, 1], R[2, 2]), pitch, np.arctan2(R[1, 0], R[0, 0])])


def compose_transform(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(4, 4) homogeneous transform from a (3, 3) rotation and a (3,) translation (m)."""
    T = np.eye(4)
    T[:3, :3] = _as_matrix(R, (3, 3), "R")
    T[:3, 3] = _as_matrix(np.ravel(t), (3,), "t")
    return T


def se3_inverse(T: np.ndarray) -> np.ndarray:
    """(4, 4) inverse of a rigid transform, using ``R^T`` rather than a general inverse."""
    T = _as_matrix(T, (4, 4), "T")
    R = T[:3, :3]
    return compose_transform(R.T, -R.T @ T[:3, 3])


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(N, 3) points (m) mapped by the (4, 4) transform ``T``."""
    T = _as_matrix(T, (4, 4), "T")
    p = _as_points(points, 3)
    return p @ T[:3, :3].T + T[:3, 3]


def project_points(K: np.ndarray, T_cam_world: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(N, 2) pixels ``(u, v)`` of (N, 3) world points (m) seen by an ideal pinhole.

    ``K`` is the (3, 3) intrinsics, ``T_cam_world`` the (4, 4) world-to-optical-frame transform.
    Points on or behind the camera's image plane (``z_cam <= 0``) get NaN: they have no image.
    """
    K = _as_matrix(K, (3, 3), "K")
    pc = transform_points(T_cam_world, points)
    uvw = pc @ K.T
    out = np.full((len(pc), 2), np.nan)
    front = pc[:, 2] > 0
    out[front] = uvw[front, :2] / uvw[front, 2:3]
    return out


def pixel_rays(K: np.ndarray, width: int, height: int) -> np.ndarray:
    """(H, W, 3) unit ray directions through every pixel centre, in the camera optical frame."""
    K = _as_matrix(K, (3, 3), "K")
    if width < 1 or height < 1:
        raise GeometryError(f"image size must be positive, got {width} x {height}")
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    pix = np.stack([u, v, np.ones_like(u)], axis=-1)
    rays = pix @ np.linalg.inv(K).T
    return rays / np.linalg.norm(rays, axis=-1, keepdims=True)


def homography_from_plane(K_src: np.ndarray, K_dst: np.ndarray, R_dst_src: np.ndarray,
                          t_dst_src: np.ndarray, normal_src: np.ndarray,
                          distance_src_m: float) -> np.ndarray:
    """(3, 3) homography taking pixels of camera ``src`` to camera ``dst`` for points of one plane.

    The plane is ``n · X_src = d`` in the source optical frame (``normal_src`` (3,) unit, ``d`` m);
    ``(R_dst_src, t_dst_src)`` maps source to destination optical frames. Then
    ``H = K_dst (R + t nᵀ / d) K_src⁻¹``, normalised so ``H[2, 2] = 1``. With the same pose
    (``R = I``, ``t = 0``) it is ``K_dst K_src⁻¹`` for any plane.
    """
    K_src = _as_matrix(K_src, (3, 3), "K_src")
    K_dst = _as_matrix(K_dst, (3, 3), "K_dst")
    R = _as_matrix(R_dst_src, (3, 3), "R_dst_src")
    t = _as_matrix(np.ravel(t_dst_src), (3,), "t_dst_src")
    n = _as_matrix(np.ravel(normal_src), (3,), "normal_src")
    if distance_src_m == 0:
        raise GeometryError("the plane passes through the source camera centre: no homography")
    H = K_dst @ (R + np.outer(t, n) / distance_src_m) @ np.linalg.inv(K_src)
    return H / H[2, 2]


def homography_from_ground_plane(K: np.ndarray, T_cam_world: np.ndarray,
                                 z_m: float = 0.0) -> np.ndarray:
    """(3, 3) homography taking world points ``(x, y, 1)`` of the plane ``z = z_m`` to pixels.

    Invert it (``np.linalg.inv``) to map pixels back onto the plane (ground-plane projection).
    """
    K = _as_matrix(K, (3, 3), "K")
    T = _as_matrix(T_cam_world, (4, 4), "T_cam_world")
    R, t = T[:3, :3], T[:3, 3]
    H = K @ np.column_stack([R[:, 0], R[:, 1], R[:, 2] * z_m + t])
    if abs(H[2, 2]) < 1e-12:
        raise GeometryError("the camera centre lies on the plane: no homography")
    return H / H[2, 2]


def apply_homography(H: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(N, 2) points mapped by the (3, 3) homography ``H`` (NaN where they go to infinity)."""
    H = _as_matrix(H, (3, 3), "H")
    p = _as_points(points, 2)
    q = np.column_stack([p, np.ones(len(p))]) @ H.T
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(np.abs(q[:, 2:3]) > 1e-15, q[:, :2] / q[:, 2:3], np.nan)
