"""The simulated cameras: ideal pinholes, their poses, and the sensor effects they share.

Both cameras go through the same renderer (``uavterrain.sim.render.renderer``) and the same sensor
chain (:func:`apply_sensor`, :func:`encode_jpeg`); they differ only in resolution, intrinsics and
pose, so any advantage of one view comes from geometry, never from a per-view fudge
(docs/design.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from uavterrain.core.geometry import (
    OPTICAL_FROM_BODY,
    compose_transform,
    rotation_from_rpy,
    scale_intrinsics,
)
from uavterrain.sim.errors import SimError

#: where the ZED X left camera sits in base_link (m): just ahead of the body's front face
#: (x = 0.76 m) so that no ray of its ±52° field of view can meet the robot's own box.
ZED_X_MOUNT_XYZ_M = (0.78, 0.0, 0.80)


class CameraError(SimError, ValueError):
    """A camera is malformed (size, intrinsics) or a sensor input is out of range."""


@dataclass(frozen=True)
class PinholeCamera:
    """An ideal pinhole (zero distortion): ``width x height`` pixels, (3, 3) intrinsics ``K``."""

    width: int
    height: int
    K: np.ndarray
    name: str = "camera"

    def __post_init__(self) -> None:
        K = np.asarray(self.K, dtype=np.float64)
        if K.shape != (3, 3) or not (K[0, 0] > 0 and K[1, 1] > 0) or K[2, 2] != 1:
            raise CameraError(f"{self.name}: K must be (3, 3) with fx, fy > 0 and K[2, 2] = 1")
        if self.width < 1 or self.height < 1:
            raise CameraError(f"{self.name}: image size must be positive, "
                              f"got {self.width}x{self.height}")
        object.__setattr__(self, "K", K)

    @property
    def focal_px(self) -> float:
        return float(self.K[0, 0])

    @property
    def fov_deg(self) -> tuple[float, float]:
        """(horizontal, vertical) field of view, degrees, edge to edge of the pixel grid."""
        fx, fy, cx, cy = self.K[0, 0], self.K[1, 1], self.K[0, 2], self.K[1, 2]
        h = np.arctan((cx + 0.5) / fx) + np.arctan((self.width - 0.5 - cx) / fx)
        v = np.arctan((cy + 0.5) / fy) + np.arctan((self.height - 0.5 - cy) / fy)
        return float(np.degrees(h)), float(np.degrees(v))


def pinhole_camera(name: str, width_px: int, height_px: int, focal_px: float,
                   scale: float = 1) -> PinholeCamera:
    """A centred pinhole of a ``width_px x height_px`` sensor, shrunk ``scale`` times.

    The scaled size is rounded to whole pixels; the intrinsics follow ``f / s`` and
    ``(c + 0.5) / s - 0.5``.
    """
    if not scale >= 1:
        raise CameraError(f"{name}: scale must be >= 1, got {scale}")
    K = np.array([[focal_px, 0.0, (width_px - 1) / 2],
                  [0.0, focal_px, (height_px - 1) / 2],
                  [0.0, 0.0, 1.0]])
    return PinholeCamera(int(round(width_px / scale)), int(round(height_px / scale)),
                         scale_intrinsics(K, scale), name)


def every_nth_pixel(camera: PinholeCamera, step: int) -> PinholeCamera:
    """The pinhole whose pixel ``(u, v)`` is pixel ``(step·u, step·v)`` of ``camera``: the same
    rays through a sparser grid, ``ceil(width / step) x ceil(height / step)`` pixels, with
    ``(3, 3)`` intrinsics ``diag(1/step, 1/step, 1) @ K``.

    >>> every_nth_pixel(zed_x_left(4), 3).K[0].round(3).tolist()
    [61.8, 0.0, 79.833]
    """
    if isinstance(step, bool) or not isinstance(step, int) or step < 1:
        raise CameraError(f"{camera.name}: step must be a positive integer, got {step!r}")
    if step == 1:
        return camera
    K = np.diag([1.0 / step, 1.0 / step, 1.0]) @ camera.K
    return PinholeCamera(-(-camera.width // step), -(-camera.height // step), K,
                         f"{camera.name}/{step}")


def zed_x_left(scale: float = 1) -> PinholeCamera:
    """The robot's ZED X left camera: 1920 x 1200 / s, f = 741.6 / s px (104.6° x 77.9°)."""
    return pinhole_camera("zed_x_left", 1920, 1200, 741.6, scale)


def mavic_3e(scale: float = 1) -> PinholeCamera:
    """The drone's Mavic 3E wide camera: 3840 x 2160 / s, f = 2732 / s px (70.2° HFOV)."""
    return pinhole_camera("mavic_3e", 3840, 2160, 2732.0, scale)


