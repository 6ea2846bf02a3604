"""Camera recordings of a session: the robot's ZED X frames and the drone's nadir video.

Both cameras go through the same renderer and the same sensor model; they differ only in pose,
intrinsics, resolution and rate. The robot's body (with its ArUco marker) is in the scene for both:
the ground camera sits ahead of the body's front, so its rays simply never meet it.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from uavterrain.sim.errors import SimError
from uavterrain.sim.record.bag import (
    GROUND_CAMERA_FRAME,
    GROUND_CAMERA_INFO_TOPIC,
    GROUND_IMAGE_TOPIC,
    BagRecorder,
)
from uavterrain.sim.records import TrueMotion
from uavterrain.sim.render.camera import (
    PinholeCamera,
    SensorModel,
    apply_sensor,
    auto_exposure,
    body_pose,
    camera_pose,
    encode_jpeg,
    mavic_3e,
    mount_transform,
    nadir_pose,
    zed_x_left,
)
from uavterrain.sim.render.renderer import (
    Lighting,
    RenderWorld,
    Scene,
    prepare_world,
    render,
    robot_box,
)
from uavterrain.sim.vehicle.drone import DroneConfig, DroneTrajectory, fly_drone


class CaptureError(SimError, RuntimeError):
    """A camera recording cannot be made (bad rate, video writer failure)."""


@dataclass(frozen=True)
class GroundCameraMount:
    """The ZED X left camera on the Warthog: position in base_link and tilt (the true
    extrinsics)."""

    xyz_m: tuple[float, float, float] = (0.80, 0.06, 0.80)   # ahead of the 0.76 m body front
    rpy_rad: tuple[float, float, float] = (0.004, 0.035, 0.0)  # about level, slightly down

    def transform(self) -> np.ndarray:
        """(4, 4) ``T_base_cam`` of the optical frame."""
        return mount_transform(self.xyz_m, self.rpy_rad)


def pose_at(truth: TrueMotion, t: np.ndarray) -> np.ndarray:
    """(N, 4, 4) ``T_world_base`` interpolated from the true motion at robot-clock times ``t``."""
    t = np.atleast_1d(np.asarray(t, dtype=np.float64))
    yaw = np.interp(t, truth.t, np.unwrap(truth.yaw_rad))
    values = [np.interp(t, truth.t, a) for a in (truth.x_m, truth.y_m, truth.z_m,
                                                 truth.roll_rad, truth.pitch_rad)]
    return np.stack([body_pose((x, y, z), (r, p, w))
                     for x, y, z, r, p, w in zip(*values, yaw)])


def frame_times(t_start: float, t_end: float, rate_hz: float) -> np.ndarray:
    if not rate_hz > 0:
        raise CaptureError(f"camera rate must be > 0 Hz, got {rate_hz}")
    return t_start + np.arange(int(np.floor((t_end - t_start) * rate_hz)) + 1) / rate_hz


def render_frame(rw: RenderWorld, camera: PinholeCamera, T_world_cam: np.ndarray,
                 T_world_base: np.ndarray, seed: int) -> np.ndarray:
    """(H, W, 3) linear radiance of one frame, the robot's body in the scene."""
    scene = Scene(bodies=(robot_box(T_world_base),), lighting=rw.lighting)
    return render(rw, camera, T_world_cam, scene, seed=seed)


def ground_camera_jpegs(rw: RenderWorld, truth: TrueMotion, stamps_s: np.ndarray,
                        camera: PinholeCamera, mount: GroundCameraMount, rng: np.random.Generator,
                        quality: int, sensor: SensorModel = SensorModel()) -> Iterator[bytes]:
    """JPEG frames of the ground camera at ``stamps_s``, rendered lazily one by one."""
    T_base_cam = mount.transform()
    for k, (_t, T_world_base) in enumerate(zip(stamps_s, pose_at(truth, stamps_s))):
        radiance = render_frame(rw, camera, camera_pose(T_world_base, T_base_cam), T_world_base,
                                seed=k)
        image, _ = apply_sensor(radiance, rng, sensor)
        yield encode_jpeg(image, quality)


