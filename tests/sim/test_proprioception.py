"""Proprioceptive recordings against physics: gravity, slope, roughness labels, power, fixes."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy import signal

from uavterrain.sim.config import DriveConfig
from uavterrain.sim.vehicle.proprioception import (
    ProprioceptionError,
    antialias_decimate,
    quaternion_xyzw,
    rotation_matrices,
    simulate_proprioception,
)
from uavterrain.sim.vehicle.warthog import G_MPS2, WARTHOG
from uavterrain.sim.world.roughness import ISO8608_CLASSES, synthesize_iso8608
from uavterrain.sim.world.world import flat_world

T0 = 1_693_400_000.0
DRIVE = DriveConfig(speed_mps=1.5, straight_s=15.0, idle_start_s=3.0, idle_end_s=1.0,
                    turn_rate_radps=0.6, accel_mps2=0.6, corrections_per_min=4.0, margin_m=3.0)
#: docs/simulator.md's median M_z at 1.5 m/s per ISO 8608 class
MZ_TARGET = {"C": 0.2, "D": 0.65, "E": 1.45}


def make_world(size_m: float = 20.0, resolution_m: float = 0.02, crr: float = 0.045,
               canopy_m: float = 0.0, lad: float = 0.0, slope: float = 0.0,
               iso_class: str | None = None, seed: int = 3):
    world = flat_world(size_m, resolution_m, crr=crr)
    x = world.origin_xy_m[0] + np.arange(world.shape[1]) * resolution_m
    height = np.broadcast_to(slope * x[None, :], world.shape).copy()
    if iso_class is not None:
        height += synthesize_iso8608(world.shape, resolution_m, ISO8608_CLASSES[iso_class],
                                     np.random.default_rng(seed))
    world.height_m[:] = height
    world.canopy_height_m[:] = canopy_m
    world.leaf_area_density[:] = lad
    return world


def truth_at(rec, t: np.ndarray, name: str) -> np.ndarray:
    return np.interp(t, rec.truth.t, getattr(rec.truth, name))


def straight_windows(rec) -> list[slice]:
    """1 s IMU windows (100 samples) lying wholly on straight driving."""
    seg = rec.truth.segment
    return [slice(k, k + 100) for k in range(0, len(seg) - 100, 100)
            if np.all(seg[k:k + 100] == "straight")]


def labels(rec) -> tuple[float, float]:
    """Medians over 1 s windows of M_z = ln(1 + B) (B: 1–30 Hz bandpower of a_z) and M_ω."""
    az = rec.imu.linear_acceleration[:, 2]
    omega = np.linalg.norm(rec.imu.angular_velocity[:, :2], axis=1)
    m_z, m_w = [], []
    for w in straight_windows(rec):
        f, psd = signal.welch(az[w], fs=100.0, nperseg=100)
        band = (f >= 1) & (f <= 30)
        m_z.append(np.log1p(np.sum(psd[band]) * (f[1] - f[0])))
        m_w.append(omega[w].mean())
    return float(np.median(m_z)), float(np.median(m_w))


@pytest.fixture(scope="module")
def flat_rec():
    return simulate_proprioception(make_world(), DRIVE, np.random.default_rng(11), T0)


@pytest.fixture(scope="module")
def rough_recs():
    return {c: simulate_proprioception(make_world(iso_class=c), DRIVE, np.random.default_rng(12),
                                       T0) for c in MZ_TARGET}


def test_stamps_rates_and_alignment(flat_rec):
    rec = flat_rec
    for series, period in [(rec.imu, 0.01), (rec.battery, 0.1), (rec.wheel_odometry, 0.05),
                           (rec.rtk, 0.2)]:
        np.testing.assert_allclose(np.diff(series.t), period, atol=1e-6)
        assert T0 <= series.t[0] < T0 + 0.2
    np.testing.assert_array_equal(rec.imu.t, rec.truth.t)
    assert set(rec.truth.segment) >= {"idle", "accelerate", "straight", "brake", "turn"}


def first_rest(rec) -> np.ndarray:
    """Mask of the opening wait, before the robot first moves (later pauses still ring)."""
    moving = np.flatnonzero(rec.truth.segment != "idle")[0]
    return np.arange(len(rec.truth.t)) < moving


def test_imu_reads_gravity_at_rest_level(flat_rec):
    rest = first_rest(flat_rec)
    acc = flat_rec.imu.linear_acceleration[rest]
    assert acc[:, 2].mean() == pytest.approx(G_MPS2, abs=0.08)
    assert np.all(np.abs(acc[:, :2].mean(axis=0)) < 0.08)
    # no drivetrain vibration at rest: only the sensor's white noise is left
    assert 0.005 < acc[:, 2].std() < 0.05
    assert np.all(np.abs(flat_rec.imu.angular_velocity[rest]).mean(axis=0) < 0.01)


def test_imu_reads_slope_components_at_rest():
    slope = 0.15
    rec = simulate_proprioception(make_world(slope=slope), DRIVE, np.random.default_rng(5), T0)
    rest = np.flatnonzero(rec.truth.segment == "idle")[:250]
    yaw = rec.truth.yaw_rad[rest[0]]
    # the gradient (slope, 0) resolved on the body axes: uphill ahead, and left side height
    ahead, left = slope * np.cos(yaw), -slope * np.sin(yaw)
    acc = rec.imu.linear_acceleration[rest].mean(axis=0)
    assert acc[0] == pytest.approx(G_MPS2 * np.sin(np.arctan(ahead)), rel=0.05, abs=0.08)
    assert acc[1] == pytest.approx(G_MPS2 * np.sin(np.arctan(left)), rel=0.05, abs=0.08)
    assert acc[2] == pytest.approx(G_MPS2 / np.sqrt(1 + slope**2), abs=0.08)
    assert np.linalg.norm(acc) == pytest.approx(G_MPS2, abs=0.08)


def test_imu_sees_centripetal_and_braking(flat_rec):
    rec = flat_rec
    brake = rec.truth.segment == "brake"
    assert rec.imu.linear_acceleration[brake, 0].mean() == pytest.approx(-DRIVE.accel_mps2, abs=0.1)
    turn = (rec.truth.segment == "turn") & (np.abs(rec.truth.yaw_rate_radps) > 0.59)
    # IMU ahead of the turning centre: centripetal ω²·x pointing back to base_link
    expected = -DRIVE.turn_rate_radps**2 * WARTHOG.imu_position_m[0]
    assert rec.imu.linear_acceleration[turn, 0].mean() == pytest.approx(expected, abs=0.05)
    np.testing.assert_allclose(rec.imu.angular_velocity[turn, 2],
                               rec.truth.yaw_rate_radps[turn], atol=0.02)


def test_drivetrain_vibration_in_band_while_driving(flat_rec):
    az = flat_rec.imu.linear_acceleration[:, 2]
    parts = []
    for w in straight_windows(flat_rec):
        f, psd = signal.welch(az[w], fs=100.0, nperseg=100)
        parts.append((np.sum(psd[(f >= 10) & (f <= 30)]), np.sum(psd[(f >= 1) & (f < 5)])))
    high, low = np.median(parts, axis=0) * (f[1] - f[0])
    assert 0.1 < np.sqrt(high) < 0.3 and high > 5 * low


def test_roughness_labels_increase_with_iso_class(rough_recs):
    medians = {c: labels(rec) for c, rec in rough_recs.items()}
    m_z = [medians[c][0] for c in "CDE"]
    assert m_z[0] < m_z[1] < m_z[2]
    for c in "CDE":
        mz, mw = medians[c]
        assert MZ_TARGET[c] / 1.6 < mz < MZ_TARGET[c] * 1.6 and 0.03 < mz < 2.0
        assert 0.015 < mw < 0.3
    assert medians["C"][1] < medians["D"][1] < medians["E"][1]


def test_flat_ground_labels_are_near_floor(flat_rec):
    m_z, m_w = labels(flat_rec)
    assert 0.005 < m_z < 0.1 and m_w < 0.015


def test_truth_orientation_and_imu_attitude_estimate(rough_recs):
    rec = rough_recs["D"]
    q = rec.imu.orientation_xyzw
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    truth = quaternion_xyzw(rec.truth.roll_rad, rec.truth.pitch_rad, rec.truth.yaw_rad)
    angle = 2 * np.arccos(np.clip(np.abs(np.sum(q * truth, axis=1)), 0, 1))
    assert np.all(angle > 1e-4)          # the sensor's estimate, not the truth
    assert np.median(angle) < 0.4        # but close to it
    rot = rotation_matrices(rec.truth.roll_rad, rec.truth.pitch_rad, rec.truth.yaw_rad)
    np.testing.assert_allclose(np.einsum("nij,nkj->nik", rot, rot),
                               np.broadcast_to(np.eye(3), rot.shape), atol=1e-12)


def battery_power(rec) -> tuple[np.ndarray, np.ndarray]:
    b = rec.battery
    straight = truth_at(rec, b.t - 0.05, "speed_mps") > 1.4
    return -b.current_a * b.voltage_v, straight


def test_battery_power_per_terrain():
    powers = {}
    for name, world in [("trail", make_world(crr=0.045)), ("moss", make_world(crr=0.1)),
                        ("grass", make_world(crr=0.14, canopy_m=1.0, lad=3.5))]:
        rec = simulate_proprioception(world, DRIVE, np.random.default_rng(4), T0)
        power, straight = battery_power(rec)
        powers[name] = power[straight].mean()
        assert 300 < powers[name] < 2500
    assert powers["trail"] < powers["moss"] < powers["grass"]
    assert 1400 < powers["grass"] < 2200 and 400 < powers["trail"] < 700


def test_battery_sign_and_internal_resistance(flat_rec):
    b = flat_rec.battery
    _, straight = battery_power(flat_rec)
    rest = truth_at(flat_rec, b.t, "t") < flat_rec.truth.t[first_rest(flat_rec)][-1]
    assert np.all(b.current_a < 0)
    assert b.current_a[straight].mean() < 1.5 * b.current_a[rest].mean()
    assert b.current_a[rest].mean() == pytest.approx(-WARTHOG.hotel_power_w / WARTHOG.battery_voc_v,
                                                     rel=0.03)
    slope, intercept = np.polyfit(-b.current_a, b.voltage_v, 1)
    assert slope == pytest.approx(-WARTHOG.battery_resistance_ohm, rel=0.2)
    assert intercept == pytest.approx(WARTHOG.battery_voc_v, abs=0.1)
    power, _ = battery_power(flat_rec)
    # the BMS averages the 100 ms before each stamp; so does the truth here (at 100 Hz)
    truth = flat_rec.truth
    true_power = np.array([truth.power_w[(truth.t > t - 0.1 + 1e-6) & (truth.t <= t + 1e-6)].mean()
                           for t in b.t])
    rel = power / true_power - 1
    assert 0.01 < np.std(rel) < 0.025     # 1–2 % noise


def test_rtk_error_matches_sigma_and_degrades_under_canopy(flat_rec):
    open_sky = flat_rec.rtk
    grass = simulate_proprioception(make_world(canopy_m=1.2, lad=3.0), DRIVE,
                                    np.random.default_rng(11), T0).rtk
    for rtk, rec in [(open_sky, flat_rec), (grass, None)]:
        rec = rec or flat_rec  # same seed, same drive: the truth is shared
        err = rtk.position_m[:, :2] - np.column_stack([truth_at(rec, rtk.t, "x_m"),
                                                      truth_at(rec, rtk.t, "y_m")])
        ratio = np.std(err, axis=0) / np.sqrt(np.mean(rtk.position_sigma_m**2))
        assert np.all((0.75 < ratio) & (ratio < 1.3))
    assert 0.01 <= np.median(open_sky.position_sigma_m) <= 0.02
    assert np.median(grass.position_sigma_m) > 2 * np.median(open_sky.position_sigma_m)
    yaw = np.arctan2(2 * open_sky.orientation_xyzw[:, 2] * open_sky.orientation_xyzw[:, 3],
                     1 - 2 * open_sky.orientation_xyzw[:, 2] ** 2)
    dyaw = np.angle(np.exp(1j * (yaw - truth_at(flat_rec, open_sky.t, "yaw_rad"))))
    steady = np.abs(truth_at(flat_rec, open_sky.t, "yaw_rate_radps")) < 1e-6
    assert np.abs(dyaw[steady]).max() < 0.06


def test_odometry_shows_turns_and_corrections(flat_rec):
    odom = flat_rec.wheel_odometry
    seg = flat_rec.truth.segment[np.searchsorted(flat_rec.truth.t, odom.t)]
    rate = np.abs(odom.angular_velocity[:, 2])
    assert np.mean(rate[seg == "turn"] > 0.1) > 0.8
    assert np.mean(rate[seg == "straight"] < 0.05) > 0.95
    assert rate[seg == "correction"].max() > 0.1
    straight = seg == "straight"
    assert odom.linear_velocity[straight, 0].mean() == pytest.approx(1.5, rel=0.06)
    rest = odom.t < flat_rec.truth.t[first_rest(flat_rec)][-1]
    assert np.all(odom.linear_velocity[rest] == 0) and np.all(odom.position_m[rest] == 0)


def test_odometry_drifts_but_boundedly(flat_rec):
    odom, truth = flat_rec.wheel_odometry, flat_rec.truth
    # express the truth in the odom frame: the odom frame starts at the robot's first pose
    x, y = truth_at(flat_rec, odom.t, "x_m"), truth_at(flat_rec, odom.t, "y_m")
    c, s = np.cos(truth.yaw_rad[0]), np.sin(truth.yaw_rad[0])
    dx, dy = x - truth.x_m[0], y - truth.y_m[0]
    local = np.column_stack([c * dx + s * dy, -s * dx + c * dy])
    error = np.linalg.norm(odom.position_m[:, :2] - local, axis=1)
    travelled = np.sum(np.hypot(np.diff(truth.x_m), np.diff(truth.y_m)))
    assert 0.01 < error[-1] < 0.15 * travelled
    assert np.all(np.diff(odom.position_sigma_m) >= 0)


def test_antialias_decimation_passes_band_and_kills_aliases():
    t = np.arange(20_000) / 1000.0
    x = np.column_stack([np.sin(2 * np.pi * 7 * t), np.sin(2 * np.pi * 75 * t),
                         np.full_like(t, G_MPS2)])
    y = antialias_decimate(x, 10)
    assert len(y) == 2000
    np.testing.assert_allclose(y[50:-50, 0], x[::10][50:-50, 0], atol=0.01)
    assert np.abs(y[50:-50, 1]).max() < 0.01
    np.testing.assert_allclose(y[:, 2], G_MPS2, atol=1e-9)


def test_margin_must_hold_the_footprint():
    with pytest.raises(ProprioceptionError, match="footprint"):
        simulate_proprioception(make_world(), dataclasses.replace(DRIVE, margin_m=0.5),
                                np.random.default_rng(0), T0)


def test_deterministic_per_seed():
    world = make_world(iso_class="D", size_m=16.0)
    drive = dataclasses.replace(DRIVE, straight_s=5.0)
    a = simulate_proprioception(world, drive, np.random.default_rng(99), T0)
    b = simulate_proprioception(world, drive, np.random.default_rng(99), T0)
    c = simulate_proprioception(world, drive, np.random.default_rng(100), T0)
    for name in ("imu", "battery", "wheel_odometry", "rtk", "truth"):
        sa, sb = getattr(a, name), getattr(b, name)
        for f in dataclasses.fields(sa):
            np.testing.assert_array_equal(getattr(sa, f.name), getattr(sb, f.name))
    assert not np.array_equal(a.imu.linear_acceleration[:100], c.imu.linear_acceleration[:100])
