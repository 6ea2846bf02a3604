"""The ingest stage reads ROS 1 and ROS 2 bags through the topic map into tables that reproduce
the recorded input, and refuses or counts bad input with the session, topic and stamp named.

ROS 2 sessions come from the simulator's recorder (the Warthog's topics); ROS 1 sessions from
rosbags' ROS 1 writer with another lab's topic names, a custom battery message, NavSatFix only
and raw ``sensor_msgs/Image`` frames.
"""

from __future__ import annotations

import heapq
import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pytest
import yaml
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from uavterrain.core.geodesy import EnuFrame, GeodeticPoint
from uavterrain.ingest.bags import (
    CameraFrames,
    IngestConfig,
    IngestError,
    discover_sessions,
    ingest_session,
    ingest_sessions,
    iter_camera_frames,
    read_camera_frame,
    read_table,
    session_source,
)
from uavterrain.ingest.report import read_session_report
from uavterrain.sim.record.bag import (
    GROUND_CAMERA_FRAME,
    GROUND_CAMERA_INFO_TOPIC,
    GROUND_IMAGE_TOPIC,
    TOPICS,
    stamps_to_ns,
    write_session,
)
from uavterrain.sim.records import (
    BatterySeries,
    ImuSeries,
    OdometrySeries,
    Proprioception,
    TrueMotion,
)

REPO = Path(__file__).resolve().parents[2]
ORIGIN = GeodeticPoint(47.3216, -71.1473, 670.0)
T0_S = 1693400000.0 + 1 / 3
META = {"session": "quarry", "terrain": "quarry", "site": "montmorency_quarry", "robot": "warthog"}
NS = 1_000_000_000
FRAME_HW = (30, 48)
K = np.array([[60.0, 0.0, 23.5], [0.0, 60.0, 14.5], [0.0, 0.0, 1.0]])

WARTHOG_TOPICS = {
    "imu": {"topic": TOPICS["imu"].name, "msgtype": TOPICS["imu"].msgtype},
    "battery": {"topic": TOPICS["battery"].name, "msgtype": TOPICS["battery"].msgtype},
    "wheel_odom": {"topic": TOPICS["wheel_odom"].name, "msgtype": TOPICS["wheel_odom"].msgtype},
    "rtk": {"topic": TOPICS["rtk_odom"].name, "msgtype": TOPICS["rtk_odom"].msgtype},
    "ground_camera": {"topic": GROUND_IMAGE_TOPIC, "msgtype": "sensor_msgs/msg/CompressedImage"},
    "camera_info": {"topic": GROUND_CAMERA_INFO_TOPIC, "msgtype": "sensor_msgs/msg/CameraInfo"},
}
# another lab: ROS 1 names, a custom power message (discharge positive, nested fields)
LAB_TOPICS = {
    "imu": {"topic": "/imu/data", "msgtype": "sensor_msgs/Imu", "orientation": None},
    "battery": {"topic": "/power", "msgtype": "lab_msgs/msg/PowerStatus",
                "voltage": "bus.volts", "current": "bus.amps_out", "current_sign": 1},
    "wheel_odom": {"topic": "/odom", "msgtype": "nav_msgs/Odometry"},
    "rtk": {"topic": "/gps/fix", "msgtype": "sensor_msgs/NavSatFix"},
    "ground_camera": {"topic": "/camera/image_raw", "msgtype": "sensor_msgs/Image"},
    "camera_info": {"topic": "/camera/camera_info", "msgtype": "sensor_msgs/CameraInfo"},
}
POWER_MSGS = {
    "lab_msgs/msg/PowerBus": "float64 volts\nfloat64 amps_out\n",
    "lab_msgs/msg/PowerStatus": "std_msgs/Header header\nlab_msgs/PowerBus bus\nuint8 state\n",
}


IMU_LEVEL = {"mount_rpy_deg": [0.0, 0.0, 0.0], "base_frame": "base_link",
             "max_gravity_tilt_deg": 20.0}


def params(topics: dict, **overrides) -> dict:
    return {"min_speed_mps": 0.2, "gap_factor": 3.0, "backwards_tolerance_s": 0.05,
            "imu": dict(IMU_LEVEL), "topics": {k: dict(v) for k, v in topics.items()},
            **overrides}