def add_ground_camera(recorder: BagRecorder, rw: RenderWorld, truth: TrueMotion, scale: int,
                      rate_hz: float, quality: int, rng: np.random.Generator,
                      mount: GroundCameraMount = GroundCameraMount()) -> int:
    """Register the ZED X image and camera_info topics on ``recorder``; return the frame count."""
    camera = zed_x_left(scale)
    stamps = frame_times(truth.t[0], truth.t[-1], rate_hz)
    recorder.write_compressed_images(GROUND_IMAGE_TOPIC, GROUND_CAMERA_FRAME, stamps,
                                     ground_camera_jpegs(rw, truth, stamps, camera, mount, rng,
                                                         quality),
                                     rate_hz=rate_hz)
    recorder.write_camera_info(GROUND_CAMERA_INFO_TOPIC, GROUND_CAMERA_FRAME, stamps, camera.width,
                               camera.height, camera.K, np.zeros(5), rate_hz=rate_hz)
    return len(stamps)


def record_drone_video(folder: Path, rw: RenderWorld, truth: TrueMotion, scale: int, fps: float,
                       drone: DroneConfig, rng: np.random.Generator, drone_clock_start_s: float,
                       sensor: SensorModel = SensorModel()) -> DroneTrajectory:
    """Write ``folder/video.mp4`` and ``folder/video.yaml``; return the flight (truth).

    The exposure follows the scene slowly, as a video auto-exposure does, rather than per frame.
    """
    camera = mavic_3e(scale)
    flight = fly_drone(truth, fps, drone, rng, drone_clock_start_s)
    folder.mkdir(parents=True, exist_ok=True)
    video = folder / "video.mp4"
    # written under a temporary name and renamed when complete: no half video looks finished
    partial = folder / ".video.partial.mp4"
    writer = cv2.VideoWriter(str(partial), cv2.VideoWriter_fourcc(*"mp4v"), fps,
                             (camera.width, camera.height))
    if not writer.isOpened():
        raise CaptureError(f"OpenCV cannot open an MP4 writer for {video}")
    exposure = None
    try:
        robot = pose_at(truth, np.clip(flight.t, truth.t[0], truth.t[-1]))
        for k in range(len(flight.t)):
            T_world_cam = nadir_pose(tuple(flight.position_m[k]), float(flight.yaw_rad[k]),
                                     tuple(flight.tilt_rad[k]))
            radiance = render_frame(rw, camera, T_world_cam, robot[k], seed=k)
            target = auto_exposure(radiance, sensor)
            exposure = target if exposure is None else exposure + 0.2 * (target - exposure)
            image, _ = apply_sensor(radiance, rng, sensor, exposure=exposure)
            writer.write(cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    except BaseException:
        writer.release()
        partial.unlink(missing_ok=True)
        raise
    writer.release()
    partial.replace(video)
    meta: dict[str, Any] = {
        "file": video.name, "camera": "DJI Mavic 3E wide (simulated)", "fps": float(fps),
        "width": camera.width, "height": camera.height, "frame_count": len(flight.t),
        "start_time_s": float(flight.t_drone[0]),
        "time_base": "drone clock, seconds; frame k is at start_time_s + k / fps",
        "camera_matrix": np.asarray(camera.K).round(6).tolist(),
        "distortion_coefficients": [0.0] * 5,
        "gimbal": "nadir (pitch -90 deg), stabilised",
        "nominal_altitude_m": float(drone.altitude_m),
    }
    (folder / "video.yaml").write_text(yaml.safe_dump(meta, sort_keys=False), encoding="utf-8")
    return flight


def prepare_session_world(world, lighting: Lighting | None = None) -> RenderWorld:
    """The renderer's acceleration structures of a world under the session's daylight (built once
    per session; the renderer's default sun when ``lighting`` is None)."""
    return prepare_world(world) if lighting is None else prepare_world(world, lighting)
