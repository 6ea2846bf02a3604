"""Madgwick roll and pitch against rigid-body physics: a static tilt, a rocking about a pivot, a
level robot braking, and the tables the sync stage writes."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from uavterrain.core.geometry import rotation_from_rpy
from uavterrain.sync.attitude import (
    ATTITUDE_COLUMNS,
    AttitudeConfig,
    AttitudeError,
    estimate_attitude,
    kinematic_acceleration,
    quaternion_from_gravity,
    read_attitude,
    roll_pitch_from_quaternions,
    rotation_ground_robot,
    write_attitudes,
)

from warthog import ROBOT

G = 9.81
RATE_HZ = 100.0
PLAIN = AttitudeConfig(madgwick_gain=0.01, init_window_s=0.5, accel_lowpass_hz=1.0,
                       compensate_acceleration=False)


def specific_force(roll: np.ndarray, pitch: np.ndarray, accel_world: np.ndarray) -> np.ndarray:
    """(N, 3) what an accelerometer reads: R^T (a + g ẑ), R = Ry(pitch)·Rx(roll)."""
    R = np.stack([rotation_from_rpy(r, p, 0.0) for r, p in zip(roll, pitch)])
    return np.einsum("nji,nj->ni", R, accel_world + [0.0, 0.0, G])


def body_rates(roll: np.ndarray, pitch: np.ndarray, droll: np.ndarray,
               dpitch: np.ndarray) -> np.ndarray:
    """(N, 3) body angular velocity of ZYX Euler angles with yaw fixed at 0."""
    return np.column_stack([droll, dpitch * np.cos(roll), -dpitch * np.sin(roll)])


def noisy(x: np.ndarray, sigma: float, bias: float, rng: np.random.Generator) -> np.ndarray:
    return x + rng.normal(0.0, bias, 3) + rng.normal(0.0, sigma, x.shape)


def test_static_tilt_is_recovered() -> None:
    rng = np.random.default_rng(1)
    n = int(20 * RATE_HZ)
    t = np.arange(n) / RATE_HZ
    roll, pitch = np.full(n, np.radians(5.0)), np.full(n, np.radians(-3.0))
    acc = noisy(specific_force(roll, pitch, np.zeros((n, 3))), 0.02, 0.01, rng)
    gyr = noisy(np.zeros((n, 3)), 0.003, 0.001, rng)
    out = estimate_attitude(t, acc, gyr, PLAIN)
    assert list(out.columns) == list(ATTITUDE_COLUMNS)
    assert np.max(np.abs(np.degrees(out["roll_rad"]) - 5.0)) < 0.3
    assert np.max(np.abs(np.degrees(out["pitch_rad"]) + 3.0)) < 0.3


def test_rocking_about_a_pivot_is_tracked() -> None:
    """±4° roll at 0.5 Hz and ±3° pitch at 0.35 Hz about a pivot 0.6 m below the IMU, after 2 s
    at rest (the robot waits before it drives): the accelerometer also feels the tangential and
    centripetal accelerations, about 2° of false tilt."""
    rng = np.random.default_rng(2)
    n = int(30 * RATE_HZ)
    t = np.arange(n) / RATE_HZ
    a_r, w_r, a_p, w_p = np.radians(4.0), 2 * np.pi * 0.5, np.radians(3.0), 2 * np.pi * 0.35

    def angles(time: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ramp = np.clip((time - 2.0) / 2.0, 0.0, 1.0)
        envelope = ramp**2 * (3 - 2 * ramp)  # smooth start: no step in rate or acceleration
        return (envelope * a_r * np.sin(w_r * (time - 2.0)),
                envelope * a_p * np.sin(w_p * (time - 2.0)))

    def imu_position(time: np.ndarray) -> np.ndarray:
        r, p = angles(time)
        return np.stack([rotation_from_rpy(a, b, 0.0) @ [0.0, 0.0, 0.6] for a, b in zip(r, p)])

    h = 1e-3
    accel = (imu_position(t + h) - 2 * imu_position(t) + imu_position(t - h)) / h**2
    roll, pitch = angles(t)
    droll, dpitch = ((a - b) / (2 * h) for a, b in zip(angles(t + h), angles(t - h)))
    acc = noisy(specific_force(roll, pitch, accel), 0.02, 0.01, rng)
    gyr = noisy(body_rates(roll, pitch, droll, dpitch), 0.003, 0.001, rng)
    assert np.max(np.linalg.norm(accel, axis=1)) > 0.3  # the pivot's accelerations are real
    out = estimate_attitude(t, acc, gyr, PLAIN)
    for estimate, truth in ((out["roll_rad"], roll), (out["pitch_rad"], pitch)):
        assert np.degrees(np.sqrt(np.mean((estimate - truth) ** 2))) < 1.0


def test_braking_robot_stays_level_with_odometry_compensation() -> None:
    """A level robot accelerating and braking at 0.6 m/s²: taken for gravity, that is 3.5° of
    pitch; wheel odometry's dv/dt removes it."""
    rng = np.random.default_rng(3)
    n = int(30 * RATE_HZ)
    t = np.arange(n) / RATE_HZ
    speed = np.clip(0.6 * (t - 2), 0, 1.5) - np.clip(0.6 * (t - 15), 0, 1.5)
    accel = np.gradient(speed, t)
    acc = noisy(specific_force(np.zeros(n), np.zeros(n), np.column_stack(
        [accel, np.zeros(n), np.zeros(n)])), 0.02, 0.0, rng)
    gyr = noisy(np.zeros((n, 3)), 0.003, 0.0, rng)
    odom = pd.DataFrame({"t": t[::5], "v": speed[::5]})
    compensated = AttitudeConfig(0.01, 0.5, 1.0, True, 0.25)
    body = kinematic_acceleration(t, gyr[:, 2], odom["t"], odom["v"], 0.25)
    plain = estimate_attitude(t, acc, gyr, AttitudeConfig(0.1, 0.5, 1.0, False))
    fixed = estimate_attitude(t, acc - body, gyr, compensated)
    assert np.max(np.abs(np.degrees(plain["pitch_rad"]))) > 1.5
    assert np.max(np.abs(np.degrees(fixed["pitch_rad"]))) < 0.3