# -- synthetic recordings -----------------------------------------------------------------------
def make_proprioception(duration_s: float = 4.0, speed_mps: float = 1.5,
                        seed: int = 0) -> Proprioception:
    """A straight drive east at ``speed_mps`` from ENU (3, -2, 0.5), each sensor at its rate."""
    rng = np.random.default_rng(seed)

    def stamps(rate_hz: float) -> np.ndarray:
        return T0_S + np.arange(int(round(duration_s * rate_hz))) / rate_hz

    def odometry(t: np.ndarray, start: tuple[float, float, float], sigma: float) -> OdometrySeries:
        n = len(t)
        yaw = rng.normal(0, 0.05, n)
        q = np.column_stack([np.zeros(n), np.zeros(n), np.sin(yaw / 2), np.cos(yaw / 2)])
        position = np.array(start) + np.outer(t - T0_S, [speed_mps, 0, 0])
        return OdometrySeries(t=t, position_m=position + rng.normal(0, sigma, (n, 3)),
                              orientation_xyzw=q,
                              linear_velocity=np.column_stack([speed_mps + rng.normal(0, 0.01, n),
                                                               np.zeros(n), np.zeros(n)]),
                              angular_velocity=rng.normal(0, 0.02, (n, 3)),
                              position_sigma_m=np.full(n, sigma))

    t_imu, t_bat = stamps(100.0), stamps(10.0)
    n = len(t_imu)
    imu = ImuSeries(t=t_imu, linear_acceleration=[0, 0, 9.81] + rng.normal(0, 0.2, (n, 3)),
                    angular_velocity=rng.normal(0, 0.003, (n, 3)),
                    orientation_xyzw=np.tile([0, 0, 0, 1.0], (n, 1)))
    battery = BatterySeries(t=t_bat, voltage_v=50.6 + rng.normal(0, 0.3, len(t_bat)),
                            current_a=-11.0 + rng.normal(0, 0.5, len(t_bat)))
    zeros = np.zeros(n)
    truth = TrueMotion(t=t_imu, x_m=zeros, y_m=zeros, z_m=zeros, roll_rad=zeros, pitch_rad=zeros,
                       yaw_rad=zeros, speed_mps=zeros + speed_mps, yaw_rate_radps=zeros,
                       segment=np.full(n, "straight", dtype=object), power_w=zeros + 560.0)
    return Proprioception(imu=imu, battery=battery, wheel_odometry=odometry(stamps(20.0), (0, 0, 0),
                                                                            0.01),
                          rtk=odometry(stamps(5.0), (3.0, -2.0, 0.5), 0.015), truth=truth)


def frame_image(i: int) -> np.ndarray:
    """A frame whose colour tells its index and channel order (R != G != B)."""
    image = np.zeros((*FRAME_HW, 3), np.uint8)
    image[..., 0], image[..., 1], image[..., 2] = (10 * i) % 250, 100, 200
    image[:, :8] = 255  # an edge, so a swapped or shifted frame shows
    return image


def camera_stamps(duration_s: float) -> np.ndarray:
    return T0_S + 0.05 + np.arange(int(round(duration_s * 2))) * 0.5


