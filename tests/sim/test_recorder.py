"""The recorder writes bags that rosbags' own reader reads back as the input, message for
message."""

from __future__ import annotations

import shutil
from fractions import Fraction
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from uavterrain.core.geodesy import geodetic_to_enu
from uavterrain.sim.config import GeodeticOrigin
from uavterrain.sim.record.bag import (
    CAMERA_LATENCY_S,
    GROUND_CAMERA_FRAME,
    GROUND_CAMERA_INFO_TOPIC,
    GROUND_IMAGE_TOPIC,
    TOPICS,
    BagRecorder,
    RecorderError,
    SensorNoise,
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

ORIGIN = GeodeticOrigin(47.3216, -71.1473, 670.0)
T0_S = 1693400000.0 + 1 / 3  # not a round number: exercises the ns conversion
META = {"session": "quarry", "terrain": "quarry", "site": "quarry", "robot": "warthog"}
RATES_HZ = {"imu": 100.0, "battery": 10.0, "wheel_odom": 20.0, "rtk_odom": 5.0, "fix": 5.0}


def _stamps(rate_hz: float, duration_s: float) -> np.ndarray:
    return T0_S + np.arange(int(round(duration_s * rate_hz))) / rate_hz


def _odometry(t: np.ndarray, start_m: tuple[float, float, float], sigma_m: float,
              rng: np.random.Generator) -> OdometrySeries:
    n = len(t)
    position = np.array(start_m) + np.outer(t - T0_S, [1.5, 0.0, 0.0])
    position += rng.normal(0.0, sigma_m, (n, 3))
    return OdometrySeries(t=t, position_m=position,
                          orientation_xyzw=np.tile([0, 0, 0, 1.0], (n, 1)),
                          linear_velocity=np.tile([1.5, 0, 0], (n, 1)),
                          angular_velocity=rng.normal(0, 0.01, (n, 3)),
                          position_sigma_m=np.full(n, sigma_m))


def make_proprioception(duration_s: float = 10.0, seed: int = 0) -> Proprioception:
    """A straight drive east at 1.5 m/s, every sensor at its nominal rate."""
    rng = np.random.default_rng(seed)
    t_imu = _stamps(100.0, duration_s)
    n = len(t_imu)
    imu = ImuSeries(t=t_imu,
                    linear_acceleration=np.array([0, 0, 9.81]) + rng.normal(0, 0.2, (n, 3)),
                    angular_velocity=rng.normal(0, 0.003, (n, 3)),
                    orientation_xyzw=np.tile([0, 0, 0, 1.0], (n, 1)))
    t_bat = _stamps(10.0, duration_s)
    battery = BatterySeries(t=t_bat, voltage_v=50.6 + rng.normal(0, 0.3, len(t_bat)),
                            current_a=-11.0 + rng.normal(0, 0.5, len(t_bat)))
    truth = TrueMotion(t=t_imu, x_m=1.5 * (t_imu - T0_S), y_m=np.zeros(n), z_m=np.zeros(n),
                       roll_rad=np.zeros(n), pitch_rad=np.zeros(n), yaw_rad=np.zeros(n),
                       speed_mps=np.full(n, 1.5), yaw_rate_radps=np.zeros(n),
                       segment=np.full(n, "straight", dtype=object), power_w=np.full(n, 560.0))
    return Proprioception(imu=imu, battery=battery,
                          wheel_odometry=_odometry(_stamps(20.0, duration_s), (0, 0, 0), 0.01, rng),
                          rtk=_odometry(_stamps(5.0, duration_s), (3.0, -2.0, 0.5), 0.015, rng),
                          truth=truth)


def _input_stamps(p: Proprioception) -> dict[str, np.ndarray]:
    return {"imu": p.imu.t, "battery": p.battery.t, "wheel_odom": p.wheel_odometry.t,
            "rtk_odom": p.rtk.t, "fix": p.rtk.t}


def read_bag(bag: Path) -> dict[str, list[tuple[int, object]]]:
    """topic -> [(receive ns, deserialised message)] through rosbags' AnyReader."""
    out: dict[str, list[tuple[int, object]]] = {}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        for connection, receive_ns, raw in reader.messages():
            out.setdefault(connection.topic, []).append(
                (receive_ns, reader.deserialize(raw, connection.msgtype)))
    return out


def header_ns(message: object) -> int:
    stamp = message.header.stamp  # type: ignore[attr-defined]
    return stamp.sec * 1_000_000_000 + stamp.nanosec


@pytest.fixture(scope="module")
def proprio() -> Proprioception:
    return make_proprioception()


@pytest.fixture(scope="module")
def session(tmp_path_factory: pytest.TempPathFactory, proprio: Proprioception) -> Path:
    return write_session(tmp_path_factory.mktemp("raw") / "quarry", META, proprio, ORIGIN)


@pytest.fixture(scope="module")
def messages(session: Path) -> dict[str, list[tuple[int, object]]]:
    return read_bag(session / "bag")


def test_every_topic_present_with_its_type_count_and_rate(session: Path, proprio: Proprioception,
                                                         messages: dict) -> None:
    with AnyReader([session / "bag"]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        order = [c.topic for c in sorted(reader.connections, key=lambda c: c.id)]
    assert types == {s.name: s.msgtype for s in TOPICS.values()}
    assert order == [s.name for s in TOPICS.values()]
    for key, t in _input_stamps(proprio).items():
        stamps = np.array([header_ns(m) for _, m in messages[TOPICS[key].name]]) * 1e-9
        assert len(stamps) == len(t)
        rate = (len(stamps) - 1) / (stamps[-1] - stamps[0])
        assert rate == pytest.approx(RATES_HZ[key], rel=0.02)


def test_header_stamps_are_the_input_to_the_nanosecond(proprio: Proprioception,
                                                       messages: dict) -> None:
    for key, t in _input_stamps(proprio).items():
        got = np.array([header_ns(m) for _, m in messages[TOPICS[key].name]])
        exact = np.array([round(Fraction(float(v)) * 10**9) for v in t])  # independent, exact
        assert np.all(np.diff(got) > 0)
        assert np.abs(got - exact).max() <= 1
        # the stamp maps back to the very same float64 seconds
        back = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
                         for _, m in messages[TOPICS[key].name]])
        assert np.array_equal(back, t)
    t = np.array([T0_S, T0_S + 0.01])
    naive = np.rint(t * 1e9).astype(np.int64)
    assert np.array_equal(stamps_to_ns(t), [round(Fraction(v) * 10**9) for v in t])
    assert not np.array_equal(naive, stamps_to_ns(t))  # why stamps_to_ns splits the seconds off


