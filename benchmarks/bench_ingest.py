"""Benchmark: the ingest of one session against a bare rosbags read of the same bag.

Writes a synthetic 100 s Warthog session with the simulator's recorder (IMU 100 Hz, battery
10 Hz, wheel odometry 20 Hz, both RTK topics 5 Hz, 480 x 300 JPEG frames at 2 Hz on the ground
camera topic with their camera info), then times, in the same run, medians over --repeat runs:

- bare read: ``AnyReader`` iterating every message of the bag and deserialising it;
- ingest: ``read_session`` + ``write_session_tables`` (topic map, tables, frame checks, parquet).

Prints messages/s and MB/s of both and the ratio ingest / bare (> 1: ingest is faster, which it
can be because it skips the topics it does not map).

    .venv/bin/python benchmarks/bench_ingest.py [--repeat 3] [--duration 100]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import cv2
import numpy as np
import yaml
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from uavterrain.core.geodesy import GeodeticPoint
from uavterrain.ingest.bags import IngestConfig, read_session, session_source, write_session_tables
from uavterrain.sim.record.bag import (
    GROUND_CAMERA_FRAME,
    GROUND_CAMERA_INFO_TOPIC,
    GROUND_IMAGE_TOPIC,
    TOPICS,
    write_session,
)
from uavterrain.sim.records import (
    BatterySeries,
    ImuSeries,
    OdometrySeries,
    Proprioception,
    TrueMotion,
)

from timing import median_time

ORIGIN = GeodeticPoint(47.3216, -71.1473, 670.0)
T0_S = 1693400000.0
FRAME_HW = (300, 480)
CAMERA_RATE_HZ = 2.0
WARTHOG_MAP = {
    "imu": {"topic": TOPICS["imu"].name, "msgtype": TOPICS["imu"].msgtype},
    "battery": {"topic": TOPICS["battery"].name, "msgtype": TOPICS["battery"].msgtype},
    "wheel_odom": {"topic": TOPICS["wheel_odom"].name, "msgtype": TOPICS["wheel_odom"].msgtype},
    "rtk": {"topic": TOPICS["rtk_odom"].name, "msgtype": TOPICS["rtk_odom"].msgtype},
    "ground_camera": {"topic": GROUND_IMAGE_TOPIC, "msgtype": "sensor_msgs/msg/CompressedImage"},
    "camera_info": {"topic": GROUND_CAMERA_INFO_TOPIC, "msgtype": "sensor_msgs/msg/CameraInfo"},
}


def synthetic_proprioception(duration_s: float, rng: np.random.Generator) -> Proprioception:
    """A straight drive east at 1.5 m/s with sensor noise, every topic at its nominal rate."""
    def stamps(rate_hz: float) -> np.ndarray:
        return T0_S + np.arange(int(round(duration_s * rate_hz))) / rate_hz

    def odometry(t: np.ndarray, sigma_m: float) -> OdometrySeries:
        n = len(t)
        return OdometrySeries(t=t, position_m=np.outer(t - T0_S, [1.5, 0.0, 0.0])
                              + rng.normal(0, sigma_m, (n, 3)),
                              orientation_xyzw=np.tile([0, 0, 0, 1.0], (n, 1)),
                              linear_velocity=np.tile([1.5, 0, 0], (n, 1)),
                              angular_velocity=rng.normal(0, 0.02, (n, 3)),
                              position_sigma_m=np.full(n, sigma_m))

    t_imu, t_bat = stamps(100.0), stamps(10.0)
    n = len(t_imu)
    zeros = np.zeros(n)
    return Proprioception(
        imu=ImuSeries(t=t_imu, linear_acceleration=[0, 0, 9.81] + rng.normal(0, 0.3, (n, 3)),
                      angular_velocity=rng.normal(0, 0.003, (n, 3)),
                      orientation_xyzw=np.tile([0, 0, 0, 1.0], (n, 1))),
        battery=BatterySeries(t=t_bat, voltage_v=50.6 + rng.normal(0, 0.3, len(t_bat)),
                              current_a=-11.0 + rng.normal(0, 0.5, len(t_bat))),
        wheel_odometry=odometry(stamps(20.0), 0.01), rtk=odometry(stamps(5.0), 0.015),
        truth=TrueMotion(t=t_imu, x_m=zeros, y_m=zeros, z_m=zeros, roll_rad=zeros,
                         pitch_rad=zeros, yaw_rad=zeros, speed_mps=zeros + 1.5,
                         yaw_rate_radps=zeros, segment=np.full(n, "straight", dtype=object),
                         power_w=zeros + 560.0))


def write_bench_session(folder: Path, duration_s: float) -> Path:
    rng = np.random.default_rng(7)
    stamps = T0_S + 0.05 + np.arange(int(duration_s * CAMERA_RATE_HZ)) / CAMERA_RATE_HZ
    # textured frames: JPEG sizes like a forest floor's (tens of kB), not a flat colour's
    texture = cv2.GaussianBlur(rng.integers(0, 255, (FRAME_HW[0], FRAME_HW[1] * 2, 3),
                                            dtype=np.uint8), (5, 5), 1.5)

    def jpegs():
        for i in range(len(stamps)):
            shift = (7 * i) % FRAME_HW[1]
            frame = np.ascontiguousarray(texture[:, shift:shift + FRAME_HW[1]])
            yield cv2.imencode(".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, 90])[1].tobytes()

    def cameras(rec) -> None:
        f = 741.6 / 4
        K = np.array([[f, 0, (FRAME_HW[1] - 1) / 2], [0, f, (FRAME_HW[0] - 1) / 2], [0, 0, 1]])
        rec.write_compressed_images(GROUND_IMAGE_TOPIC, GROUND_CAMERA_FRAME, stamps, jpegs())
        rec.write_camera_info(GROUND_CAMERA_INFO_TOPIC, GROUND_CAMERA_FRAME, stamps,
                              FRAME_HW[1], FRAME_HW[0], K, np.zeros(5))

    meta = {"session": "bench", "terrain": "trails", "site": "bench", "robot": "warthog"}
    return write_session(folder, meta, synthetic_proprioception(duration_s, rng), ORIGIN,
                         writers=[cameras])


def bare_read(bag: Path) -> int:
    count = 0
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        for connection, _, raw in reader.messages():
            reader.deserialize(raw, connection.msgtype)
            count += 1
    return count


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--duration", type=float, default=100.0, help="session length, s")
    args = parser.parse_args()
    config = IngestConfig.from_params({"topics": WARTHOG_MAP, "min_speed_mps": 0.2,
                                       "gap_factor": 3.0, "backwards_tolerance_s": 0.05})
    with tempfile.TemporaryDirectory() as tmp:
        folder = write_bench_session(Path(tmp) / "raw" / "bench", args.duration)
        source = session_source(folder)
        bag_mb = sum(f.stat().st_size for f in (folder / "bag").iterdir()) / 1e6
        with open(folder / "session.yaml", encoding="utf-8") as stream:
            topics = yaml.safe_load(stream)["topics"]
        total = sum(t["messages"] for t in topics)
        mapped = {spec["topic"] for spec in WARTHOG_MAP.values()}
        ingested = sum(t["messages"] for t in topics if t["name"] in mapped)

        def ingest() -> None:
            tables, report = read_session(source, config)
            write_session_tables(Path(tmp) / "interim", tables, report)

        assert bare_read(folder / "bag") == total
        bare_s, _ = median_time(lambda: bare_read(folder / "bag"), args.repeat)
        ingest_s, _ = median_time(ingest, args.repeat)
    print(f"session: {args.duration:.0f} s, {total} messages ({ingested} mapped), "
          f"{bag_mb:.1f} MB bag, {len(topics)} topics; medians of {args.repeat} runs")
    print(f"{'':<10}{'s':>8}{'msg/s':>11}{'MB/s':>8}")
    for name, seconds in (("bare read", bare_s), ("ingest", ingest_s)):
        print(f"{name:<10}{seconds:8.3f}{total / seconds:11.0f}{bag_mb / seconds:8.1f}")
    print(f"ratio ingest / bare read throughput: {bare_s / ingest_s:.2f} "
          f"(ingest takes {ingest_s / bare_s:.2f}x the bare read's time)")


if __name__ == "__main__":
    main()