def write_ros2_session(folder: Path, proprio: Proprioception, *, corrupt: tuple[int, ...] = (),
                       meta: dict | None = None) -> Path:
    stamps = camera_stamps(proprio.imu.t[-1] - T0_S)

    def jpegs():
        for i in range(len(stamps)):
            jpeg = cv2.imencode(".jpg", cv2.cvtColor(frame_image(i), cv2.COLOR_RGB2BGR),
                                [cv2.IMWRITE_JPEG_QUALITY, 95])[1].tobytes()
            yield jpeg[: len(jpeg) // 2] if i in corrupt else jpeg  # still starts with SOI

    def cameras(rec) -> None:
        rec.write_compressed_images(GROUND_IMAGE_TOPIC, GROUND_CAMERA_FRAME, stamps, jpegs())
        rec.write_camera_info(GROUND_CAMERA_INFO_TOPIC, GROUND_CAMERA_FRAME, stamps,
                              FRAME_HW[1], FRAME_HW[0], K, np.zeros(5))

    return write_session(folder, meta or META, proprio, ORIGIN, writers=[cameras])


def write_ros1_session(folder: Path, proprio: Proprioception, *,
                       imu_stamp_shift_s: dict | None = None, imu_duplicate: int | None = None,
                       enu_origin: bool = True) -> Path:
    """Another lab's session: a ROS 1 bag (Noetic types + a custom message) and session.yaml."""
    store = get_typestore(Stores.ROS1_NOETIC)
    for name, text in POWER_MSGS.items():
        store.register(get_types_from_msg(text, name))
    T = store.types

    def header(ns: int, frame: str = "") -> object:
        return T["std_msgs/msg/Header"](seq=0, stamp=T["builtin_interfaces/msg/Time"](
            sec=ns // NS, nanosec=ns % NS), frame_id=frame)

    def vec(v) -> object:
        return T["geometry_msgs/msg/Vector3"](x=v[0], y=v[1], z=v[2])

    def quat(q) -> object:
        return T["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3])

    streams: dict[str, tuple[str, list]] = {}  # topic -> (type, [(receive ns, stamp ns, msg)])

    def add(topic: str, msgtype: str, stamps_s, make, latency_s: float = 0.002) -> None:
        items = []
        for i, ns in enumerate(stamps_to_ns(stamps_s).tolist()):
            items.append((ns + int(latency_s * NS), make(i, ns)))
        streams[topic] = (msgtype, items)

    imu, bat, wheel, rtk = proprio.imu, proprio.battery, proprio.wheel_odometry, proprio.rtk
    shift = imu_stamp_shift_s or {}
    add("/imu/data", "sensor_msgs/msg/Imu", imu.t, lambda i, ns: T["sensor_msgs/msg/Imu"](
        header=header(ns + int(round(shift.get(i, 0.0) * NS)), "imu"),
        orientation=quat([0, 0, 0, 1.0]), orientation_covariance=np.r_[-1.0, np.zeros(8)],
        angular_velocity=vec(imu.angular_velocity[i]), angular_velocity_covariance=np.zeros(9),
        linear_acceleration=vec(imu.linear_acceleration[i]),
        linear_acceleration_covariance=np.zeros(9)), latency_s=0.001)
    if imu_duplicate is not None:
        msgtype, items = streams["/imu/data"]
        receive, msg = items[imu_duplicate]
        items.insert(imu_duplicate + 1, (receive + 1000, msg))
    add("/power", "lab_msgs/msg/PowerStatus", bat.t, lambda i, ns: T["lab_msgs/msg/PowerStatus"](
        header=header(ns), bus=T["lab_msgs/msg/PowerBus"](volts=bat.voltage_v[i],
                                                          amps_out=-bat.current_a[i]), state=1))

    def odometry(i: int, ns: int) -> object:
        pose = T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](
            x=wheel.position_m[i, 0], y=wheel.position_m[i, 1], z=wheel.position_m[i, 2]),
            orientation=quat(wheel.orientation_xyzw[i]))
        twist = T["geometry_msgs/msg/Twist"](linear=vec(wheel.linear_velocity[i]),
                                             angular=vec(wheel.angular_velocity[i]))
        return T["nav_msgs/msg/Odometry"](
            header=header(ns, "odom"), child_frame_id="base_link",
            pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=np.zeros(36)))
    add("/odom", "nav_msgs/msg/Odometry", wheel.t, odometry)
    lat, lon, alt = EnuFrame(ORIGIN).to_geodetic(rtk.position_m)
    status = T["sensor_msgs/msg/NavSatStatus"](status=2, service=1)
    add("/gps/fix", "sensor_msgs/msg/NavSatFix", rtk.t, lambda i, ns: T[
        "sensor_msgs/msg/NavSatFix"](
        header=header(ns, "gps"), status=status, latitude=lat[i], longitude=lon[i], altitude=alt[i],
        position_covariance=np.diag([4e-4, 4e-4, 1e-3]).ravel(), position_covariance_type=2))
    cam = camera_stamps(imu.t[-1] - T0_S)
    add("/camera/image_raw", "sensor_msgs/msg/Image", cam, lambda i, ns: T["sensor_msgs/msg/Image"](
        header=header(ns, "camera"), height=FRAME_HW[0], width=FRAME_HW[1], encoding="rgb8",
        is_bigendian=0, step=FRAME_HW[1] * 3, data=frame_image(i).ravel()), latency_s=0.02)
    add("/camera/camera_info", "sensor_msgs/msg/CameraInfo", cam,
        lambda i, ns: T["sensor_msgs/msg/CameraInfo"](
            header=header(ns, "camera"), height=FRAME_HW[0], width=FRAME_HW[1],
            distortion_model="plumb_bob", D=np.zeros(5), K=K.ravel(), R=np.eye(3).ravel(),
            P=np.hstack([K, np.zeros((3, 1))]).ravel(), binning_x=0, binning_y=0,
            roi=T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0,
                                                       do_rectify=False)), latency_s=0.02)
    (folder / "bag").mkdir(parents=True)
    with Ros1Writer(folder / "bag" / "lab_2023-08-30.bag") as writer:
        connections = {topic: writer.add_connection(topic, msgtype, typestore=store)
                       for topic, (msgtype, _) in streams.items()}
        merged = heapq.merge(*([(r, topic, k, m) for k, (r, m) in enumerate(items)]
                               for topic, (_, items) in streams.items()))
        for receive, topic, _, message in merged:
            writer.write(connections[topic], receive,
                         store.serialize_ros1(message, streams[topic][0]))
    meta = {**META, "session": "lab_quarry", "robot": "husky"}
    if enu_origin:
        meta["enu_origin"] = ORIGIN._asdict()
    (folder / "session.yaml").write_text(yaml.safe_dump(meta))
    return folder


# -- fixtures -----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def proprio() -> Proprioception:
    return make_proprioception()


@pytest.fixture(scope="module")
def ros2_session(tmp_path_factory: pytest.TempPathFactory, proprio: Proprioception) -> Path:
    return write_ros2_session(tmp_path_factory.mktemp("raw2") / "quarry", proprio, corrupt=(3,))


@pytest.fixture(scope="module")
def ros1_session(tmp_path_factory: pytest.TempPathFactory, proprio: Proprioception) -> Path:
    return write_ros1_session(tmp_path_factory.mktemp("raw1") / "lab_quarry", proprio)