def test_kinematic_acceleration_is_forward_centripetal_and_lever_arm() -> None:
    t = np.arange(0, 10, 0.01)
    speed, wz = 0.5 * t, np.full(len(t), 0.2)
    inner = slice(100, -100)
    body = kinematic_acceleration(t, wz, t[::5], speed[::5], 0.25)
    np.testing.assert_allclose(body[inner, 0], 0.5, atol=1e-6)
    np.testing.assert_allclose(body[inner, 1], speed[inner] * 0.2, rtol=0.01)
    np.testing.assert_array_equal(body[:, 2], 0.0)
    # a spot turn at 0.6 rad/s seen by an IMU 0.3 m ahead of base_link: 0.108 m/s² backwards
    spot = kinematic_acceleration(t, np.full(len(t), 0.6), t[::5], np.zeros(len(t[::5])), 0.25,
                                  (0.3, 0.0, 0.55))
    np.testing.assert_allclose(spot[inner], [[-0.108, 0.0, 0.0]] * len(t[inner]), atol=1e-9)


def test_quaternion_conventions_agree_with_geometry() -> None:
    roll, pitch = np.radians(7.0), np.radians(-4.0)
    up = rotation_from_rpy(roll, pitch, 0.0)[2]  # gravity reaction in body axes
    q = quaternion_from_gravity(up[None] * G)
    r, p = roll_pitch_from_quaternions(q[None])
    np.testing.assert_allclose([r[0], p[0]], [roll, pitch], atol=1e-12)
    R = rotation_ground_robot(np.array([roll]), np.array([pitch]))[0]
    np.testing.assert_allclose(R, rotation_from_rpy(roll, pitch, 0.0), atol=1e-12)


def test_bad_input_is_named() -> None:
    with pytest.raises(AttitudeError, match="madgwick_gain"):
        AttitudeConfig.from_params({"madgwick_gain": -1, "init_window_s": 1,
                                    "accel_lowpass_hz": 1.0, "compensate_acceleration": True,
                                    "odom_smoothing_s": 0.2}, ROBOT)
    with pytest.raises(AttitudeError, match="exactly"):
        AttitudeConfig.from_params({"madgwick_gain": 0.01}, ROBOT)
    with pytest.raises(AttitudeError, match="increasing"):
        estimate_attitude(np.zeros(3), np.ones((3, 3)), np.ones((3, 3)), PLAIN)


def test_write_attitudes_reads_interim_and_writes_one_table_per_session(tmp_path) -> None:
    rng = np.random.default_rng(4)
    n = 500
    t = 1.69e9 + np.arange(n) / RATE_HZ
    acc = noisy(specific_force(np.full(n, 0.05), np.full(n, -0.02), np.zeros((n, 3))), 0.02, 0,
                rng)
    gyr = noisy(np.zeros((n, 3)), 0.003, 0.0, rng)
    session = tmp_path / "interim" / "quarry"
    session.mkdir(parents=True)
    pd.DataFrame({"t": t, **{c: acc[:, i] for i, c in enumerate(("ax", "ay", "az"))},
                  **{c: gyr[:, i] for i, c in enumerate(("wx", "wy", "wz"))}}
                 ).to_parquet(session / "imu.parquet")
    pd.DataFrame({"t": t[::5], "v": np.zeros(n // 5), "omega": np.zeros(n // 5)}
                 ).to_parquet(session / "wheel_odom.parquet")
    section = {"madgwick_gain": 0.01, "init_window_s": 0.5, "accel_lowpass_hz": 1.0,
               "compensate_acceleration": True, "odom_smoothing_s": 0.25}
    written = write_attitudes(section, ROBOT, interim_dir=tmp_path / "interim",
                              attitude_dir=tmp_path / "attitude")
    assert written == {"quarry": tmp_path / "attitude" / "quarry.parquet"}
    table = read_attitude("quarry", tmp_path / "attitude")
    assert list(table.columns) == list(ATTITUDE_COLUMNS)
    np.testing.assert_array_equal(table["t"], t)
    assert abs(table["roll_rad"].mean() - 0.05) < np.radians(0.3)
