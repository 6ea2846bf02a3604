"""The topic map: standard message layouts by default, every field nameable, mistakes named."""

from __future__ import annotations

import pytest

from uavterrain.ingest.topicmap import TopicMapError, normalise_msgtype, parse_topic_map

PROPRIO = ("imu", "battery", "wheel_odom", "rtk")
MINIMAL = {
    "imu": {"topic": "/imu", "msgtype": "sensor_msgs/Imu"},
    "battery": {"topic": "/battery", "msgtype": "sensor_msgs/BatteryState"},
    "wheel_odom": {"topic": "/odom", "msgtype": "nav_msgs/Odometry"},
    "rtk": {"topic": "/rtk", "msgtype": "nav_msgs/Odometry"},
}


def parse(**changes):
    return parse_topic_map({**MINIMAL, **changes}, PROPRIO)


def test_standard_types_need_only_topic_and_type() -> None:
    m = parse()
    assert m["imu"].paths("accel") == ("linear_acceleration.x", "linear_acceleration.y",
                                       "linear_acceleration.z")
    assert m["wheel_odom"].fields["v"] == ("twist.twist.linear.x",)
    assert m["battery"].current_sign == -1 and m["battery"].stamp == "header.stamp"
    assert "geodetic" not in m["rtk"].fields
    assert m["rtk"].fields["covariance"] == ("pose.covariance",)
    fix = parse(rtk={"topic": "/fix", "msgtype": "sensor_msgs/msg/NavSatFix"})["rtk"]
    assert fix.fields["geodetic"] == ("latitude", "longitude", "altitude")
    assert "position" not in fix.fields
    assert m.role_of_topic()["/odom"] == "wheel_odom"


def test_a_custom_message_names_its_fields() -> None:
    custom = {"topic": "/power", "msgtype": "lab_msgs/msg/Power", "voltage": "bus.volts",
              "current": "bus.amps", "current_sign": 1, "stamp": "receive"}
    m = parse(battery=custom)["battery"]
    assert m.paths("voltage", "current") == ("bus.volts", "bus.amps")
    assert (m.current_sign, m.stamp) == (1, "receive")
    with pytest.raises(TopicMapError, match="no standard layout for \\['current'\\]"):
        parse(battery={k: v for k, v in custom.items() if k != "current"})
    with pytest.raises(TopicMapError, match="current_sign: \\+1 if lab_msgs/msg/Power"):
        parse(battery={k: v for k, v in custom.items() if k != "current_sign"})
    assert "orientation" not in parse(imu={**MINIMAL["imu"], "orientation": None})["imu"].fields


@pytest.mark.parametrize(("changes", "message"), [
    ({"imu": {"topic": "/imu", "msgtype": "sensor_msgs/Imu", "acel": "a"}},
     "unknown keys \\['acel'\\]"),
    ({"imu": {"topic": "/imu", "msgtype": "sensor_msgs/Imu", "gyro": ["a.x", "a.y"]}},
     "gyro: takes 3 field path"),
    ({"imu": {"topic": "/imu", "msgtype": "sensor_msgs/Imu", "gyro": ["a.x", "a-y", "z"]}},
     "not a dotted attribute path"),
    ({"imu": {"topic": "imu", "msgtype": "sensor_msgs/Imu"}}, "absolute topic name"),
    ({"imu": {"topic": "/imu", "msgtype": "Imu"}}, "package/msg/Name"),
    ({"battery": {"topic": "/imu", "msgtype": "sensor_msgs/BatteryState"}}, "one role only"),
    ({"rtk": {"topic": "/rtk", "msgtype": "nav_msgs/Odometry", "geodetic": ["a", "b", "c"],
              "position": ["x", "y", "z"]}}, "exactly one of 'position'"),
    ({"wheel_odom": {"topic": "/odom", "msgtype": "nav_msgs/Odometry", "v": None}},
     "cannot be switched off"),
    ({"ground_camera": {"topic": "/cam", "msgtype": "sensor_msgs/msg/Imu"}}, "CompressedImage"),
    ({"lidar": {"topic": "/points", "msgtype": "sensor_msgs/PointCloud2"}}, "unknown roles"),
])
def test_mistakes_are_named(changes: dict, message: str) -> None:
    with pytest.raises(TopicMapError, match=message):
        parse(**changes)


def test_required_roles_must_be_mapped() -> None:
    with pytest.raises(TopicMapError, match="roles \\['rtk'\\] are missing"):
        parse_topic_map({k: v for k, v in MINIMAL.items() if k != "rtk"}, PROPRIO)
    assert normalise_msgtype("nav_msgs/Odometry") == "nav_msgs/msg/Odometry"