@pytest.fixture(scope="module")
def ros2_ingested(tmp_path_factory: pytest.TempPathFactory, ros2_session: Path) -> Path:
    interim = tmp_path_factory.mktemp("interim2")
    ingest_session(session_source(ros2_session), interim,
                   IngestConfig.from_params(params(WARTHOG_TOPICS)))
    return interim / "quarry"


@pytest.fixture(scope="module")
def ros1_ingested(tmp_path_factory: pytest.TempPathFactory, ros1_session: Path) -> Path:
    interim = tmp_path_factory.mktemp("interim1")
    ingest_session(session_source(ros1_session), interim,
                   IngestConfig.from_params(params(LAB_TOPICS)))
    return interim / "lab_quarry"


def table(folder: Path, name: str) -> pd.DataFrame:
    return pd.read_parquet(folder / f"{name}.parquet")


def assert_rows(got, want, rtol: float = 0.0) -> None:
    """Every row, first and last included, equal (to ``rtol``: float32 message fields)."""
    got, want = np.asarray(got, float), np.asarray(want, float)
    assert got.shape == want.shape
    np.testing.assert_allclose(got[[0, -1]], want[[0, -1]], rtol=rtol, atol=0)
    np.testing.assert_allclose(got, want, rtol=rtol, atol=0)


# -- round trips ----------------------------------------------------------------------------------
def test_ros2_tables_reproduce_the_recorded_input(ros2_ingested: Path,
                                                  proprio: Proprioception) -> None:
    imu = table(ros2_ingested, "imu")
    assert list(imu.columns) == ["t", "t_receive", "ax", "ay", "az", "wx", "wy", "wz",
                                 "qx", "qy", "qz", "qw"]
    assert np.array_equal(imu["t"], proprio.imu.t)  # header stamps back to the same float64
    np.testing.assert_allclose(imu["t_receive"] - imu["t"], TOPICS["imu"].latency_s, atol=1e-6)
    assert_rows(imu[["ax", "ay", "az"]], proprio.imu.linear_acceleration)
    assert_rows(imu[["wx", "wy", "wz"]], proprio.imu.angular_velocity)
    assert_rows(imu[["qx", "qy", "qz", "qw"]], proprio.imu.orientation_xyzw)

    battery = table(ros2_ingested, "battery")
    assert np.array_equal(battery["t"], proprio.battery.t)
    assert (battery["current_a"] > 0).all()  # the bag says -11 A: discharging
    assert_rows(battery["current_a"], -proprio.battery.current_a, rtol=1e-6)  # float32
    assert_rows(battery["voltage_v"], proprio.battery.voltage_v, rtol=1e-6)
    np.testing.assert_allclose(battery["power_w"], battery["voltage_v"] * battery["current_a"])

    wheel, w = table(ros2_ingested, "wheel_odom"), proprio.wheel_odometry
    assert list(wheel.columns) == ["t", "t_receive", "v", "omega", "x", "y", "yaw"]
    assert np.array_equal(wheel["t"], w.t)
    assert_rows(wheel["v"], w.linear_velocity[:, 0])
    assert_rows(wheel["omega"], w.angular_velocity[:, 2])
    assert_rows(wheel[["x", "y"]], w.position_m[:, :2])
    yaw = 2 * np.arctan2(w.orientation_xyzw[:, 2], w.orientation_xyzw[:, 3])
    np.testing.assert_allclose(wheel["yaw"], yaw, atol=1e-12)

    rtk = table(ros2_ingested, "rtk")
    assert np.array_equal(rtk["t"], proprio.rtk.t)
    assert_rows(rtk[["x", "y", "z"]], proprio.rtk.position_m)
    np.testing.assert_allclose(rtk["sigma_x"], proprio.rtk.position_sigma_m)
    assert (rtk["sigma_z"] > rtk["sigma_x"]).all()  # GNSS heights are less certain

    info = table(ros2_ingested, "camera_info")
    assert (info["width"].iloc[0], info["height"].iloc[0]) == (FRAME_HW[1], FRAME_HW[0])
    np.testing.assert_array_equal(np.stack(info["k"].to_numpy())[0].reshape(3, 3), K)
    assert (info["fx"].iloc[-1], info["cy"].iloc[-1]) == (K[0, 0], K[1, 2])


