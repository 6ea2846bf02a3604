"""The robot's position and speed, from whichever of its sources a bag has.

Every session needs an IMU and one source of position; the rest is optional. Position comes,
in order of preference, from RTK odometry (local ENU, m), from NavSatFix fixes (converted to ENU
at ingest: both are the ``rtk`` table), or, with no GNSS at all, from the wheel odometry's speed
integrated along the IMU's gyro heading: dead reckoning in the odometry frame (it starts at the
origin facing +x, and drifts). Speed and yaw rate come from the wheel odometry, or, without it,
from the position track's speed along the path and the IMU's yaw rate.

The tables written by ingest stay what the bag held (``rtk.parquet``, ``wheel_odom.parquet``
exist only when their topics did); :func:`read_position` and :func:`read_odometry` are the one
place that derives the missing ones, for every stage that reads them, and
:func:`motion_sources` names the choice for the ingest report.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pandas as pd

from uavterrain.ingest.errors import IngestError

POSITION_SOURCES = {"position": "rtk_odometry", "geodetic": "navsatfix"}
DEAD_RECKONING = "wheel_odometry_imu_heading"
WHEEL_ODOMETRY = "wheel_odometry"
TRACK_SPEED = "position_track_imu_yaw_rate"
#: the span of the central difference that turns fixes into speed (5 Hz RTK: ±2–3 fixes)
TRACK_SPEED_SPAN_S = 1.0


def integrate_gyro_heading(t: np.ndarray, wz: np.ndarray) -> np.ndarray:
    """Heading (rad, unwrapped, 0 at the first sample) by trapezoidal integration of ``wz``.

    >>> integrate_gyro_heading(np.array([0.0, 1.0, 2.0]), np.array([0.5, 0.5, 0.5])).tolist()
    [0.0, 0.5, 1.0]
    """
    t, wz = np.asarray(t, np.float64), np.nan_to_num(np.asarray(wz, np.float64))
    return np.concatenate([[0.0], np.cumsum(0.5 * (wz[1:] + wz[:-1]) * np.diff(t))])


def dead_reckon(wheel_odom: pd.DataFrame, imu: pd.DataFrame) -> pd.DataFrame:
    """A position table (``t, x, y, z, sigma_x, sigma_y, sigma_z``) from wheel speed and gyro.

    ``x, y`` (m) are in the odometry frame: origin at the first wheel sample, heading 0 there.
    ``z`` and the sigmas are NaN: dead reckoning states no accuracy.
    """
    odom = wheel_odom[["t", "v"]].dropna().sort_values("t")
    gyro = imu[["t", "wz"]].dropna().sort_values("t")
    if len(odom) < 2 or len(gyro) < 2:
        raise IngestError("dead reckoning needs two or more finite wheel speeds and gyro rates")
    t_imu = gyro["t"].to_numpy(np.float64)
    heading_imu = integrate_gyro_heading(t_imu, gyro["wz"].to_numpy())
    t = odom["t"].to_numpy(np.float64)
    heading = np.interp(t, t_imu, heading_imu)
    heading = heading - heading[0]
    v = odom["v"].to_numpy(np.float64)
    dt = np.diff(t)
    # midpoint rule: speed and heading of each step averaged over its two ends
    vx = 0.5 * (v[1:] * np.cos(heading[1:]) + v[:-1] * np.cos(heading[:-1]))
    vy = 0.5 * (v[1:] * np.sin(heading[1:]) + v[:-1] * np.sin(heading[:-1]))
    x = np.concatenate([[0.0], np.cumsum(vx * dt)])
    y = np.concatenate([[0.0], np.cumsum(vy * dt)])
    nan = np.full(len(t), np.nan)
    return pd.DataFrame({"t": t, "x": x, "y": y, "z": nan, "sigma_x": nan, "sigma_y": nan,
                         "sigma_z": nan})


def track_odometry(position: pd.DataFrame, imu: pd.DataFrame,
                   span_s: float = TRACK_SPEED_SPAN_S) -> pd.DataFrame:
    """A wheel-odometry-like table (``t, v, omega``) from the position track and the gyro.

    ``v`` (m/s) is the speed along the path by a central difference over ``span_s`` (never
    negative: a track cannot tell reversing), ``omega`` the IMU's yaw rate at the fix times.
    """
    track = position[["t", "x", "y"]].dropna().sort_values("t")
    gyro = imu[["t", "wz"]].dropna().sort_values("t")
    if len(track) < 3 or len(gyro) < 2:
        raise IngestError("speed from the position track needs three or more fixes and gyro "
                          "rates")
    t = track["t"].to_numpy(np.float64)
    xy = track[["x", "y"]].to_numpy(np.float64)
    lo = np.clip(t - span_s / 2, t[0], t[-1])
    hi = np.clip(t + span_s / 2, t[0], t[-1])
    dx = np.interp(hi, t, xy[:, 0]) - np.interp(lo, t, xy[:, 0])
    dy = np.interp(hi, t, xy[:, 1]) - np.interp(lo, t, xy[:, 1])
    v = np.hypot(dx, dy) / np.maximum(hi - lo, 1e-9)
    omega = np.interp(t, gyro["t"].to_numpy(np.float64), gyro["wz"].to_numpy(np.float64))
    return pd.DataFrame({"t": t, "v": v, "omega": omega})


def motion_sources(tables: Mapping[str, pd.DataFrame], rtk_kind: str | None) -> dict[str, str]:
    """``{"position": …, "odometry": …}``: which source each stage will read, for the report.

    ``rtk_kind``: ``position`` (RTK odometry) or ``geodetic`` (NavSatFix) when the bag has the
    ``rtk`` role's topic. Neither GNSS nor wheel odometry is an error: no position at all.
    """
    if "rtk" in tables:
        position = POSITION_SOURCES[rtk_kind or "position"]
    elif "wheel_odom" in tables:
        position = DEAD_RECKONING
    else:
        raise IngestError("no source of position: the bag has neither the rtk role's topic "
                          "(RTK odometry or NavSatFix) nor wheel odometry")
    odometry = WHEEL_ODOMETRY if "wheel_odom" in tables else TRACK_SPEED
    return {"position": position, "odometry": odometry}


def _read(folder: Path, name: str, columns: list[str] | None = None) -> pd.DataFrame | None:
    path = folder / f"{name}.parquet"
    return pd.read_parquet(path, columns=columns) if path.is_file() else None


def _session_folder(session: str, interim_dir: Path) -> Path:
    folder = Path(interim_dir) / session
    if not (folder / "imu.parquet").is_file():
        raise IngestError(f"no ingested imu table at {folder / 'imu.parquet'}; run the ingest "
                          "stage", session=session)
    return folder


def read_position(session: str, interim_dir: Path) -> pd.DataFrame:
    """The session's position table: ``rtk.parquet``, else dead reckoning (see module doc)."""
    folder = _session_folder(session, interim_dir)
    rtk = _read(folder, "rtk")
    if rtk is not None:
        return rtk
    wheel = _read(folder, "wheel_odom")
    if wheel is None:
        raise IngestError("no source of position: neither rtk.parquet nor wheel_odom.parquet",
                          session=session, path=folder)
    try:
        return dead_reckon(wheel, _read(folder, "imu"))
    except IngestError as err:
        raise IngestError(str(err), session=session, path=folder) from err


def read_odometry(session: str, interim_dir: Path) -> pd.DataFrame:
    """The session's ``t, v, omega`` (and whatever else wheel_odom holds), or the track's."""
    folder = _session_folder(session, interim_dir)
    wheel = _read(folder, "wheel_odom")
    if wheel is not None:
        return wheel
    try:
        return track_odometry(read_position(session, interim_dir), _read(folder, "imu"))
    except IngestError as err:
        raise IngestError(str(err), session=session, path=folder) from err
