"""Turn the simulated sensors' arrays into the ROS 2 bag the real Warthog would have recorded.

A :class:`BagRecorder` collects one message stream per topic and writes them all when it closes,
merged in receive-time order as a live ``ros2 bag record`` stores them. Each message carries two
times: the header stamp (the series' ``t``, robot clock, exact to the nanosecond) and the bag's
receive timestamp, later by a small fixed transport latency per topic. Streams are serialised
lazily, so a camera renderer may hand in a generator of JPEG frames and the bag never sits in
memory. The bag is written into a hidden sibling folder and renamed into place only once rosbags
has closed it, so a bag folder that exists is complete.

Types come from the ROS 2 Humble typestore, storage is sqlite3, and connections are added in a
fixed topic order whatever the call order: the same streams give the same bag, byte for byte.
"""

from __future__ import annotations

import heapq
import shutil
import tempfile
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
import yaml
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from scipy.spatial.transform import Rotation

from uavterrain.core.atomic import staged_folder
from uavterrain.core.geodesy import EnuFrame, GeodesyError
from uavterrain.sim.errors import SimError
from uavterrain.sim.record.robots import (
    HUSKY_TOPICS,
    TF_STATIC,
    WARTHOG,
    WARTHOG_TOPICS,
    RobotRecording,
    TopicSpec,
    imu_in_sensor_frame,
    ros1_typestore,
    to_ros1,
)
from uavterrain.sim.records import OdometrySeries, Proprioception

NS_PER_S = 1_000_000_000
#: rosbag2 metadata version; rosbags writes 8 or 9 and 8 is the closer to Humble's own
BAG_VERSION = 8
SESSION_REQUIRED_KEYS = ("session", "terrain", "site", "robot")
#: session.yaml keys the recorder fills from the bag itself
SESSION_RECORDER_KEYS = ("enu_origin", "bag", "topics")
#: variance written where a driver does not measure a quantity (robot_localization ignores it)
UNKNOWN_VARIANCE = 1e6
GROUND_IMAGE_TOPIC = "/zed_node/left_raw/image_raw_color/compressed"
GROUND_CAMERA_INFO_TOPIC = "/zed_node/left_raw/camera_info"
GROUND_CAMERA_FRAME = "zed_left_camera_optical_frame"
DISTORTION_COEFFICIENTS = {"plumb_bob": 5, "rational_polynomial": 8, "equidistant": 4}


class RecorderError(SimError, RuntimeError):
    """A stream cannot become messages, or a bag or session folder cannot be written."""


#: the Warthog's proprioceptive topics, in the bag's connection order
#: (docs/simulator.md "Vehicle and proprioception"); other robots: :mod:`.robots`
TOPICS: dict[str, TopicSpec] = WARTHOG_TOPICS
WHEEL_ODOM_CHILD_FRAME = "base_link"
RTK_CHILD_FRAME = "gps_link"
#: camera topics come after the proprioception; a frame leaves the ZED later than an IMU sample
CAMERA_LATENCY_S = 0.010
_TOPIC_ORDER = ([s.name for robot in (WARTHOG_TOPICS, HUSKY_TOPICS) for s in robot.values()]
                + [TF_STATIC.name, GROUND_IMAGE_TOPIC, GROUND_CAMERA_INFO_TOPIC])


@dataclass(frozen=True)
class SensorNoise:
    """1-sigma values the drivers declare in the covariance fields (datasheet-like)."""

    imu_orientation_rad: tuple[float, float, float] = (0.0035, 0.0035, 0.0175)  # roll pitch yaw
    imu_gyro_radps: float = 0.003
    imu_accel_mps2: float = 0.02
    wheel_rotation_rad: tuple[float, float, float] = (0.03, 0.03, 0.1)
    wheel_linear_mps: float = 0.03
    wheel_angular_radps: float = 0.03
    rtk_linear_mps: float = 0.05
    #: vertical 1-sigma / horizontal for RTK (``position_sigma_m`` is the horizontal one, as
    #: uavterrain.sim.vehicle.proprioception documents); GNSS heights are about twice as uncertain
    rtk_vertical_factor: float = 1.8