def test_ros2_frame_index_is_keyed_by_stamp_and_reads_back(ros2_ingested: Path, ros2_session: Path,
                                                           proprio: Proprioception) -> None:
    frames = table(ros2_ingested, "camera_frames")
    stamps = camera_stamps(proprio.imu.t[-1] - T0_S)
    assert list(frames.columns) == ["session", "topic", "stamp_ns", "receive_ns", "t", "t_receive",
                                    "width", "height", "format", "ok"]
    assert frames["stamp_ns"].tolist() == stamps_to_ns(stamps).tolist()
    assert set(frames["session"]) == {"quarry"} and set(frames["topic"]) == {GROUND_IMAGE_TOPIC}
    assert frames["stamp_ns"].is_unique
    assert frames["ok"].tolist() == [i != 3 for i in range(len(stamps))]
    assert (frames.loc[frames.ok, "width"] == FRAME_HW[1]).all()
    assert set(frames["format"]) == {"jpeg"}
    row = frames.iloc[5]
    image = read_camera_frame(ros2_session, GROUND_IMAGE_TOPIC, int(row.stamp_ns),
                              receive_ns=int(row.receive_ns))
    assert image.shape == (*FRAME_HW, 3) and image.dtype == np.uint8
    assert np.abs(image.astype(int) - frame_image(5)).mean() < 3  # RGB, not BGR; JPEG-close
    scanned = read_camera_frame(ros2_session, GROUND_IMAGE_TOPIC, int(row.stamp_ns))
    assert np.array_equal(scanned, image)
    got = dict(iter_camera_frames(ros2_session, GROUND_IMAGE_TOPIC))
    assert sorted(got) == frames.loc[frames.ok, "stamp_ns"].tolist()  # corrupt frame skipped
    with pytest.raises(IngestError, match=r"session quarry, topic /zed.*t = .*does not decode"):
        read_camera_frame(ros2_session, GROUND_IMAGE_TOPIC, int(frames.stamp_ns[3]))
    with pytest.raises(IngestError, match="no frame with this stamp"):
        read_camera_frame(ros2_session, GROUND_IMAGE_TOPIC, int(row.stamp_ns) + 1)
    with CameraFrames(session_source(ros2_session), GROUND_IMAGE_TOPIC) as bag_frames:
        for key in frames.loc[frames.ok, ["stamp_ns", "receive_ns"]].itertuples(index=False):
            assert np.array_equal(bag_frames.read(key.stamp_ns, receive_ns=key.receive_ns),
                                  got[key.stamp_ns])
        wanted = frames.stamp_ns[[1, 6]].tolist()
        assert [k for k, _ in bag_frames.frames(wanted)] == wanted
    with pytest.raises(IngestError, match="topic /mti30/data: not an image topic"):
        read_camera_frame(ros2_session, TOPICS["imu"].name, int(row.stamp_ns))


def test_ros2_report_counts_every_topic_and_the_corrupt_jpeg(ros2_ingested: Path,
                                                             proprio: Proprioception) -> None:
    report = read_session_report(ros2_ingested / "ingest_report.json")
    assert report.meta == {**META, "date": "2023-08-30", "notes": ""}
    assert report.bag_format == "rosbag2" and report.bag == "quarry/bag"
    assert report.unmapped_topics == {TOPICS["fix"].name: TOPICS["fix"].msgtype}
    expect = {"imu": (len(proprio.imu), 100.0), "battery": (len(proprio.battery), 10.0),
              "wheel_odom": (len(proprio.wheel_odometry), 20.0), "rtk": (len(proprio.rtk), 5.0),
              "ground_camera": (8, 2.0), "camera_info": (8, 2.0)}
    for role, (count, rate) in expect.items():
        topic = report.topic(role)
        assert topic.messages == count and topic.rate_hz == pytest.approx(rate, rel=1e-4)
        assert (topic.gaps, topic.out_of_order, topic.duplicates, topic.nan_rows) == (0, 0, 0, 0)
    camera = report.topic("ground_camera")
    assert camera.corrupt_frames == 1
    assert camera.corrupt_stamps_ns == stamps_to_ns(camera_stamps(4.0)[[3]]).tolist()
    assert camera.corrupt_reasons == ["JPEG truncated (no EOI marker)"]
    assert report.topic("imu").latency_median_s == pytest.approx(TOPICS["imu"].latency_s)


def test_ros1_lab_bag_through_another_topic_map(ros1_ingested: Path, ros1_session: Path,
                                                proprio: Proprioception) -> None:
    imu = table(ros1_ingested, "imu")
    assert list(imu.columns) == ["t", "t_receive", "ax", "ay", "az", "wx", "wy", "wz"]
    assert np.array_equal(imu["t"], proprio.imu.t)
    assert_rows(imu[["ax", "ay", "az"]], proprio.imu.linear_acceleration)
    battery = table(ros1_ingested, "battery")  # custom nested fields, discharge already positive
    assert_rows(battery["current_a"], -proprio.battery.current_a)
    assert_rows(battery["voltage_v"], proprio.battery.voltage_v)
    wheel = table(ros1_ingested, "wheel_odom")
    assert_rows(wheel["v"], proprio.wheel_odometry.linear_velocity[:, 0])
    rtk = table(ros1_ingested, "rtk")  # NavSatFix -> ENU about session.yaml's origin
    assert np.array_equal(rtk["t"], proprio.rtk.t)
    assert np.abs(rtk[["x", "y", "z"]].to_numpy() - proprio.rtk.position_m).max() < 1e-3
    np.testing.assert_allclose(rtk[["sigma_x", "sigma_y"]], 0.02)
    frames = table(ros1_ingested, "camera_frames")
    assert frames["ok"].all() and set(frames["format"]) == {"rgb8"}
    row = frames.iloc[2]
    image = read_camera_frame(ros1_session, "/camera/image_raw", int(row.stamp_ns),
                              receive_ns=int(row.receive_ns))
    assert np.array_equal(image, frame_image(2))  # raw frames: exact
    report = read_session_report(ros1_ingested / "ingest_report.json")
    assert report.bag_format == "rosbag1" and report.enu_origin["source"] == "session.yaml"
    assert report.topic("battery").messages == len(proprio.battery)