def mount_transform(xyz_m: tuple[float, float, float],
                    rpy_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """(4, 4) ``T_body_cam``: the optical frame of a camera at ``xyz_m`` in a body frame.

    The camera looks along the body's x axis turned by ``rpy_rad`` (roll, pitch, yaw; a positive
    pitch tilts it down).
    """
    R_body_look = rotation_from_rpy(*rpy_rad)
    return compose_transform(R_body_look @ OPTICAL_FROM_BODY.T, np.asarray(xyz_m, dtype=np.float64))


def camera_pose(T_world_body: np.ndarray, T_body_cam: np.ndarray) -> np.ndarray:
    """(4, 4) ``T_world_cam`` of a camera mounted on a moving body."""
    return np.asarray(T_world_body, dtype=np.float64) @ np.asarray(T_body_cam, dtype=np.float64)


def body_pose(xyz_m: tuple[float, float, float], rpy_rad: tuple[float, float, float]) -> np.ndarray:
    """(4, 4) ``T_world_body`` of a body at ENU ``xyz_m`` with attitude ``(roll, pitch, yaw)``."""
    return compose_transform(rotation_from_rpy(*rpy_rad), np.asarray(xyz_m, dtype=np.float64))


def nadir_pose(xyz_m: tuple[float, float, float], yaw_rad: float,
               tilt_rad: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """(4, 4) ``T_world_cam`` of a gimbal camera looking straight down from ENU ``xyz_m``.

    The image's up direction points along ``yaw_rad`` (ENU, counter-clockwise from east);
    ``tilt_rad`` = (roll, pitch) residual of the gimbal about nadir.
    """
    T_world_gimbal = body_pose(xyz_m, (tilt_rad[0], np.pi / 2 + tilt_rad[1], yaw_rad))
    return camera_pose(T_world_gimbal, mount_transform((0.0, 0.0, 0.0)))


def look_at_pose(eye_m: np.ndarray, target_m: np.ndarray,
                 up: np.ndarray = (0.0, 0.0, 1.0)) -> np.ndarray:
    """(4, 4) ``T_world_cam`` of a camera at ``eye_m`` whose optical axis meets ``target_m``."""
    eye, target, up = (np.asarray(a, dtype=np.float64) for a in (eye_m, target_m, up))
    z = target - eye
    if np.linalg.norm(z) == 0:
        raise CameraError("look_at_pose: eye and target coincide")
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:
        raise CameraError("look_at_pose: viewing direction is parallel to up")
    x /= np.linalg.norm(x)
    return compose_transform(np.column_stack([x, np.cross(z, x), z]), eye)


# -- sensor effects shared by every camera ----------------------------------------------------

@dataclass(frozen=True)
class SensorModel:
    """A linear sensor with auto-exposure, shot and read noise, then sRGB encoding."""

    full_well_e: float = 8000.0     # electrons at full scale (linear value 1.0)
    read_noise_e: float = 3.0       # RMS read noise, electrons
    target_mean: float = 0.18       # auto-exposure puts the frame's mean luminance here (linear)
    max_exposure: float = 1e4       # gain cap, so a black frame does not explode into noise


def auto_exposure(radiance: np.ndarray, sensor: SensorModel = SensorModel()) -> float:
    """Exposure (linear gain) that brings the mean Rec.709 luminance of ``radiance`` to target."""
    lum = float(np.mean(np.asarray(radiance, dtype=np.float64) @ [0.2126, 0.7152, 0.0722]))
    return min(sensor.max_exposure, sensor.target_mean / lum) if lum > 0 else sensor.max_exposure


def apply_sensor(radiance: np.ndarray, rng: np.random.Generator,
                 sensor: SensorModel = SensorModel(),
                 exposure: float | None = None) -> tuple[np.ndarray, float]:
    """(H, W, 3) uint8 sRGB image from (H, W, 3) linear radiance, and the exposure used.

    ``exposure`` None means auto-exposure from this frame's mean; pass a value to hold it (video).
    Noise is photon shot noise (Gaussian approximation of Poisson) plus read noise, drawn from
    ``rng`` so the same generator state gives the same bytes.
    """
    radiance = np.asarray(radiance, dtype=np.float32)
    if radiance.ndim != 3 or radiance.shape[2] != 3:
        raise CameraError(f"radiance must be (H, W, 3), got {radiance.shape}")
    gain = auto_exposure(radiance, sensor) if exposure is None else float(exposure)
    electrons = np.clip(radiance * np.float32(gain * sensor.full_well_e), 0.0, None)
    noise = rng.standard_normal(radiance.shape, dtype=np.float32)
    electrons += noise * np.sqrt(electrons + np.float32(sensor.read_noise_e ** 2))
    linear = np.clip(electrons / np.float32(sensor.full_well_e), 0.0, 1.0)
    srgb = np.where(linear <= 0.0031308, 12.92 * linear, 1.055 * linear ** (1 / 2.4) - 0.055)
    return np.round(srgb * 255.0).astype(np.uint8), gain


def encode_jpeg(image_rgb: np.ndarray, quality: int = 90) -> bytes:
    """JPEG bytes of an (H, W, 3) uint8 RGB image (OpenCV's encoder)."""
    image_rgb = np.asarray(image_rgb)
    if image_rgb.dtype != np.uint8 or image_rgb.ndim != 3 or image_rgb.shape[2] != 3:
        raise CameraError(f"encode_jpeg takes (H, W, 3) uint8, "
                          f"got {image_rgb.dtype} {image_rgb.shape}")
    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(image_rgb, cv2.COLOR_RGB2BGR),
                           [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise CameraError("OpenCV failed to encode the JPEG")
    return buf.tobytes()


def decode_jpeg(data: bytes) -> np.ndarray:
    """(H, W, 3) uint8 RGB image from JPEG bytes."""
    bgr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if bgr is None:
        raise CameraError("not a decodable JPEG")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
