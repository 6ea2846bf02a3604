"""The IMU's mount and the position fallbacks, against rotations and paths worked by hand."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation

from uavterrain.ingest.motion import dead_reckon, motion_sources, track_odometry
from uavterrain.ingest.mount import (
    MountConfig,
    MountError,
    check_gravity,
    measure_gravity,
    rotate_imu_table,
    rotation_from_rpy_deg,
    rotation_from_tf,
)

G = 9.80665


def imu_table(accel_base: np.ndarray, gyro_base: np.ndarray, R_base_imu: np.ndarray,
              q_world_base: np.ndarray) -> pd.DataFrame:
    """What an IMU mounted at R_base_imu reports: v_imu = Rᵀ v_base, q_wi = q_wb ⊗ q_bi."""
    a, w = accel_base @ R_base_imu, gyro_base @ R_base_imu
    q = (Rotation.from_quat(q_world_base) * Rotation.from_matrix(R_base_imu)).as_quat()
    return pd.DataFrame({"t": np.arange(len(a)) / 100.0, "ax": a[:, 0], "ay": a[:, 1],
                         "az": a[:, 2], "wx": w[:, 0], "wy": w[:, 1], "wz": w[:, 2],
                         "qx": q[:, 0], "qy": q[:, 1], "qz": q[:, 2], "qw": q[:, 3]})


@pytest.fixture()
def parked() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A robot at rest pitched 5° nose-down: gravity in base_link, no rotation, its attitude."""
    rng = np.random.default_rng(0)
    pitch = np.radians(5.0)
    g_base = G * np.array([-np.sin(pitch), 0.0, np.cos(pitch)])   # specific force, nose down
    n = 300
    accel = g_base + rng.normal(0, 0.02, (n, 3))
    gyro = rng.normal(0, 0.002, (n, 3))
    q = np.tile(Rotation.from_euler("y", pitch).as_quat(), (n, 1))
    return accel, gyro, q


def test_a_rotated_imu_is_brought_back_to_base_link(parked) -> None:
    accel, gyro, q = parked
    R = rotation_from_rpy_deg((90.0, 0.0, 0.0))   # the Husky's UM7: gravity read on +y
    raw = imu_table(accel, gyro, R, q)
    assert raw["ay"].mean() == pytest.approx(G * np.cos(np.radians(5.0)), rel=1e-3)
    table = rotate_imu_table(raw, R)
    np.testing.assert_allclose(table[["ax", "ay", "az"]].to_numpy(), accel, atol=1e-12)
    np.testing.assert_allclose(table[["wx", "wy", "wz"]].to_numpy(), gyro, atol=1e-12)
    pitch = Rotation.from_quat(table[["qx", "qy", "qz", "qw"]].to_numpy()).as_euler("xyz")[:, 1]
    np.testing.assert_allclose(np.degrees(pitch), 5.0, atol=1e-9)
    check = check_gravity(table, R, 20.0, session="s", topic="/imu/data", bag="b.bag")
    assert check.source == "resting" and check.tilt_deg == pytest.approx(5.0, abs=0.05)


def test_gravity_off_z_is_refused_with_the_mount_that_fixes_it(parked) -> None:
    accel, gyro, q = parked
    raw = imu_table(accel, gyro, rotation_from_rpy_deg((90.0, 0.0, 0.0)), q)
    with pytest.raises(MountError) as caught:
        check_gravity(raw, np.eye(3), 20.0, session="husky_1", topic="/imu/data",
                      bag="data/recordings/husky_1/bag/a.bag")
    message = str(caught.value)
    assert message.startswith("session husky_1, topic /imu/data: bag data/recordings/husky_1")
    # the measured direction: +y, 5° towards -x (the pitch), so 90° from +z
    assert "(-0.087, +0.996, +0.000)" in message and "90.0 deg off +z" in message
    assert "mount_rpy_deg: [90.0, 0.0, 0.0]" in message
    # upside down: the square mount that brings gravity up is a half turn about x or y
    flipped = imu_table(accel, gyro, rotation_from_rpy_deg((180.0, 0.0, 0.0)), q)
    fix = measure_gravity(flipped).fix_rpy_deg(np.eye(3), 20.0)
    assert abs(fix[0]) == 180.0 or abs(fix[1]) == 180.0
    assert measure_gravity(rotate_imu_table(flipped, rotation_from_rpy_deg(fix))).tilt_deg < 6