def test_bag_is_in_receive_time_order_after_the_header_stamps(session: Path,
                                                              messages: dict) -> None:
    with Reader(session / "bag") as reader:
        receive = [ns for _, ns, _ in reader.messages()]
        topics = [c.topic for c, _, _ in reader.messages()]
    assert np.all(np.diff(receive) >= 0)
    assert len(set(topics[:12])) > 1  # interleaved, not topic after topic
    for spec in TOPICS.values():
        latency = {ns - header_ns(m) for ns, m in messages[spec.name]}
        assert latency == {round(spec.latency_s * 1e9)}
        assert 0 < spec.latency_s <= 0.003


def test_values_round_trip(proprio: Proprioception, messages: dict) -> None:
    imu = [m for _, m in messages[TOPICS["imu"].name]]
    for i in (0, -1):
        m = imu[i]
        assert m.header.frame_id == "imu_link"
        a, w = m.linear_acceleration, m.angular_velocity
        assert [a.x, a.y, a.z] == proprio.imu.linear_acceleration[i].tolist()
        assert [w.x, w.y, w.z] == proprio.imu.angular_velocity[i].tolist()
        q = m.orientation
        assert [q.x, q.y, q.z, q.w] == proprio.imu.orientation_xyzw[i].tolist()
        for cov in (m.orientation_covariance, m.angular_velocity_covariance,
                    m.linear_acceleration_covariance):
            assert cov.reshape(3, 3)[np.diag_indices(3)].min() > 0 and cov[1] == 0
    battery = [m for _, m in messages[TOPICS["battery"].name]]
    current = np.array([m.current for m in battery])
    voltage = np.array([m.voltage for m in battery])
    assert np.all(current < 0)  # discharging, as sensor_msgs/BatteryState defines it
    np.testing.assert_allclose(current, proprio.battery.current_a, rtol=1e-6)  # float32 fields
    np.testing.assert_allclose(voltage, proprio.battery.voltage_v, rtol=1e-6)
    assert all(m.present and m.power_supply_status == m.POWER_SUPPLY_STATUS_DISCHARGING
               for m in battery)
    wheel = [m for _, m in messages[TOPICS["wheel_odom"].name]]
    assert {(m.header.frame_id, m.child_frame_id) for m in wheel} == {("odom", "base_link")}
    position = np.array([[m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z]
                         for m in wheel])
    assert np.array_equal(position, proprio.wheel_odometry.position_m)
    velocity = np.array([[m.twist.twist.linear.x, m.twist.twist.linear.y, m.twist.twist.linear.z]
                         for m in wheel])
    assert np.array_equal(velocity, proprio.wheel_odometry.linear_velocity)


