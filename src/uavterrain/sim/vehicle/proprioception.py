"""The robot's proprioceptive sensors: IMU, battery monitor, wheel odometry and RTK GNSS.

:func:`simulate_proprioception` plans the drive, integrates the vehicle at 1 kHz and measures it.
Every sensor error is drawn from its own child generator, so adding a draw to one sensor does not
reshuffle the others. Stamps are ``t0_s`` plus the session time; the IMU and the truth share
stamps (100 Hz, every tenth 1 kHz sample).
"""

from __future__ import annotations

import numpy as np
from scipy import signal

from uavterrain.sim.config import DriveConfig
from uavterrain.sim.errors import SimError
from uavterrain.sim.records import (
    BatterySeries,
    ImuSeries,
    OdometrySeries,
    Proprioception,
    TrueMotion,
)
from uavterrain.sim.vehicle.drive import DT_S, RATE_HZ, PlannedPath, plan_drive
from uavterrain.sim.vehicle.warthog import (
    G_MPS2,
    WARTHOG,
    VehicleMotion,
    Warthog,
    battery_state,
    simulate_vehicle,
)
from uavterrain.sim.world.world import World

IMU_RATE_HZ, BATTERY_RATE_HZ, ODOMETRY_RATE_HZ, RTK_RATE_HZ = 100.0, 10.0, 20.0, 5.0
#: anti-aliasing FIR before the IMU decimation: passes the 1–30 Hz label band flat
ANTIALIAS_TAPS, ANTIALIAS_CUTOFF_HZ = 301, 40.0
#: drivetrain vibration band (Hz) and RMS per axis x, y, z (m/s²) at the reference speed
VIBRATION_BAND_HZ = (10.0, 30.0)
VIBRATION_REF_MPS = 1.5
#: RTK: horizontal 1-σ range per axis (m) in the open, and its growth per unit of leaf-area index
RTK_SIGMA_M = (0.010, 0.016)
RTK_SIGMA_PER_LAI = 0.5
#: radius (m) around the antenna over which vegetation degrades the fix
RTK_CANOPY_RADIUS_M = 1.5


class ProprioceptionError(SimError, ValueError):
    """The drive is too short to measure, or a sensor cannot be simulated on it."""


def simulate_proprioception(world: World, drive: DriveConfig, rng: np.random.Generator,
                            t0_s: float, *, vehicle: Warthog = WARTHOG) -> Proprioception:
    """Plan the drive, integrate the vehicle and record every proprioceptive sensor."""
    footprint_m = float(np.hypot(vehicle.length_m, vehicle.width_m)) / 2
    if drive.margin_m < footprint_m:
        raise ProprioceptionError(f"{world.site}: margin_m={drive.margin_m} lets the robot's "
                                  f"footprint (radius {footprint_m:.2f} m) leave the world")
    plan_rng, body_rng, imu_rng, battery_rng, odom_rng, rtk_rng = rng.spawn(6)
    path = plan_drive(world, drive, plan_rng)
    if len(path) < RATE_HZ / RTK_RATE_HZ + 1:
        raise ProprioceptionError(f"{world.site}: the drive lasts {len(path) * DT_S:.3f} s, too "
                                  f"short for one fix of every sensor")
    motion = simulate_vehicle(world, path, body_rng, vehicle)
    return Proprioception(
        imu=measure_imu(path, motion, imu_rng, t0_s, vehicle),
        battery=measure_battery(path, motion, battery_rng, t0_s, vehicle),
        wheel_odometry=measure_wheel_odometry(path, motion, odom_rng, t0_s, vehicle),
        rtk=measure_rtk(world, path, motion, rtk_rng, t0_s),
        truth=measure_truth(path, motion, t0_s),
    )


def _every(path: PlannedPath, rate_hz: float) -> np.ndarray:
    return np.arange(0, len(path), int(round(RATE_HZ / rate_hz)))


def rotation_matrices(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """(N, 3, 3) body-to-ENU rotations R = Rz(yaw)·Ry(pitch)·Rx(roll)."""
    cr, sr, cp, sp, cy, sy = (np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch),
                              np.cos(yaw), np.sin(yaw))
    return np.stack([
        np.stack([cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr], -1),
        np.stack([sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr], -1),
        np.stack([-sp, cp * sr, cp * cr], -1)], -2)