def test_a_robot_parked_on_a_20_degree_slope_is_not_refused_at_25() -> None:
    g_base = G * np.array([np.sin(np.radians(22.0)), 0.0, np.cos(np.radians(22.0))])
    table = imu_table(np.tile(g_base, (100, 1)), np.zeros((100, 3)), np.eye(3),
                      np.tile([0, 0, 0, 1.0], (100, 1)))
    assert check_gravity(table, np.eye(3), 25.0, session="s", topic="t", bag="b").tilt_deg \
        == pytest.approx(22.0, abs=1e-6)
    with pytest.raises(MountError):
        check_gravity(table, np.eye(3), 20.0, session="s", topic="t", bag="b")


def _tf(parent: str, child: str, rpy_deg: tuple[float, float, float]) -> SimpleNamespace:
    x, y, z, w = Rotation.from_euler("xyz", rpy_deg, degrees=True).as_quat()
    return SimpleNamespace(header=SimpleNamespace(frame_id=parent), child_frame_id=child,
                           transform=SimpleNamespace(rotation=SimpleNamespace(x=x, y=y, z=z, w=w)))


def test_the_mount_is_chained_through_tf_static_in_either_direction() -> None:
    # base_link -> plate (yaw 90°), imu_link -> plate published the other way round (roll -90°)
    tfs = [_tf("base_link", "plate", (0.0, 0.0, 90.0)), _tf("imu_link", "plate", (-90.0, 0, 0))]
    R = rotation_from_tf(tfs, "base_link", "/imu_link")
    expected = rotation_from_rpy_deg((0, 0, 90.0)) @ rotation_from_rpy_deg((-90.0, 0, 0)).T
    np.testing.assert_allclose(R, expected, atol=1e-12)
    with pytest.raises(MountError, match="no chain from 'base_link' to the IMU's frame 'gps'"):
        rotation_from_tf(tfs, "base_link", "gps")


def test_mount_params_are_checked() -> None:
    base = {"mount_rpy_deg": [0, 0, 0], "base_frame": "base_link", "max_gravity_tilt_deg": 20}
    assert MountConfig.from_params({**base, "mount_rpy_deg": "tf_static"}).mount_rpy_deg is None
    with pytest.raises(MountError, match="mount_rpy_deg must be 3 finite numbers"):
        MountConfig.from_params({**base, "mount_rpy_deg": [0, 90]})
    with pytest.raises(MountError, match=r"missing keys \['base_frame'\]"):
        MountConfig.from_params({k: v for k, v in base.items() if k != "base_frame"})


def test_dead_reckoning_follows_a_circle_driven_at_constant_speed_and_rate() -> None:
    """v = 1.5 m/s, ω = 0.1 rad/s for 30 s: x = (v/ω) sin ωt, y = (v/ω)(1 − cos ωt)."""
    v, w = 1.5, 0.1
    t_odom, t_imu = np.arange(0, 30, 0.05), np.arange(0, 30, 0.01)
    wheel = pd.DataFrame({"t": t_odom, "v": np.full(len(t_odom), v)})
    imu = pd.DataFrame({"t": t_imu, "wz": np.full(len(t_imu), w)})
    track = dead_reckon(wheel, imu)
    r = v / w
    np.testing.assert_allclose(track["x"], r * np.sin(w * t_odom), atol=2e-4)
    np.testing.assert_allclose(track["y"], r * (1 - np.cos(w * t_odom)), atol=2e-4)
    assert track["sigma_x"].isna().all()


def test_speed_from_the_track_is_the_driven_speed() -> None:
    t = np.arange(0, 20, 0.2)
    rng = np.random.default_rng(1)
    track = pd.DataFrame({"t": t, "x": 1.2 * t + rng.normal(0, 0.01, len(t)),
                          "y": -0.5 * t + rng.normal(0, 0.01, len(t))})
    imu = pd.DataFrame({"t": t, "wz": np.full(len(t), 0.02)})
    odom = track_odometry(track, imu)
    inner = odom["v"].to_numpy()[5:-5]
    assert np.median(inner) == pytest.approx(np.hypot(1.2, 0.5), rel=0.01)
    assert np.abs(inner - 1.3).max() < 0.05
    np.testing.assert_allclose(odom["omega"], 0.02)


def test_the_report_names_the_position_source() -> None:
    tables = {"rtk": pd.DataFrame(), "wheel_odom": pd.DataFrame()}
    assert motion_sources(tables, "geodetic") == {"position": "navsatfix",
                                                   "odometry": "wheel_odometry"}
    assert motion_sources({"wheel_odom": pd.DataFrame()}, None)["position"] == \
        "wheel_odometry_imu_heading"
    assert motion_sources({"rtk": pd.DataFrame()}, "position") == {
        "position": "rtk_odometry", "odometry": "position_track_imu_yaw_rate"}