def test_rtk_odometry_and_navsatfix_are_the_same_fixes(proprio: Proprioception,
                                                       messages: dict) -> None:
    rtk = [m for _, m in messages[TOPICS["rtk_odom"].name]]
    assert {(m.header.frame_id, m.child_frame_id) for m in rtk} == {("enu", "gps_link")}
    enu = np.array([[m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z]
                    for m in rtk])
    assert np.abs(enu - proprio.rtk.position_m).max() < 1e-3
    sigma = np.sqrt(np.array([m.pose.covariance.reshape(6, 6)[np.diag_indices(3)] for m in rtk]))
    vertical = SensorNoise().rtk_vertical_factor
    np.testing.assert_allclose(sigma, proprio.rtk.position_sigma_m[:, None] * [1, 1, vertical])
    fixes = [m for _, m in messages[TOPICS["fix"].name]]
    assert [header_ns(m) for m in fixes] == [header_ns(m) for m in rtk]
    lat, lon, alt = (np.array([getattr(m, k) for m in fixes]) for k in ("latitude", "longitude",
                                                                         "altitude"))
    assert np.abs(geodetic_to_enu(lat, lon, alt, ORIGIN) - proprio.rtk.position_m).max() < 1e-3
    m = fixes[0]
    assert m.status.status == m.status.STATUS_GBAS_FIX
    assert m.position_covariance_type == m.COVARIANCE_TYPE_DIAGONAL_KNOWN
    np.testing.assert_allclose(m.position_covariance.reshape(3, 3),
                               np.diag([1, 1, vertical**2]) * proprio.rtk.position_sigma_m[0] ** 2)


def test_session_yaml_describes_the_bag(session: Path, proprio: Proprioception) -> None:
    meta = yaml.safe_load((session / "session.yaml").read_text())
    for key in ("session", "terrain", "site", "robot"):
        assert meta[key] == META[key]
    assert meta["date"] == "2023-08-30" and meta["notes"] == ""
    assert meta["enu_origin"]["latitude_deg"] == ORIGIN.latitude_deg
    topics = {t["name"]: t for t in meta["topics"]}
    for key, spec in TOPICS.items():
        assert topics[spec.name]["type"] == spec.msgtype
        assert topics[spec.name]["rate_hz"] == RATES_HZ[key]
    assert topics[TOPICS["imu"].name]["messages"] == len(proprio.imu)
    assert not [p for p in session.parent.iterdir() if p.name.startswith(".")]


def test_same_input_gives_the_same_messages(tmp_path: Path) -> None:
    def raw(folder: Path) -> list[tuple[str, int, bytes]]:
        with Reader(folder / "bag") as reader:
            return [(c.topic, ns, bytes(data)) for c, ns, data in reader.messages()]

    a = write_session(tmp_path / "a" / "quarry", META, make_proprioception(2.0), ORIGIN)
    b = write_session(tmp_path / "b" / "quarry", META, make_proprioception(2.0), ORIGIN)
    assert raw(a) == raw(b)
    assert repr(read_bag(a / "bag")) == repr(read_bag(b / "bag"))  # repr: NaN fields compare
    assert (a / "bag" / "bag.db3").read_bytes() == (b / "bag" / "bag.db3").read_bytes()


def _jpegs(n: int, fail_at: int | None = None):
    for i in range(n):
        if i == fail_at:
            raise RuntimeError("renderer crashed")
        image = np.full((30, 48, 3), 10 * i, np.uint8)
        yield cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 90])[1].tobytes()


def test_camera_topics_join_the_same_bag(tmp_path: Path) -> None:
    stamps = T0_S + np.arange(8) * 0.25
    K = np.array([[185.4, 0, 119.375], [0, 185.4, 74.375], [0, 0, 1]])

    def cameras(rec: BagRecorder) -> None:
        rec.write_compressed_images(GROUND_IMAGE_TOPIC, GROUND_CAMERA_FRAME, stamps, _jpegs(8))
        rec.write_camera_info(GROUND_CAMERA_INFO_TOPIC, GROUND_CAMERA_FRAME, stamps, 240, 150, K,
                              np.zeros(5), "plumb_bob")

    folder = write_session(tmp_path / "quarry", META, make_proprioception(2.0), ORIGIN,
                           writers=[cameras])
    got = read_bag(folder / "bag")
    images = [m for _, m in got[GROUND_IMAGE_TOPIC]]
    assert [header_ns(m) for m in images] == stamps_to_ns(stamps).tolist()
    assert ({ns - header_ns(m) for ns, m in got[GROUND_IMAGE_TOPIC]}
            == {round(CAMERA_LATENCY_S * 1e9)})
    assert images[3].format == "jpeg"
    decoded = cv2.imdecode(images[3].data, cv2.IMREAD_COLOR)
    assert decoded.shape == (30, 48, 3) and abs(int(decoded.mean()) - 30) <= 2
    info = got[GROUND_CAMERA_INFO_TOPIC][0][1]
    assert (info.width, info.height, info.distortion_model) == (240, 150, "plumb_bob")
    np.testing.assert_array_equal(info.k.reshape(3, 3), K)
    np.testing.assert_array_equal(info.p.reshape(3, 4), np.hstack([K, np.zeros((3, 1))]))
    np.testing.assert_array_equal(info.r.reshape(3, 3), np.eye(3))
    meta = yaml.safe_load((folder / "session.yaml").read_text())
    assert {t["name"]: t["rate_hz"] for t in meta["topics"]}[GROUND_IMAGE_TOPIC] == 4.0