def test_navsatfix_converts_about_the_origin_or_the_first_fix(tmp_path: Path,
                                                              proprio: Proprioception) -> None:
    folder = write_ros1_session(tmp_path / "raw" / "lab", proprio, enu_origin=False)
    ingest_session(session_source(folder), tmp_path / "interim",
                   IngestConfig.from_params(params(LAB_TOPICS)))
    rtk = read_table("lab_quarry", "rtk", interim_dir=tmp_path / "interim")
    relative = proprio.rtk.position_m - proprio.rtk.position_m[0]
    assert np.abs(rtk[["x", "y", "z"]].to_numpy() - relative).max() < 1e-3
    report = read_session_report(tmp_path / "interim" / "lab_quarry" / "ingest_report.json")
    assert report.enu_origin["source"] == "first fix"


def test_the_map_chooses_navsatfix_over_rtk_odometry(tmp_path: Path, ros2_session: Path,
                                                     proprio: Proprioception) -> None:
    topics = {**WARTHOG_TOPICS, "rtk": {"topic": TOPICS["fix"].name,
                                        "msgtype": "sensor_msgs/msg/NavSatFix"}}
    ingest_session(session_source(ros2_session), tmp_path, IngestConfig.from_params(params(topics)))
    rtk = table(tmp_path / "quarry", "rtk")
    assert np.abs(rtk[["x", "y", "z"]].to_numpy() - proprio.rtk.position_m).max() < 1e-3
    report = read_session_report(tmp_path / "quarry" / "ingest_report.json")
    assert TOPICS["rtk_odom"].name in report.unmapped_topics


# -- bad input ------------------------------------------------------------------------------------
def ingest_error(folder: Path, topics: dict, out: Path, **overrides) -> str:
    with pytest.raises(IngestError) as info:
        ingest_session(session_source(folder), out,
                       IngestConfig.from_params(params(topics, **overrides)))
    assert not out.exists() or list(out.iterdir()) == []  # nothing half-written
    return str(info.value)


def test_a_missing_required_topic_is_named(tmp_path: Path, ros2_session: Path) -> None:
    topics = {**WARTHOG_TOPICS, "imu": {"topic": "/imu/missing", "msgtype": "sensor_msgs/msg/Imu"}}
    message = ingest_error(ros2_session, topics, tmp_path / "out")
    assert message.startswith("session quarry, topic /imu/missing: required topic of role imu")
    assert "/mti30/data (sensor_msgs/msg/Imu)" in message  # what the bag has instead
    optional = {**WARTHOG_TOPICS, "ground_camera": {"topic": "/nope", "required": False,
                                                    "msgtype": "sensor_msgs/msg/Image"}}
    report = ingest_session(session_source(ros2_session), tmp_path / "ok",
                            IngestConfig.from_params(params(optional)))
    assert not report.topic("ground_camera").present
    assert not (tmp_path / "ok" / "quarry" / "camera_frames.parquet").exists()


def test_a_type_or_field_that_does_not_match_is_named(tmp_path: Path, ros2_session: Path) -> None:
    topics = {**WARTHOG_TOPICS, "rtk": {"topic": TOPICS["fix"].name,
                                        "msgtype": "nav_msgs/msg/Odometry"}}
    assert "mapped as nav_msgs/msg/Odometry, the bag has ['sensor_msgs/msg/NavSatFix']" in (
        ingest_error(ros2_session, topics, tmp_path / "a"))
    topics = {**WARTHOG_TOPICS, "battery": {**WARTHOG_TOPICS["battery"], "current": "curent"}}
    message = ingest_error(ros2_session, topics, tmp_path / "b")
    assert message.startswith("session quarry, topic /battery_logs, t = 1693400000.3")
    assert "field 'curent' is not in sensor_msgs/msg/BatteryState" in message
    assert "'voltage'" in message  # the fields it does have


