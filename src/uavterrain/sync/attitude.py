"""The robot's roll and pitch over time, from its IMU, with a Madgwick filter (paper Sec. III-B).

The ground-camera patches are projected onto the ground under the *locally flat ground*
assumption: the ground around the robot is the horizontal plane through base_link, so the
rotation from the robot to that ground frame, ``^G R_T(t) = Ry(pitch) · Rx(roll)``, needs only
roll and pitch (yaw does not change how the plane looks from the robot). They come from the IMU's
gyroscope and accelerometer, fused by ``ahrs.filters.Madgwick`` (IMU form, no magnetometer) at the
IMU's rate; the filter starts from the gravity direction averaged over the first accelerometer
samples (the robot waits at rest before it drives), and its accelerometer input is low-passed
first (zero-phase, ``accel_lowpass_hz``): vibration, not tilt, is what it holds above a few Hz.
The MTi's own orientation field is not used: the pipeline makes its own estimate, as the paper
did.

An accelerometer reads gravity *plus* the body's own acceleration: braking at 0.6 m/s² looks like
3.5° of pitch to a filter that takes it for gravity. With ``compensate_acceleration`` the drive's
accelerations are subtracted before the filter: forward (dv/dt of wheel odometry), centripetal
(v·ω_z) and, for an IMU mounted off base_link, the spot turns' lever-arm terms (the paper does not
say it did any of this; on the simulated drives it cuts the pitch error about three times). Wheel
slip makes this approximate, which is why the filter still weighs it by β.

Output: ``data/attitude/<session>.parquet`` with columns ``t`` (s, robot clock, the IMU stamps),
``roll_rad``, ``pitch_rad``. docs/design.md names ``data/interim/<session>/attitude.parquet``, but
``data/interim`` is the ingest stage's DVC output and DVC forbids overlapping outputs, so the sync
stage owns ``data/attitude/`` instead.

This module knows nothing of the simulator: it reads only the ingested IMU tables.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from ahrs.filters import Madgwick
from scipy import ndimage, signal

from uavterrain.core import paths
from uavterrain.core.geometry import rotation_from_rpy
from uavterrain.core.params import ParamsError, read_number, require_keys
from uavterrain.core.robot import RobotConfig
from uavterrain.ingest.errors import IngestError
from uavterrain.ingest.motion import read_odometry
from uavterrain.sync.errors import SyncError

ATTITUDE_COLUMNS = ("t", "roll_rad", "pitch_rad")
IMU_COLUMNS = ("t", "ax", "ay", "az", "wx", "wy", "wz")
ODOM_COLUMNS = ("t", "v")
#: a stamp interval longer than this many median intervals is a gap: the filter does not
#: integrate the gyroscope across it (one sample's rate over seconds would be fiction)
GAP_FACTOR = 5.0


class AttitudeError(SyncError, ValueError):
    """The IMU table cannot give an attitude (missing columns, too short, bad parameters)."""


@dataclass(frozen=True)
class AttitudeConfig:
    """``params.yaml`` ``sync.attitude``."""

    madgwick_gain: float            # β of the Madgwick filter, rad/s (its assumed gyro error)
    init_window_s: float            # the first accelerometer samples averaged for the start
    accel_lowpass_hz: float = 1.0   # zero-phase low-pass of the accelerometer (0: none)
    compensate_acceleration: bool = True  # subtract the drive's accelerations first
    odom_smoothing_s: float = 0.25  # moving average of odometry speed and gyro z rate
    imu_position_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  # IMU in base_link (URDF)

    @classmethod
    def from_params(cls, section: Mapping[str, Any], robot: Mapping[str, Any]) -> AttitudeConfig:
        """``section``: params ``sync.attitude``; ``robot``: params ``robot`` (the IMU's place)."""
        where = "sync.attitude"
        require_keys(section, ("madgwick_gain", "init_window_s", "accel_lowpass_hz",
                               "compensate_acceleration", "odom_smoothing_s"), where, AttitudeError)
        if not isinstance(section["compensate_acceleration"], bool):
            raise AttitudeError(f"params {where}.compensate_acceleration must be true or false, "
                                f"got {section['compensate_acceleration']!r}")
        try:
            imu_position_m = RobotConfig.from_params(robot).imu_position_m
        except ParamsError as err:
            raise AttitudeError(str(err)) from err
        return cls(read_number(section, "madgwick_gain", where, error=AttitudeError),
                   read_number(section, "init_window_s", where, error=AttitudeError),
                   read_number(section, "accel_lowpass_hz", where, strict_low=False,
                               error=AttitudeError),
                   section["compensate_acceleration"],
                   read_number(section, "odom_smoothing_s", where, error=AttitudeError),
                   imu_position_m)


def quaternion_from_gravity(acc_mps2: np.ndarray) -> np.ndarray:
    """(4,) ``[w, x, y, z]``: the attitude (yaw 0) whose gravity is the mean of ``acc_mps2`` (N, 3).

    >>> np.round(quaternion_from_gravity(np.array([[0.0, 0.0, 9.81]])), 6).tolist() == [1, 0, 0, 0]
    True
    """
    roll, pitch = roll_pitch_from_gravity(np.mean(np.atleast_2d(acc_mps2), axis=0))
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    # Rz(0)·Ry(pitch)·Rx(roll) as a quaternion
    return np.array([cr * cp, sr * cp, cr * sp, -sr * sp])


def roll_pitch_from_gravity(up: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Roll and pitch (rad) of a body whose upward gravity reaction in body axes is ``up`` (..., 3).

    ``up`` is what a level accelerometer at rest reads (+z), or the third row of ``R_world_body``.
    """
    up = np.asarray(up, dtype=np.float64)
    return (np.arctan2(up[..., 1], up[..., 2]),
            np.arctan2(-up[..., 0], np.hypot(up[..., 1], up[..., 2])))


def roll_pitch_from_quaternions(q_wxyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Roll and pitch (rad, (N,)) of ``R_world_body`` quaternions (N, 4) ``[w, x, y, z]``."""
    w, x, y, z = np.asarray(q_wxyz, dtype=np.float64).T
    up = np.stack([2 * (x * z - w * y), 2 * (w * x + y * z), 1 - 2 * (x * x + y * y)], axis=-1)
    return roll_pitch_from_gravity(up)


def estimate_attitude(t_s: np.ndarray, acc_mps2: np.ndarray, gyr_radps: np.ndarray,
                      config: AttitudeConfig) -> pd.DataFrame:
    """Madgwick roll and pitch at every IMU sample.

    ``t_s`` (N,) robot-clock stamps, ``acc_mps2`` (N, 3) specific force (+9.81 on z when level),
    ``gyr_radps`` (N, 3) body rates. Returns a frame with :data:`ATTITUDE_COLUMNS` (N rows).
    Each step uses its own stamp interval; across a gap (> ``GAP_FACTOR`` × the median interval)
    the gyroscope is not integrated.
    """
    t = np.asarray(t_s, dtype=np.float64)
    acc = np.asarray(acc_mps2, dtype=np.float64)
    gyr = np.asarray(gyr_radps, dtype=np.float64)
    n = len(t)
    if acc.shape != (n, 3) or gyr.shape != (n, 3):
        raise AttitudeError(f"IMU arrays disagree: t {t.shape}, acc {acc.shape}, gyr {gyr.shape}")
    if n < 2:
        raise AttitudeError(f"the IMU table has {n} samples; an attitude needs at least 2")
    dt = np.diff(t)
    if not np.all(dt > 0):
        raise AttitudeError("IMU stamps are not strictly increasing")
    if not (np.isfinite(acc).all() and np.isfinite(gyr).all()):
        raise AttitudeError("the IMU table holds NaN or infinite samples")
    median_dt = float(np.median(dt))
    if config.accel_lowpass_hz and config.accel_lowpass_hz < 0.5 / median_dt and n > 12:
        # drivetrain vibration (10–30 Hz) randomises the direction of Madgwick's normalised
        # gradient step, so while cruising the gyro's bias outruns the correction; gravity only
        # matters at low frequency, where the gyro is weakest. Zero-phase: no lag.
        acc = signal.filtfilt(*signal.butter(2, config.accel_lowpass_hz, fs=1.0 / median_dt),
                              acc, axis=0)
    init = t < t[0] + config.init_window_s
    q0 = quaternion_from_gravity(acc[init] if init.sum() >= 1 else acc[:1])
    madgwick = Madgwick(frequency=1.0 / median_dt, gain=config.madgwick_gain, q0=q0)
    steps = np.where(dt > GAP_FACTOR * median_dt, 0.0, dt)
    q = np.empty((n, 4))
    q[0] = q0
    for k in range(1, n):
        q[k] = madgwick.updateIMU(q[k - 1], gyr[k], acc[k], dt=steps[k - 1]) if steps[k - 1] \
            else q[k - 1]
    roll, pitch = roll_pitch_from_quaternions(q)
    return pd.DataFrame({"t": t, "roll_rad": roll, "pitch_rad": pitch})


def rotation_ground_robot(roll_rad: np.ndarray, pitch_rad: np.ndarray) -> np.ndarray:
    """(N, 3, 3) ``^G R_T``: base_link axes into the level ground frame of the same heading.

    Under the locally flat ground assumption the ground is the horizontal plane through base_link;
    a point ``p_T`` in base_link is ``^G R_T @ p_T`` in that frame (z up, x along the heading).
    """
    roll = np.atleast_1d(np.asarray(roll_rad, dtype=np.float64))
    pitch = np.atleast_1d(np.asarray(pitch_rad, dtype=np.float64))
    return np.stack([rotation_from_rpy(r, p, 0.0) for r, p in zip(roll, pitch)])


def kinematic_acceleration(t_s: np.ndarray, wz_radps: np.ndarray, odom_t_s: np.ndarray,
                           speed_mps: np.ndarray, smoothing_s: float,
                           imu_position_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
                           ) -> np.ndarray:
    """(N, 3) acceleration of the IMU (m/s², base_link axes) from the drive, at ``t_s`` (N,).

    base_link's own: forward the derivative of the odometry speed (after a ``smoothing_s``
    moving average: it is noisy and slips), left the centripetal ``v · ω_z``. At an IMU mounted
    ``imu_position_m`` = r from base_link, a spot turn adds ``ω̇ × r + ω × (ω × r)`` about z
    (0.1 m/s², 0.6° of false pitch, at 0.6 rad/s and 0.3 m). ``ω_z`` is the gyro's
    ``wz_radps`` (N,), better than skidding wheels. Vertical: 0 (heave is the ground's).
    Odometry series are (M,) at their own stamps ``odom_t_s``.
    """
    t_o = np.asarray(odom_t_s, dtype=np.float64)
    v = np.asarray(speed_mps, dtype=np.float64)
    t = np.asarray(t_s, dtype=np.float64)
    if len(t_o) < 3 or not np.all(np.diff(t_o) > 0):
        raise AttitudeError("wheel odometry needs at least 3 strictly increasing stamps")
    if len(t) < 3:
        raise AttitudeError("the IMU series needs at least 3 samples")

    def smooth(x: np.ndarray, stamps: np.ndarray) -> np.ndarray:
        window = max(1, int(round(smoothing_s / float(np.median(np.diff(stamps))))))
        return ndimage.uniform_filter1d(x, window, mode="nearest")

    v_smooth = smooth(v, t_o)
    speed = np.interp(t, t_o, v_smooth)
    forward = np.interp(t, t_o, np.gradient(v_smooth, t_o))
    w = smooth(np.asarray(wz_radps, dtype=np.float64), t)
    w_dot = np.gradient(w, t)
    rx, ry, _ = imu_position_m
    return np.column_stack([forward - w_dot * ry - w**2 * rx,
                            speed * w + w_dot * rx - w**2 * ry, np.zeros(len(t))])


def attitude_of_tables(imu: pd.DataFrame, config: AttitudeConfig,
                       wheel_odom: pd.DataFrame | None = None, session: str = "?") -> pd.DataFrame:
    """:func:`estimate_attitude` of an ingested ``imu`` table (``wheel_odom``: to compensate)."""
    missing = [c for c in IMU_COLUMNS if c not in imu.columns]
    if missing:
        raise AttitudeError(f"session {session}: imu table lacks columns {missing}")
    t = imu["t"].to_numpy()
    acc = imu[["ax", "ay", "az"]].to_numpy(dtype=np.float64)
    try:
        if config.compensate_acceleration:
            if wheel_odom is None or any(c not in wheel_odom.columns for c in ODOM_COLUMNS):
                raise AttitudeError(f"compensate_acceleration needs a wheel_odom table with "
                                    f"columns {list(ODOM_COLUMNS)}")
            acc = acc - kinematic_acceleration(t, imu["wz"].to_numpy(), wheel_odom["t"].to_numpy(),
                                               wheel_odom["v"].to_numpy(), config.odom_smoothing_s,
                                               config.imu_position_m)
        return estimate_attitude(t, acc, imu[["wx", "wy", "wz"]].to_numpy(), config)
    except AttitudeError as err:
        raise AttitudeError(f"session {session}: {err}") from err


def attitude_path(session: str, attitude_dir: Path | None = None) -> Path:
    folder = Path(attitude_dir) if attitude_dir is not None else paths.data_dir() / "attitude"
    return folder / f"{session}.parquet"


def interim_sessions(interim_dir: Path | None = None) -> list[str]:
    """Sessions ingested into ``data/interim`` (folders holding ``imu.parquet``), by name."""
    folder = Path(interim_dir) if interim_dir is not None else paths.data_dir() / "interim"
    if not folder.is_dir():
        raise AttitudeError(f"no ingested data at {folder}; run the ingest stage")
    return sorted(p.name for p in folder.iterdir()
                  if p.is_dir() and not p.name.startswith(".") and (p / "imu.parquet").is_file())


def write_attitudes(section: Mapping[str, Any], robot: Mapping[str, Any], *,
                    interim_dir: Path | None = None,
                    attitude_dir: Path | None = None) -> dict[str, Path]:
    """The attitude of every ingested session into ``data/attitude/<session>.parquet``.

    ``section`` is params ``sync.attitude``, ``robot`` params ``robot``. Returns session ->
    written file.
    """
    config = AttitudeConfig.from_params(section, robot)
    interim = Path(interim_dir) if interim_dir is not None else paths.data_dir() / "interim"
    sessions = interim_sessions(interim)
    if not sessions:
        raise AttitudeError(f"no session in {interim} has an imu table")
    written = {}
    for session in sessions:
        imu = pd.read_parquet(interim / session / "imu.parquet")
        try:  # wheel odometry, else the position track's speed (uavterrain.ingest.motion)
            odom = read_odometry(session, interim)
        except IngestError as err:
            raise AttitudeError(str(err)) from err
        target = attitude_path(session, attitude_dir)
        target.parent.mkdir(parents=True, exist_ok=True)
        attitude_of_tables(imu, config, odom, session).to_parquet(target, index=False)
        written[session] = target
    return written


def read_attitude(session: str, attitude_dir: Path | None = None) -> pd.DataFrame:
    """One session's ``(t, roll_rad, pitch_rad)`` table written by the sync stage."""
    path = attitude_path(session, attitude_dir)
    if not path.is_file():
        raise AttitudeError(f"session {session}: no attitude at {path}; run the sync stage")
    return pd.read_parquet(path)