def test_a_failure_mid_write_leaves_no_bag(tmp_path: Path) -> None:
    stamps = T0_S + np.arange(8) * 0.25

    def crashing(rec: BagRecorder) -> None:
        rec.write_compressed_images(GROUND_IMAGE_TOPIC, GROUND_CAMERA_FRAME, stamps,
                                    _jpegs(8, fail_at=5))

    with pytest.raises(RecorderError, match="renderer crashed"):
        write_session(tmp_path / "quarry", META, make_proprioception(2.0), ORIGIN,
                      writers=[crashing])
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(RecorderError, match="7 messages for 8 stamps"):
        with BagRecorder(tmp_path / "bag") as rec:
            rec.write_compressed_images(GROUND_IMAGE_TOPIC, GROUND_CAMERA_FRAME, stamps, _jpegs(7))
    with pytest.raises(ValueError, match="in the body"):
        with BagRecorder(tmp_path / "bag") as rec:
            rec.write_proprioception(make_proprioception(1.0), ORIGIN)
            raise ValueError("in the body")
    assert list(tmp_path.iterdir()) == []


def test_existing_sessions_are_refused_or_replaced_whole(tmp_path: Path) -> None:
    folder = write_session(tmp_path / "quarry", META, make_proprioception(1.0), ORIGIN)
    with pytest.raises(RecorderError, match="exists already"):
        write_session(folder, META, make_proprioception(2.0), ORIGIN)
    with pytest.raises(RecorderError, match="exists already"):
        BagRecorder(folder / "bag")
    write_session(folder, {**META, "notes": "second take"}, make_proprioception(2.0), ORIGIN,
                  overwrite=True)
    meta = yaml.safe_load((folder / "session.yaml").read_text())
    assert meta["notes"] == "second take"
    assert {t["name"]: t["messages"] for t in meta["topics"]}[TOPICS["imu"].name] == 200
    assert [p.name for p in tmp_path.iterdir()] == ["quarry"]


def test_bad_streams_are_named(tmp_path: Path) -> None:
    stamps = T0_S + np.arange(3) * 0.25
    with BagRecorder(tmp_path / "bag") as rec:
        with pytest.raises(RecorderError, match="not increasing"):
            rec.write_compressed_images("/cam", "cam", stamps[::-1], _jpegs(3))
        with pytest.raises(RecorderError, match="plumb_bob needs 5"):
            rec.write_camera_info("/info", "cam", stamps, 4, 3, np.eye(3), np.zeros(4))
        rec.write_compressed_images("/cam", "cam", stamps, [b"\x89PNG"] * 3)
        with pytest.raises(RecorderError, match="added twice"):
            rec.write_compressed_images("/cam", "cam", stamps, _jpegs(3))
        with pytest.raises(RecorderError, match="not JPEG"):
            rec.close()
    with pytest.raises(RecorderError, match="lacks"):
        write_session(tmp_path / "s", {"session": "x"}, make_proprioception(1.0), ORIGIN)
    with pytest.raises(RecorderError, match="the recorder writes them"):
        write_session(tmp_path / "s", {**META, "topics": []}, make_proprioception(1.0), ORIGIN)
    late = make_proprioception(1.0)
    late.battery.t[:] += 2.0**31  # past int32 seconds: no stream of the call may be registered
    with BagRecorder(tmp_path / "bag3") as rec:
        with pytest.raises(RecorderError, match="/battery_logs: stamps must be"):
            rec.write_proprioception(late, ORIGIN)
        rec.write_proprioception(make_proprioception(1.0), ORIGIN)  # nothing half-added
    assert len(read_bag(tmp_path / "bag3")[TOPICS["imu"].name]) == 100
    shutil.rmtree(tmp_path / "bag3")
    bad = make_proprioception(1.0)
    bad.imu.orientation_xyzw[5] = [0, 0, 0, 2.0]
    with pytest.raises(RecorderError, match="/mti30/data: orientation is not a unit quaternion"):
        BagRecorder(tmp_path / "bag2").write_proprioception(bad, ORIGIN)
    assert [p.name for p in tmp_path.iterdir()] == []