def stamps_to_ns(t_s: Any, topic: str = "stamps") -> np.ndarray:
    """Float64 seconds -> int64 nanoseconds, the integer nearest to each float's exact value.

    Splitting off the whole seconds first keeps it exact: ``t * 1e9`` itself is a float whose
    spacing near 1.7e18 ns (a Unix time) is 256 ns, so rounding it can miss by up to 128 ns.

    >>> stamps_to_ns([0.5, 1693400000.25]).tolist()
    [500000000, 1693400000250000000]
    """
    t = np.asarray(t_s, dtype=np.float64)
    if t.ndim != 1:
        raise RecorderError(f"{topic}: stamps must be 1-D seconds, got shape {t.shape}")
    if len(t) and not (np.isfinite(t).all() and t.min() >= 0.0 and t.max() < 2.0**31):
        raise RecorderError(f"{topic}: stamps must be finite seconds in [0, 2^31) (int32 sec)")
    if len(t) > 1 and not np.all(np.diff(t) > 0):
        bad = int(np.argmax(np.diff(t) <= 0))
        raise RecorderError(f"{topic}: stamps not increasing at t = {t[bad + 1]:.9f} s")
    whole = np.floor(t)
    return whole.astype(np.int64) * NS_PER_S + np.rint((t - whole) * NS_PER_S).astype(np.int64)


def _check_finite(topic: str, t: np.ndarray, **arrays: np.ndarray) -> None:
    if len(t) == 0:
        return
    for name, values in arrays.items():
        values = np.asarray(values, dtype=np.float64)
        bad = ~np.isfinite(values.reshape(len(t), -1)).all(axis=1)
        if bad.any():
            raise RecorderError(f"{topic}: {name} is not finite at t = {t[bad][0]:.9f} s")


def _check_quaternions(topic: str, t: np.ndarray, q: np.ndarray) -> None:
    if len(t) == 0:
        return
    bad = np.abs(np.linalg.norm(q, axis=1) - 1.0) > 1e-6
    if bad.any():
        raise RecorderError(f"{topic}: orientation is not a unit quaternion "
                            f"at t = {t[bad][0]:.9f} s")


def _diag(values: Sequence[float]) -> np.ndarray:
    return np.diag(np.asarray(values, dtype=np.float64)).ravel()