def quaternion_xyzw(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """(N, 4) unit quaternions (x, y, z, w) of ZYX Euler angles (rad)."""
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    return np.stack([sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
                     cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy], -1)


def _ou(rng: np.random.Generator, n: int, sigma: float, tau_s: float, dt_s: float) -> np.ndarray:
    """Stationary Ornstein–Uhlenbeck samples (n,) with standard deviation ``sigma``."""
    a = np.exp(-dt_s / tau_s)
    w = rng.standard_normal(n) * sigma * np.sqrt(1 - a * a)
    out, _ = signal.lfilter([1.0], [1.0, -a], w, zi=[a * sigma * rng.standard_normal()])
    return out


def antialias_decimate(x: np.ndarray, factor: int) -> np.ndarray:
    """Low-pass (N, C) 1 kHz samples with a zero-phase FIR and keep every ``factor``-th one."""
    taps = signal.firwin(ANTIALIAS_TAPS, ANTIALIAS_CUTOFF_HZ, fs=RATE_HZ)
    half = ANTIALIAS_TAPS // 2
    # edge padding keeps gravity from leaking out of the ends; the front pad puts the centre of
    # the filter of output k on input sample k·factor
    front = int(np.ceil(2 * half / factor)) * factor - half
    padded = np.concatenate([np.repeat(x[:1], front, 0), x, np.repeat(x[-1:], half + factor, 0)])
    y = signal.upfirdn(taps, padded, up=1, down=factor, axis=0)
    start = (front + half) // factor
    return y[start:start + (len(x) + factor - 1) // factor]


def _vibration(path: PlannedPath, rng: np.random.Generator, rms_xyz: np.ndarray,
               vehicle: Warthog) -> np.ndarray:
    """(N, 3) drivetrain vibration at 1 kHz, proportional to the wheels' speed, zero at rest."""
    sos = signal.butter(4, VIBRATION_BAND_HZ, btype="bandpass", fs=RATE_HZ, output="sos")
    noise = signal.sosfilt(sos, rng.standard_normal((len(path) + 2000, 3)), axis=0)[2000:]
    noise /= np.maximum(noise.std(axis=0), 1e-12)
    wheel_speed = np.abs(path.speed) + np.abs(path.yaw_rate) * vehicle.track_m / 2
    return noise * rms_xyz * (wheel_speed / VIBRATION_REF_MPS)[:, None]


def measure_imu(path: PlannedPath, motion: VehicleMotion, rng: np.random.Generator, t0_s: float,
                vehicle: Warthog = WARTHOG) -> ImuSeries:
    """MTi-30 at 100 Hz: specific force and rates in the IMU (= base_link) axes, own attitude."""
    rot = rotation_matrices(motion.roll_rad, motion.pitch_rad, path.yaw)
    lever = np.asarray(vehicle.imu_position_m)
    position = np.column_stack([path.x, path.y, motion.z_m]) + rot @ lever
    accel = np.empty_like(position)
    # the second difference of the integrated positions is the integrator's own acceleration
    accel[1:-1] = (position[2:] - 2 * position[1:-1] + position[:-2]) / DT_S**2
    accel[0], accel[-1] = accel[1], accel[-2]
    accel[:, 2] += G_MPS2
    specific_force = np.einsum("nji,nj->ni", rot, accel)
    vib_rms = np.array([0.5, 0.4, 1.0]) * rng.uniform(0.12, 0.25)
    specific_force += _vibration(path, rng, vib_rms, vehicle)
    sr, cr = np.sin(motion.roll_rad), np.cos(motion.roll_rad)
    sp, cp = np.sin(motion.pitch_rad), np.cos(motion.pitch_rad)
    droll, dpitch, dyaw = motion.roll_rate_radps, motion.pitch_rate_radps, path.yaw_rate
    rates = np.column_stack([droll - dyaw * sp, dpitch * cr + dyaw * sr * cp,
                             -dpitch * sr + dyaw * cr * cp])
    rates += _vibration(path, rng, np.full(3, 0.003), vehicle)
    factor = int(round(RATE_HZ / IMU_RATE_HZ))
    idx = _every(path, IMU_RATE_HZ)
    measured = antialias_decimate(np.hstack([specific_force, rates]), factor)[:len(idx)]
    n = len(idx)
    sigma_a, sigma_g = rng.uniform(0.01, 0.03), rng.uniform(0.002, 0.004)
    acc = measured[:, :3] + rng.normal(0, 0.02, 3) + sigma_a * rng.standard_normal((n, 3))
    gyro = measured[:, 3:] + rng.normal(0, 0.001, 3) + sigma_g * rng.standard_normal((n, 3))
    # the AHRS's attitude: roll/pitch referenced to gravity (small slow errors), yaw drifting
    dt = 1.0 / IMU_RATE_HZ
    t = path.t[idx]
    roll = motion.roll_rad[idx] + rng.normal(0, 0.003) + _ou(rng, n, 0.003, 30.0, dt)
    pitch = motion.pitch_rad[idx] + rng.normal(0, 0.003) + _ou(rng, n, 0.003, 30.0, dt)
    yaw = (path.yaw[idx] + rng.normal(0, 0.1) + rng.normal(0, np.radians(1.0) / 60) * t
           + _ou(rng, n, 0.01, 60.0, dt))
    return ImuSeries(t=t0_s + t, linear_acceleration=acc, angular_velocity=gyro,
                     orientation_xyzw=quaternion_xyzw(roll, pitch, yaw))


def measure_battery(path: PlannedPath, motion: VehicleMotion, rng: np.random.Generator,
                    t0_s: float, vehicle: Warthog = WARTHOG) -> BatterySeries:
    """BMS at 10 Hz: each message averages the current over the 100 ms before its stamp."""
    _, current = battery_state(motion.power_w, vehicle)
    window = int(round(RATE_HZ / BATTERY_RATE_HZ))
    n = (len(path) - 1) // window
    mean_current = current[:n * window].reshape(n, window).mean(axis=1)
    current_meas = mean_current * (1 + rng.normal(0, 0.015, n)) + rng.normal(0, 0.05, n)
    voltage = (vehicle.battery_voc_v - vehicle.battery_resistance_ohm * mean_current
               + rng.normal(0, 0.002 * vehicle.battery_voc_v, n))
    stamps = path.t[np.arange(1, n + 1) * window]
    # sensor_msgs/BatteryState: negative current while discharging
    return BatterySeries(t=t0_s + stamps, voltage_v=voltage, current_a=-current_meas)


def _window_mean(x: np.ndarray, idx: np.ndarray, window: int) -> np.ndarray:
    """Mean of ``x`` over the ``window`` samples ending at each index (fewer at the start)."""
    c = np.concatenate([[0.0], np.cumsum(x)])
    lo = np.maximum(idx + 1 - window, 0)
    return (c[idx + 1] - c[lo]) / (idx + 1 - lo)


def measure_wheel_odometry(path: PlannedPath, motion: VehicleMotion, rng: np.random.Generator,
                           t0_s: float, vehicle: Warthog = WARTHOG) -> OdometrySeries:
    """Skid-steer wheel odometry at 20 Hz (odom -> base_link), integrated from wheel speeds.

    The wheels turn faster than the ground goes by (forward slip, more on soft ground); the
    kinematic yaw rate ``(v_R − v_L)/track`` misjudges the skidding turn by a session factor, and
    unequal slip on the two sides adds a small yaw rate per metre driven.
    """
    slip = rng.uniform(0.005, 0.03) + 0.3 * np.clip(motion.crr - 0.03, 0.0, None)
    yaw_gain = rng.uniform(-0.08, 0.12)
    yaw_per_m = rng.normal(0.0, 0.004)
    speed = path.speed / (1.0 - slip)
    yaw_rate = path.yaw_rate * (1 + yaw_gain) + yaw_per_m * path.speed
    window = int(round(RATE_HZ / ODOMETRY_RATE_HZ))
    # encoder noise: one draw per controller period, only while the wheels turn
    moving = (np.abs(path.speed) + np.abs(path.yaw_rate)) > 1e-3
    periods = len(path) // window + 1
    speed = speed + np.repeat(rng.normal(0, 0.004, periods), window)[:len(path)] * moving
    yaw_rate = yaw_rate + np.repeat(rng.normal(0, 0.004, periods), window)[:len(path)] * moving
    yaw = np.concatenate([[0.0], np.cumsum(yaw_rate[:-1]) * DT_S])
    x = np.concatenate([[0.0], np.cumsum(speed[:-1] * np.cos(yaw[:-1])) * DT_S])
    y = np.concatenate([[0.0], np.cumsum(speed[:-1] * np.sin(yaw[:-1])) * DT_S])
    distance = np.concatenate([[0.0], np.cumsum(np.abs(speed[:-1])) * DT_S])
    idx = _every(path, ODOMETRY_RATE_HZ)
    n = len(idx)
    zeros = np.zeros(n)
    return OdometrySeries(
        t=t0_s + path.t[idx],
        position_m=np.column_stack([x[idx], y[idx], zeros]),
        orientation_xyzw=quaternion_xyzw(zeros, zeros, yaw[idx]),
        linear_velocity=np.column_stack([_window_mean(speed, idx, window), zeros, zeros]),
        angular_velocity=np.column_stack([zeros, zeros, _window_mean(yaw_rate, idx, window)]),
        # the controller's nominal covariance grows with the distance it has integrated
        position_sigma_m=0.01 + 0.02 * distance[idx])


def measure_rtk(world: World, path: PlannedPath, motion: VehicleMotion,
                rng: np.random.Generator, t0_s: float) -> OdometrySeries:
    """RTK fixes of base_link at 5 Hz in the local ENU frame, degraded under vegetation.

    The error is 70 % white and 30 % slowly wandering (multipath, τ = 2 s) in variance; the
    published ``position_sigma_m`` is the true horizontal 1-σ per axis (vertical is 1.8×).
    """
    idx = _every(path, RTK_RATE_HZ)
    n = len(idx)
    px, py = path.x[idx], path.y[idx]
    ring = np.linspace(0, 2 * np.pi, 8, endpoint=False)
    sx = np.concatenate([px[None], px + RTK_CANOPY_RADIUS_M * np.cos(ring)[:, None]])
    sy = np.concatenate([py[None], py + RTK_CANOPY_RADIUS_M * np.sin(ring)[:, None]])
    inside = world.contains(sx, sy)
    sx, sy = np.where(inside, sx, px), np.where(inside, sy, py)
    lai = (world.sample("canopy_height_m", sx, sy)
           * world.sample("leaf_area_density", sx, sy)).mean(axis=0)
    sigma = rng.uniform(*RTK_SIGMA_M) * (1 + RTK_SIGMA_PER_LAI * lai)
    dt = 1.0 / RTK_RATE_HZ
    err = np.stack([np.sqrt(0.7) * rng.standard_normal(n) + _ou(rng, n, np.sqrt(0.3), 2.0, dt)
                    for _ in range(3)], -1) * sigma[:, None] * np.array([1.0, 1.0, 1.8])
    position = np.column_stack([px, py, motion.z_m[idx]]) + err
    yaw = path.yaw[idx] + rng.normal(0, 0.01, n)
    zeros = np.zeros(n)
    velocity = np.column_stack([path.speed[idx] + rng.normal(0, 0.02, n),
                                rng.normal(0, 0.02, n), rng.normal(0, 0.03, n)])
    return OdometrySeries(
        t=t0_s + path.t[idx], position_m=position,
        orientation_xyzw=quaternion_xyzw(zeros, zeros, np.angle(np.exp(1j * yaw))),
        linear_velocity=velocity,
        angular_velocity=np.column_stack([zeros, zeros,
                                          path.yaw_rate[idx] + rng.normal(0, 0.01, n)]),
        position_sigma_m=sigma)


def measure_truth(path: PlannedPath, motion: VehicleMotion, t0_s: float) -> TrueMotion:
    """The true state of base_link at the IMU stamps (yaw wrapped to (−π, π])."""
    idx = _every(path, IMU_RATE_HZ)
    return TrueMotion(
        t=t0_s + path.t[idx], x_m=path.x[idx], y_m=path.y[idx], z_m=motion.z_m[idx],
        roll_rad=motion.roll_rad[idx], pitch_rad=motion.pitch_rad[idx],
        yaw_rad=np.angle(np.exp(1j * path.yaw[idx])), speed_mps=path.speed[idx],
        yaw_rate_radps=path.yaw_rate[idx], segment=path.segment[idx], power_w=motion.power_w[idx])
