"""Which robot's bag the simulator writes: topic names, bag format, IMU mount, what is absent.

The campaign is the Warthog's (ROS 2 Humble, sqlite3, the topics of docs/simulator.md). Other
labs record other robots, and the pipeline must read their bags from params alone, so the
recorder can also write a Clearpath Husky's as its ROS 1 Noetic driver stack does: ``/imu/data``
from an IMU mounted rotated (``imu_mount_rpy_deg``, also published on ``/tf_static`` as
``base_link -> imu_link``), ``/husky_velocity_controller/odom``, GNSS only as ``/navsat/fix``, and
no power topic. ``cameras: false`` records neither the ground camera nor the drone.

The robot's physics do not change with the preset (same vehicle, same sensors at the same
rates): only the recording does, which is what a bag reader has to cope with.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from scipy.spatial.transform import Rotation

from uavterrain.core.params import read_vector
from uavterrain.sim.errors import SimError
from uavterrain.sim.records import ImuSeries


class RobotPresetError(SimError, ValueError):
    """``sim.recorder`` names an unknown robot or a malformed mount."""


@dataclass(frozen=True)
class TopicSpec:
    name: str
    msgtype: str
    frame_id: str
    latency_s: float           # receive time - header stamp (sensor driver + transport)
    rate_hz: float | None = None  # nominal; None: the median rate of the stamps


@dataclass(frozen=True)
class RobotRecording:
    """How one robot's bag is written; ``topics`` keys: imu, battery, wheel_odom, rtk_odom, fix."""

    robot: str
    bag_format: str                               # rosbag2 | rosbag1
    topics: Mapping[str, TopicSpec]
    imu_mount_rpy_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)   # R_base_imu, ROS RPY
    tf_static: bool = False                       # publish base_link -> IMU frame
    cameras: bool = True

    @property
    def R_base_imu(self) -> np.ndarray:
        return Rotation.from_euler("xyz", self.imu_mount_rpy_deg, degrees=True).as_matrix()


WARTHOG_TOPICS: dict[str, TopicSpec] = {
    "imu": TopicSpec("/mti30/data", "sensor_msgs/msg/Imu", "imu_link", 0.0010, 100.0),
    "battery": TopicSpec("/battery_logs", "sensor_msgs/msg/BatteryState", "", 0.0030, 10.0),
    "wheel_odom": TopicSpec("/warthog_velocity_controller/odom", "nav_msgs/msg/Odometry", "odom",
                            0.0015, 20.0),
    "rtk_odom": TopicSpec("/reachrs/tessellate/odom", "nav_msgs/msg/Odometry", "enu", 0.0020, 5.0),
    "fix": TopicSpec("/emlid/fix", "sensor_msgs/msg/NavSatFix", "gps_link", 0.0025, 5.0),
}
HUSKY_TOPICS: dict[str, TopicSpec] = {
    "imu": TopicSpec("/imu/data", "sensor_msgs/msg/Imu", "imu_link", 0.0010, 100.0),
    "wheel_odom": TopicSpec("/husky_velocity_controller/odom", "nav_msgs/msg/Odometry", "odom",
                            0.0015, 20.0),
    "fix": TopicSpec("/navsat/fix", "sensor_msgs/msg/NavSatFix", "navsat_link", 0.0025, 5.0),
}
TF_STATIC = TopicSpec("/tf_static", "tf2_msgs/msg/TFMessage", "", 0.0, None)
PRESETS = {"warthog": ("rosbag2", WARTHOG_TOPICS), "husky": ("rosbag1", HUSKY_TOPICS)}
WARTHOG = RobotRecording("warthog", "rosbag2", WARTHOG_TOPICS)
RECORDER_KEYS = ("robot", "imu_mount_rpy_deg", "cameras")


def recording_from_params(p: Mapping[str, Any], path: str = "sim.recorder") -> RobotRecording:
    """``sim.recorder`` -> :class:`RobotRecording` (robot preset, IMU mount, cameras)."""
    if not isinstance(p, Mapping):
        raise RobotPresetError(f"params {path} must be a mapping, got {p!r}")
    unknown = sorted(set(p) - set(RECORDER_KEYS))
    missing = [k for k in RECORDER_KEYS if k not in p]
    if unknown or missing:
        raise RobotPresetError(f"params {path}: unknown keys {unknown}, missing {missing}")
    if p["robot"] not in PRESETS:
        raise RobotPresetError(f"params {path}.robot: one of {sorted(PRESETS)}, got {p['robot']!r}")
    rpy = read_vector(p, "imu_mount_rpy_deg", path, 3, RobotPresetError)
    if not isinstance(p["cameras"], bool):
        raise RobotPresetError(f"params {path}.cameras: true or false, got {p['cameras']!r}")
    bag_format, topics = PRESETS[p["robot"]]
    # the Warthog's bags publish no static transforms; a Husky's driver stack always does
    return RobotRecording(p["robot"], bag_format, topics, rpy,  # type: ignore[arg-type]
                          tf_static=p["robot"] != "warthog", cameras=p["cameras"])


def imu_in_sensor_frame(imu: ImuSeries, R_base_imu: np.ndarray) -> ImuSeries:
    """What an IMU mounted at ``R_base_imu`` reports of base_link's motion.

    Vectors ``v_imu = R_base_imuᵀ v_base``; attitude ``q_world_imu = q_world_base ⊗ q_base_imu``.
    """
    R = np.asarray(R_base_imu, float)
    if np.array_equal(R, np.eye(3)):
        return imu
    q = (Rotation.from_quat(imu.orientation_xyzw) * Rotation.from_matrix(R)).as_quat()
    return dataclasses.replace(imu, linear_acceleration=np.asarray(imu.linear_acceleration) @ R,
                               angular_velocity=np.asarray(imu.angular_velocity) @ R,
                               orientation_xyzw=q)


def ros1_typestore() -> Any:
    """ROS 1 Noetic types plus ``tf2_msgs/TFMessage`` (not in rosbags' Noetic store)."""
    store = get_typestore(Stores.ROS1_NOETIC)
    store.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms",
                                      "tf2_msgs/msg/TFMessage"))
    return store


def to_ros1(message: Any, store: Any) -> Any:
    """A ROS 2 message object as the same message of ``store``'s ROS 1 types.

    Fields match by name up to case (ROS 1 spells CameraInfo's ``D, K, R, P`` in capitals);
    ROS 1's ``Header.seq`` is 0, as a recorder that does not count leaves it.
    """
    cls = store.types[message.__msgtype__]
    source = {f.name.lower(): f.name for f in dataclasses.fields(message)}
    values: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        if f.name == "__msgtype__":
            continue
        if f.name == "seq" and "seq" not in source:
            values["seq"] = 0
            continue
        value = getattr(message, source[f.name.lower()])
        if dataclasses.is_dataclass(value):
            value = to_ros1(value, store)
        elif isinstance(value, list) and value and dataclasses.is_dataclass(value[0]):
            value = [to_ros1(v, store) for v in value]
        values[f.name] = value
    return cls(**values)