class _Messages:
    """Builds message objects of one typestore from the record arrays."""

    def __init__(self, typestore: Any, noise: SensorNoise) -> None:
        self.types = typestore.types
        n = noise
        self.imu_cov = (_diag(np.square(n.imu_orientation_rad)), _diag([n.imu_gyro_radps**2] * 3),
                        _diag([n.imu_accel_mps2**2] * 3))
        self.wheel_rot_var = np.square(n.wheel_rotation_rad).tolist()
        self.wheel_twist_cov = _diag([n.wheel_linear_mps**2] * 3 + [n.wheel_angular_radps**2] * 3)
        self.rtk_twist_cov = _diag([n.rtk_linear_mps**2] * 3 + [UNKNOWN_VARIANCE] * 3)
        self.rtk_vertical_factor = n.rtk_vertical_factor

    def header(self, ns: int, frame_id: str) -> Any:
        time = self.types["builtin_interfaces/msg/Time"](sec=ns // NS_PER_S, nanosec=ns % NS_PER_S)
        return self.types["std_msgs/msg/Header"](stamp=time, frame_id=frame_id)

    def vector(self, v: Sequence[float]) -> Any:
        return self.types["geometry_msgs/msg/Vector3"](x=v[0], y=v[1], z=v[2])

    def quaternion(self, q: Sequence[float]) -> Any:
        return self.types["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3])

    def imu(self, ns: np.ndarray, imu: Any, spec: TopicSpec) -> Iterator[Any]:
        imu_msg = self.types["sensor_msgs/msg/Imu"]
        cov_q, cov_w, cov_a = self.imu_cov
        for stamp, q, w, a in zip(ns.tolist(), imu.orientation_xyzw.tolist(),
                                  imu.angular_velocity.tolist(), imu.linear_acceleration.tolist()):
            yield imu_msg(header=self.header(stamp, spec.frame_id),
                          orientation=self.quaternion(q), orientation_covariance=cov_q,
                          angular_velocity=self.vector(w), angular_velocity_covariance=cov_w,
                          linear_acceleration=self.vector(a), linear_acceleration_covariance=cov_a)

    def battery(self, ns: np.ndarray, battery: Any, spec: TopicSpec) -> Iterator[Any]:
        state = self.types["sensor_msgs/msg/BatteryState"]
        nan, empty = float("nan"), np.zeros(0, np.float32)
        for stamp, volts, amps in zip(ns.tolist(), battery.voltage_v.tolist(),
                                      battery.current_a.tolist()):
            status = (state.POWER_SUPPLY_STATUS_DISCHARGING if amps < 0
                      else state.POWER_SUPPLY_STATUS_NOT_CHARGING)
            yield state(header=self.header(stamp, spec.frame_id), voltage=volts,
                        temperature=nan, current=amps, charge=nan, capacity=nan,
                        design_capacity=nan, percentage=nan, power_supply_status=status,
                        power_supply_health=state.POWER_SUPPLY_HEALTH_GOOD,
                        power_supply_technology=state.POWER_SUPPLY_TECHNOLOGY_UNKNOWN,
                        present=True, cell_voltage=empty, cell_temperature=empty,
                        location="base", serial_number="")

    def odometry(self, ns: np.ndarray, odom: OdometrySeries, spec: TopicSpec, child: str,
                 rot_var: Sequence[float], twist_cov: np.ndarray,
                 vertical_factor: float = 1.0) -> Iterator[Any]:
        t = self.types
        for stamp, p, q, v, w, sigma in zip(ns.tolist(), odom.position_m.tolist(),
                                            odom.orientation_xyzw.tolist(),
                                            odom.linear_velocity.tolist(),
                                            odom.angular_velocity.tolist(),
                                            odom.position_sigma_m.tolist()):
            pose = t["geometry_msgs/msg/Pose"](
                position=t["geometry_msgs/msg/Point"](x=p[0], y=p[1], z=p[2]),
                orientation=self.quaternion(q))
            twist = t["geometry_msgs/msg/Twist"](linear=self.vector(v), angular=self.vector(w))
            yield t["nav_msgs/msg/Odometry"](
                header=self.header(stamp, spec.frame_id), child_frame_id=child,
                pose=t["geometry_msgs/msg/PoseWithCovariance"](
                    pose=pose, covariance=_diag([sigma**2, sigma**2, (vertical_factor * sigma)**2,
                                                 *rot_var])),
                twist=t["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=twist_cov))

    def nav_sat_fix(self, ns: np.ndarray, lat: np.ndarray, lon: np.ndarray, alt: np.ndarray,
                    sigma_m: np.ndarray, spec: TopicSpec) -> Iterator[Any]:
        fix = self.types["sensor_msgs/msg/NavSatFix"]
        status = self.types["sensor_msgs/msg/NavSatStatus"]
        # a Reach RS tracks GPS, GLONASS, Galileo and BeiDou; an RTK-fixed solution is GBAS_FIX
        service = (status.SERVICE_GPS | status.SERVICE_GLONASS | status.SERVICE_GALILEO
                   | status.SERVICE_COMPASS)
        for stamp, la, lo, al, sigma in zip(ns.tolist(), lat.tolist(), lon.tolist(), alt.tolist(),
                                            sigma_m.tolist()):
            yield fix(header=self.header(stamp, spec.frame_id),
                      status=status(status=status.STATUS_GBAS_FIX, service=service),
                      latitude=la, longitude=lo, altitude=al,
                      position_covariance=_diag(  # ENU, m^2
                          [sigma**2, sigma**2, (self.rtk_vertical_factor * sigma)**2]),
                      position_covariance_type=fix.COVARIANCE_TYPE_DIAGONAL_KNOWN)

    def static_transform(self, ns: np.ndarray, parent: str, child: str,
                         xyz_m: Sequence[float], q_xyzw: Sequence[float]) -> Iterator[Any]:
        t = self.types
        for stamp in ns.tolist():
            transform = t["geometry_msgs/msg/Transform"](
                translation=self.vector(xyz_m), rotation=self.quaternion(q_xyzw))
            yield t["tf2_msgs/msg/TFMessage"](transforms=[t["geometry_msgs/msg/TransformStamped"](
                header=self.header(stamp, parent), child_frame_id=child, transform=transform)])

    def compressed_images(self, ns: np.ndarray, spec: TopicSpec,
                          frames: Iterable[bytes]) -> Iterator[Any]:
        image = self.types["sensor_msgs/msg/CompressedImage"]
        for i, (stamp, jpeg) in enumerate(zip(ns.tolist(), frames)):
            data = np.frombuffer(bytes(jpeg), dtype=np.uint8)
            if data[:2].tobytes() != b"\xff\xd8":
                raise RecorderError(f"{spec.name}: frame {i} (t = {stamp / NS_PER_S:.9f} s) "
                                    "is not JPEG data (no SOI marker)")
            yield image(header=self.header(stamp, spec.frame_id), format="jpeg", data=data)
        # zip stops at the shorter input: a count mismatch is caught by the recorder

    def camera_infos(self, ns: np.ndarray, spec: TopicSpec,
                     fields: dict[str, Any]) -> Iterator[Any]:
        info = self.types["sensor_msgs/msg/CameraInfo"]
        for stamp in ns.tolist():
            yield info(header=self.header(stamp, spec.frame_id), **fields)


def _camera_info_fields(types: Any, topic: str, width: int, height: int, K: Any, D: Any,
                        distortion_model: str) -> dict[str, Any]:
    k = np.asarray(K, dtype=np.float64)
    d = np.asarray(D, dtype=np.float64).ravel()
    if k.shape != (3, 3) or not np.isfinite(k).all() or k[2, 2] != 1.0:
        raise RecorderError(f"{topic}: K must be a finite (3, 3) matrix with K[2, 2] = 1, got {k}")
    if distortion_model not in DISTORTION_COEFFICIENTS:
        raise RecorderError(f"{topic}: unknown distortion model {distortion_model!r}; "
                            f"known: {sorted(DISTORTION_COEFFICIENTS)}")
    if len(d) != DISTORTION_COEFFICIENTS[distortion_model] or not np.isfinite(d).all():
        raise RecorderError(f"{topic}: {distortion_model} needs "
                            f"{DISTORTION_COEFFICIENTS[distortion_model]} finite coefficients, "
                            f"got {d}")
    if not (int(width) > 0 and int(height) > 0):
        raise RecorderError(f"{topic}: image size must be positive, got {width} x {height}")
    roi = types["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0,
                                                    do_rectify=False)
    return {"height": int(height), "width": int(width), "distortion_model": distortion_model,
            "d": d, "k": k.ravel(), "r": np.eye(3).ravel(),
            "p": np.hstack([k, np.zeros((3, 1))]).ravel(), "binning_x": 0, "binning_y": 0,
            "roi": roi}


@dataclass
class _Stream:
    spec: TopicSpec
    stamps_ns: np.ndarray               # (N,) int64 header stamps
    rate_hz: float | None
    messages: Callable[[], Iterator[Any]]  # yields the N messages in stamp order


def _topic_rank(name: str) -> tuple[int, str]:
    return (_TOPIC_ORDER.index(name), "") if name in _TOPIC_ORDER else (len(_TOPIC_ORDER), name)


class BagRecorder:
    """Collects topics, then writes one rosbag2 folder at ``path`` when it closes.

    Use as a context manager; when the ``with`` body raises, nothing is written.
    """

    def __init__(self, path: Path | str, *, noise: SensorNoise = SensorNoise(),
                 robot: RobotRecording = WARTHOG, imu_position_m: Sequence[float] = (0, 0, 0)
                 ) -> None:
        self.path = Path(path)
        self.robot = robot
        self.imu_position_m = tuple(float(v) for v in imu_position_m)
        self.typestore = get_typestore(Stores.ROS2_HUMBLE)
        self._messages = _Messages(self.typestore, noise)
        self._streams: dict[str, _Stream] = {}
        self._closed = False
        #: after close, one dict per topic: name, type, frame_id, rate_hz, messages
        self.topics: list[dict[str, Any]] = []
        self.start_ns: int | None = None  # first and last header stamps, after close
        self.end_ns: int | None = None
        self._check_free()

    def _check_free(self) -> None:
        if self.path.exists():
            raise RecorderError(f"{self.path} exists already; a bag is never overwritten")

    def __enter__(self) -> BagRecorder:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> bool:
        if exc_type is None:
            self.close()
        else:
            self._streams.clear()
            self._closed = True
        return False

    def _add(self, *streams: tuple[TopicSpec, Any, Callable[[np.ndarray], Iterator[Any]],
                                   float | None]) -> None:
        """Register ``(spec, stamps_s, messages(ns), rate_hz)`` streams: all of them or none."""
        checked = []
        for spec, stamps_s, messages, rate_hz in streams:
            if self._closed:
                raise RecorderError(f"{self.path}: recorder is closed, cannot add {spec.name}")
            if spec.name in self._streams:
                raise RecorderError(f"{self.path}: topic {spec.name} added twice; pass all its "
                                    "messages in one call")
            ns = stamps_to_ns(stamps_s, spec.name)
            rate_hz = rate_hz if rate_hz is not None else spec.rate_hz
            if rate_hz is None and len(ns) > 1:
                rate_hz = round(NS_PER_S / float(np.median(np.diff(ns))), 3)
            checked.append(_Stream(spec, ns, rate_hz, lambda m=messages, ns=ns: m(ns)))
        self._streams.update((s.spec.name, s) for s in checked)

    def write_proprioception(self, proprio: Proprioception, origin: Any) -> None:
        """Add the robot's IMU, battery, wheel-odometry and GNSS topics of one session.

        ``origin`` is the WGS84 origin of the site's local ENU frame (frame ``enu`` of the RTK
        odometry); the NavSatFix topic carries the same fixes as latitude, longitude and height
        above the ellipsoid. Topics the robot preset lacks are not written; its IMU reports in
        its own mounted axes.
        """
        topics = self.robot.topics
        imu = imu_in_sensor_frame(proprio.imu, self.robot.R_base_imu)
        bat, wheel, rtk = proprio.battery, proprio.wheel_odometry, proprio.rtk
        _check_finite(topics["imu"].name, imu.t, orientation=imu.orientation_xyzw,
                      angular_velocity=imu.angular_velocity,
                      linear_acceleration=imu.linear_acceleration)
        _check_quaternions(topics["imu"].name, imu.t, imu.orientation_xyzw)
        if "battery" in topics:
            _check_finite(topics["battery"].name, bat.t, voltage_v=bat.voltage_v,
                          current_a=bat.current_a)
        for key, odom in (("wheel_odom", wheel), ("rtk_odom", rtk)):
            name = topics[key].name if key in topics else key
            _check_finite(name, odom.t, position_m=odom.position_m,
                          orientation=odom.orientation_xyzw, linear_velocity=odom.linear_velocity,
                          angular_velocity=odom.angular_velocity,
                          position_sigma_m=odom.position_sigma_m)
            _check_quaternions(name, odom.t, odom.orientation_xyzw)
            if np.any(odom.position_sigma_m <= 0):
                raise RecorderError(f"{name}: position_sigma_m must be > 0")
        try:
            lat, lon, alt = EnuFrame(origin).to_geodetic(np.asarray(rtk.position_m).reshape(-1, 3))
        except GeodesyError as err:
            raise RecorderError(f"{topics['fix'].name}: cannot convert the RTK fixes: "
                                f"{err}") from err
        m = self._messages
        streams = [(topics["imu"], imu.t, lambda ns: m.imu(ns, imu, topics["imu"]), None)]
        if "battery" in topics:
            streams.append((topics["battery"], bat.t,
                            lambda ns: m.battery(ns, bat, topics["battery"]), None))
        streams.append((topics["wheel_odom"], wheel.t, lambda ns: m.odometry(
            ns, wheel, topics["wheel_odom"], WHEEL_ODOM_CHILD_FRAME, m.wheel_rot_var,
            m.wheel_twist_cov), None))
        if "rtk_odom" in topics:
            streams.append((topics["rtk_odom"], rtk.t, lambda ns: m.odometry(
                ns, rtk, topics["rtk_odom"], RTK_CHILD_FRAME, [UNKNOWN_VARIANCE] * 3,
                m.rtk_twist_cov, m.rtk_vertical_factor), None))
        streams.append((topics["fix"], rtk.t, lambda ns: m.nav_sat_fix(
            ns, lat, lon, alt, rtk.position_sigma_m, topics["fix"]), None))
        if self.robot.tf_static:
            q = Rotation.from_matrix(self.robot.R_base_imu).as_quat()
            streams.append((TF_STATIC, imu.t[:1], lambda ns: m.static_transform(
                ns, WHEEL_ODOM_CHILD_FRAME, topics["imu"].frame_id, self.imu_position_m, q),
                None))
        self._add(*streams)

    def write_compressed_images(self, topic: str, frame_id: str, stamps_s: Any,
                                jpeg_bytes_iterable: Iterable[bytes], *,
                                rate_hz: float | None = None) -> None:
        """Add ``sensor_msgs/CompressedImage`` messages (format ``jpeg``), one per stamp.

        The iterable is consumed once, lazily, when the recorder closes; it must yield exactly
        one JPEG per stamp. ``rate_hz`` (nominal, for session.yaml) defaults to the stamps'.
        """
        spec = TopicSpec(topic, "sensor_msgs/msg/CompressedImage", frame_id, CAMERA_LATENCY_S)
        self._add((spec, stamps_s,
                   lambda ns: self._messages.compressed_images(ns, spec, jpeg_bytes_iterable),
                   rate_hz))

    def write_camera_info(self, topic: str, frame_id: str, stamps_s: Any, width: int, height: int,
                          K: Any, D: Any, distortion_model: str = "plumb_bob", *,
                          rate_hz: float | None = None) -> None:
        """Add ``sensor_msgs/CameraInfo`` messages: ``K`` (3, 3) px, ``D`` the coefficients.

        ``R`` is the identity and ``P = [K | 0]``: a monocular ideal pinhole, raw = rectified.
        """
        spec = TopicSpec(topic, "sensor_msgs/msg/CameraInfo", frame_id, CAMERA_LATENCY_S)
        fields = _camera_info_fields(self.typestore.types, topic, width, height, K, D,
                                     distortion_model)
        self._add((spec, stamps_s, lambda ns: self._messages.camera_infos(ns, spec, fields),
                   rate_hz))

    def _serialised(self, rank: int, stream: _Stream, ros1: Any = None
                    ) -> Iterator[tuple[int, int, int, memoryview]]:
        """``(receive_ns, rank, count, bytes)``: CDR, or ROS 1 with ``ros1`` (its typestore)."""
        name, msgtype, stamps = stream.spec.name, stream.spec.msgtype, stream.stamps_ns
        latency_ns = int(round(stream.spec.latency_s * NS_PER_S))
        count = 0
        for count, message in enumerate(stream.messages(), start=1):
            data = (self.typestore.serialize_cdr(message, msgtype, little_endian=True)
                    if ros1 is None else ros1.serialize_ros1(to_ros1(message, ros1), msgtype))
            # rank before count: equal receive times keep the fixed topic order
            yield int(stamps[count - 1]) + latency_ns, rank, count, data
        if count != len(stamps):
            raise RecorderError(f"{name}: {count} messages for {len(stamps)} stamps")

    def _write_ros1(self, folder: Path, streams: list[_Stream]) -> None:
        """One ROS 1 ``.bag`` in ``folder``, messages converted to Noetic's types."""
        store = ros1_typestore()
        folder.mkdir()
        with Ros1Writer(folder / f"{self.robot.robot}.bag") as writer:
            connections = [writer.add_connection(s.spec.name, s.spec.msgtype, typestore=store,
                                                 latching=1 if s.spec is TF_STATIC else None)
                           for s in streams]
            merged = heapq.merge(*(self._serialised(r, s, store) for r, s in enumerate(streams)))
            for receive_ns, rank, _, data in merged:
                writer.write(connections[rank], receive_ns, data)

    def close(self) -> None:
        """Serialise every stream into a hidden sibling folder, then rename it to ``path``."""
        if self._closed:
            return
        self._closed = True
        self._check_free()
        self.path.parent.mkdir(parents=True, exist_ok=True)
        streams = sorted(self._streams.values(), key=lambda s: _topic_rank(s.spec.name))
        scratch = Path(tempfile.mkdtemp(prefix=f".{self.path.name}.", suffix=".partial",
                                        dir=self.path.parent))
        partial = scratch / self.path.name  # same name: metadata.yaml refers to <name>.db3
        try:
            if self.robot.bag_format == "rosbag1":
                self._write_ros1(partial, streams)
            else:
                with Writer(partial, version=BAG_VERSION,
                            storage_plugin=StoragePlugin.SQLITE3) as writer:
                    connections = [writer.add_connection(s.spec.name, s.spec.msgtype,
                                                         typestore=self.typestore)
                                   for s in streams]
                    merged = heapq.merge(*(self._serialised(r, s)
                                           for r, s in enumerate(streams)))
                    for receive_ns, rank, _, data in merged:
                        writer.write(connections[rank], receive_ns, data)
            self._check_free()
            partial.rename(self.path)
        except RecorderError:
            raise
        except Exception as err:
            raise RecorderError(f"writing bag {self.path} failed: {err}") from err
        finally:
            shutil.rmtree(scratch, ignore_errors=True)
            self._streams.clear()
        self.topics = [{"name": s.spec.name, "type": s.spec.msgtype, "frame_id": s.spec.frame_id,
                        "rate_hz": s.rate_hz, "messages": len(s.stamps_ns)} for s in streams]
        firsts = [int(s.stamps_ns[0]) for s in streams if len(s.stamps_ns)]
        lasts = [int(s.stamps_ns[-1]) for s in streams if len(s.stamps_ns)]
        self.start_ns, self.end_ns = (min(firsts), max(lasts)) if firsts else (None, None)


def _session_yaml(meta: dict[str, Any], recorder: BagRecorder, origin: Any) -> str:
    o = EnuFrame(origin).origin
    doc: dict[str, Any] = {key: meta[key] for key in SESSION_REQUIRED_KEYS}
    date = meta.get("date")
    if date is None and recorder.start_ns is not None:
        date = datetime.fromtimestamp(recorder.start_ns / NS_PER_S, tz=UTC).date()
    doc["date"] = None if date is None else str(date)
    doc["notes"] = meta.get("notes", "")
    doc.update({k: v for k, v in meta.items() if k not in doc})
    topics = recorder.robot.topics
    doc["enu_origin"] = {"latitude_deg": o.latitude_deg, "longitude_deg": o.longitude_deg,
                         "altitude_m": o.altitude_m, "datum": "WGS84, height above the ellipsoid",
                         "frame_id": topics["rtk_odom"].frame_id if "rtk_odom" in topics
                         else "enu"}
    ros1 = recorder.robot.bag_format == "rosbag1"
    doc["bag"] = {"path": "bag", "format": recorder.robot.bag_format,
                  "storage": "rosbag1" if ros1 else "sqlite3",
                  "start_s": None if recorder.start_ns is None else recorder.start_ns / NS_PER_S,
                  "end_s": None if recorder.end_ns is None else recorder.end_ns / NS_PER_S}
    doc["topics"] = recorder.topics
    try:
        return yaml.safe_dump(doc, sort_keys=False, allow_unicode=True)
    except yaml.YAMLError as err:
        raise RecorderError(f"session metadata is not plain YAML data: {err}") from err


def write_session(folder: Path | str, session_meta: dict[str, Any], proprio: Proprioception,
                  origin: Any, *, writers: Sequence[Callable[[BagRecorder], None]] = (),
                  overwrite: bool = False, robot: RobotRecording = WARTHOG,
                  imu_position_m: Sequence[float] = (0.0, 0.0, 0.0)) -> Path:
    """Write ``folder/session.yaml`` and ``folder/bag/`` for one session, all or nothing.

    ``writers`` are called with the open recorder after the proprioception, to add more topics
    (camera images and info) to the same bag. Everything is written into a hidden sibling that
    is renamed to ``folder`` at the end; an existing ``folder`` is an error unless ``overwrite``,
    and then it is replaced only once the new one is complete.
    """
    folder = Path(folder)
    missing = [k for k in SESSION_REQUIRED_KEYS if k not in session_meta]
    if missing:
        raise RecorderError(f"session metadata for {folder} lacks {missing}")
    taken = [k for k in SESSION_RECORDER_KEYS if k in session_meta]
    if taken:
        raise RecorderError(f"session metadata for {folder} sets {taken}; the recorder writes them")
    if folder.exists() and not overwrite:
        raise RecorderError(f"{folder} exists already (overwrite=True replaces it)")
    try:
        with staged_folder(folder) as scratch:
            with BagRecorder(scratch / "bag", robot=robot,
                             imu_position_m=imu_position_m) as recorder:
                recorder.write_proprioception(proprio, origin)
                for write in writers:
                    write(recorder)
            (scratch / "session.yaml").write_text(_session_yaml(session_meta, recorder, origin),
                                                  encoding="utf-8")
    except RecorderError:
        raise
    except Exception as err:
        raise RecorderError(f"writing session {folder} failed: {err}") from err
    return folder