def test_truncated_or_corrupt_bags_are_errors(tmp_path: Path, ros2_session: Path,
                                              ros1_session: Path) -> None:
    ros2 = shutil.copytree(ros2_session, tmp_path / "raw" / "quarry")
    db = ros2 / "bag" / "bag.db3"
    db.write_bytes(db.read_bytes()[: db.stat().st_size // 2])
    message = ingest_error(ros2, WARTHOG_TOPICS, tmp_path / "out")
    assert message.startswith("session quarry") and "cannot read bag" in message
    ros1 = shutil.copytree(ros1_session, tmp_path / "raw" / "lab_quarry")
    bag = next((ros1 / "bag").glob("*.bag"))
    bag.write_bytes(bag.read_bytes()[:-5000])
    assert "cannot read bag" in ingest_error(ros1, LAB_TOPICS, tmp_path / "out")
    bag.write_bytes(b"#ROSBAG V2.0\n" + bytes(100))
    assert "cannot read bag" in ingest_error(ros1, LAB_TOPICS, tmp_path / "out")


def test_stamps_going_back_are_sorted_within_the_tolerance_or_refused(
        tmp_path: Path, proprio: Proprioception) -> None:
    # message 50 is stamped 15 ms early (a driver's jitter), 121 repeats 120 (a relay)
    folder = write_ros1_session(tmp_path / "raw" / "a", proprio, imu_stamp_shift_s={50: -0.015},
                                imu_duplicate=120)
    report = ingest_session(session_source(folder), tmp_path / "interim",
                            IngestConfig.from_params(params(LAB_TOPICS)))
    imu_report = report.topic("imu")
    assert (imu_report.out_of_order, imu_report.duplicates) == (1, 1)
    assert imu_report.largest_backstep_s == pytest.approx(0.005, abs=1e-6)  # behind message 49
    imu = table(tmp_path / "interim" / "lab_quarry", "imu")
    assert len(imu) == len(proprio.imu) and imu["t"].is_monotonic_increasing
    assert imu["t"].is_unique
    assert imu["t"].iloc[49] == pytest.approx(proprio.imu.t[50] - 0.015)  # sorted into place
    assert imu["t"].iloc[50] == proprio.imu.t[49]
    far = write_ros1_session(tmp_path / "raw" / "b", proprio, imu_stamp_shift_s={50: -0.5})
    message = ingest_error(far, LAB_TOPICS, tmp_path / "out")
    shifted = stamps_to_ns([proprio.imu.t[50] - 0.5])[0]
    assert message.startswith(f"session lab_quarry, topic /imu/data, "
                              f"t = {shifted // NS}.{shifted % NS:09d} s: header stamps go back")
    assert "tolerance 0.05 s" in message


def test_a_session_without_motion_is_refused(tmp_path: Path) -> None:
    folder = write_session(tmp_path / "raw" / "quarry", META, make_proprioception(speed_mps=0.0),
                           ORIGIN)
    topics = {k: v for k, v in WARTHOG_TOPICS.items() if k in ("imu", "battery", "wheel_odom",
                                                               "rtk")}
    message = ingest_error(folder, topics, tmp_path / "out")
    assert message.startswith("session quarry, topic /warthog_velocity_controller/odom: no motion")
    assert "never above 0.2 m/s" in message


def test_malformed_session_folders(tmp_path: Path, ros2_session: Path) -> None:
    raw = tmp_path / "raw"
    shutil.copytree(ros2_session, raw / "quarry")
    for skipped in (".quarry.x.partial", "calibration", "campus"):
        shutil.copytree(ros2_session, raw / skipped)
    (raw / "notes").mkdir()  # no session.yaml: not a session
    assert [s.name for s in discover_sessions(raw)] == ["quarry"]
    shutil.copytree(ros2_session, raw / "quarry_copy")
    with pytest.raises(IngestError, match=r"several folders declare sessions \['quarry'\]"):
        discover_sessions(raw)
    meta = yaml.safe_load((raw / "quarry_copy" / "session.yaml").read_text())
    del meta["terrain"]
    (raw / "quarry_copy" / "session.yaml").write_text(yaml.safe_dump(meta))
    with pytest.raises(IngestError, match=r"quarry_copy/session.yaml: session metadata lacks "
                                          r"keys \['terrain'\]"):
        discover_sessions(raw)
    shutil.rmtree(raw / "quarry_copy" / "bag")
    (raw / "quarry_copy" / "session.yaml").write_text(yaml.safe_dump({**META, "session": "x"}))
    with pytest.raises(IngestError, match="quarry_copy/bag: no bag"):
        discover_sessions(raw)


# -- outputs --------------------------------------------------------------------------------------
def test_a_failed_rewrite_keeps_the_previous_session_whole(tmp_path: Path, ros2_session: Path,
                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    config = IngestConfig.from_params(params(WARTHOG_TOPICS))
    ingest_session(session_source(ros2_session), tmp_path, config)
    before = {p.name: p.read_bytes() for p in (tmp_path / "quarry").iterdir()}
    calls = []
    original = pd.DataFrame.to_parquet

    def failing(self, path, *args, **kwargs):
        calls.append(path)
        if len(calls) == 3:
            raise OSError("disk full")
        return original(self, path, *args, **kwargs)

    monkeypatch.setattr(pd.DataFrame, "to_parquet", failing)
    with pytest.raises(IngestError, match="session quarry.*writing tables failed: disk full"):
        ingest_session(session_source(ros2_session), tmp_path, config)
    assert [p.name for p in tmp_path.iterdir()] == ["quarry"]  # no partial folder left
    assert {p.name: p.read_bytes() for p in (tmp_path / "quarry").iterdir()} == before


def test_ingest_is_deterministic_and_writes_the_metric_file(tmp_path: Path,
                                                            ros2_session: Path) -> None:
    raw = tmp_path / "raw"
    shutil.copytree(ros2_session, raw / "quarry")
    topics = params(WARTHOG_TOPICS)
    outputs = []
    for run in ("a", "b"):
        reports = ingest_sessions(topics, raw_dir=raw, interim_dir=tmp_path / run / "interim",
                                  report_path=tmp_path / run / "ingest_report.json",
                                  progress=False)
        outputs.append({p.relative_to(tmp_path / run).as_posix(): p.read_bytes()
                        for p in sorted((tmp_path / run).rglob("*")) if p.is_file()})
    assert outputs[0] == outputs[1]
    assert sorted(outputs[0]) == ["ingest_report.json"] + [
        f"interim/quarry/{n}" for n in ("battery.parquet", "camera_frames.parquet",
                                        "camera_info.parquet", "imu.parquet", "ingest_report.json",
                                        "rtk.parquet", "wheel_odom.parquet")]
    metric = json.loads(outputs[0]["ingest_report.json"])
    assert metric["totals"] == {"sessions": 1, "messages": sum(reports[0].tables.values()),
                                "gaps": 0, "out_of_order": 0, "duplicates": 0, "nan_rows": 0,
                                "corrupt_frames": 1}
    assert sum(reports[0].tables.values()) == 400 + 40 + 80 + 20 + 8 + 8  # 4 s at nominal rates
    assert metric["sessions"]["quarry"]["ground_camera"]["corrupt_frames"] == 1

    def leaves(tree):
        for value in tree.values():
            yield from leaves(value) if isinstance(value, dict) else [value]
    assert all(isinstance(v, (int, float)) for v in leaves(metric))  # dvc metrics show them


def test_params_are_checked() -> None:
    with pytest.raises(IngestError, match=r"missing keys \['gap_factor'\]"):
        IngestConfig.from_params({k: v for k, v in params(WARTHOG_TOPICS).items()
                                  if k != "gap_factor"})
    with pytest.raises(IngestError, match="gap_factor: expected a number >= 1.0"):
        IngestConfig.from_params(params(WARTHOG_TOPICS, gap_factor=0.5))
    with pytest.raises(IngestError, match=r"imu: the IMU cannot be optional"):
        IngestConfig.from_params(params({**WARTHOG_TOPICS, "imu": {
            **WARTHOG_TOPICS["imu"], "required": False}}))


def test_params_yaml_maps_the_warthog_topics() -> None:
    section = yaml.safe_load((REPO / "params.yaml").read_text()).get("ingest")
    if section is None:
        pytest.skip("params.yaml has no ingest section yet")
    config = IngestConfig.from_params(section)
    for role, want in WARTHOG_TOPICS.items():
        assert (config.topics[role].topic, config.topics[role].msgtype) == (want["topic"],
                                                                            want["msgtype"])
    assert config.topics["battery"].current_sign == -1  # BatteryState: discharge negative


@pytest.mark.slow
def test_the_ingest_notebook_runs_as_its_stage(tmp_path: Path, ros2_session: Path,
                                               ros1_session: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    from uavterrain.core.runner import run_stage

    root = tmp_path / "project"
    (root / "notebooks").mkdir(parents=True)
    shutil.copy(REPO / "notebooks" / "01_ingest.py", root / "notebooks")
    (root / "dvc.yaml").write_text(yaml.safe_dump({"stages": {"ingest": {
        "cmd": "python -m uavterrain.core.runner ingest",
        "deps": ["notebooks/01_ingest.py", "data/raw"], "params": ["ingest"],
        "outs": ["data/interim", {"results/ingest_report.json": {"cache": False}},
                 "reports/01_ingest.ipynb", "figures/ingest_topics.png",
                 "figures/ingest_topics.pdf"]}}}))
    section = yaml.safe_load((REPO / "params.yaml").read_text()).get("ingest")
    (root / "params.yaml").write_text(yaml.safe_dump(
        {"data": {"raw_dir": "data/raw"}, "ingest": section or params(WARTHOG_TOPICS),
         "other": {"x": 1}}))
    shutil.copytree(ros2_session, root / "data" / "raw" / "quarry")
    (root / "data" / "raw" / "calibration").mkdir()  # not a session
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("UAVTERRAIN_ROOT", raising=False)
    report = run_stage("ingest", root=root)
    assert report == root / "reports" / "01_ingest.ipynb"
    for name in ("imu", "battery", "wheel_odom", "rtk", "camera_info", "camera_frames"):
        assert (root / "data" / "interim" / "quarry" / f"{name}.parquet").is_file()
    metric = json.loads((root / "results" / "ingest_report.json").read_text())
    assert metric["totals"]["sessions"] == 1 and metric["totals"]["corrupt_frames"] == 1
    assert (root / "figures" / "ingest_topics.png").is_file()
    assert (root / "figures" / "ingest_topics.pdf").is_file()
    assert "1 corrupt frames" in report.read_text()
