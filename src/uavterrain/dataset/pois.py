"""Points of interest along the robot's path, and the robot's pose at any instant (paper
Sec. III-B).

POIs are sampled every ``spacing_m`` (0.30 m) of travelled distance along the RTK path, the
fixes joined by straight lines (the paper interpolates the pose linearly between fixes), and kept
only where wheel odometry says the robot drives straight:

1. *Straight*: the odometry's forward speed and yaw rate, after a ``smoothing_s`` moving
   average, satisfy ``v > min_speed_mps`` and ``|ω_z| < max_yaw_rate_radps``. Every sample
   within ``guard_s`` of one that does not is dropped as well: a supervisor's course correction
   is a yaw-rate doublet whose rate crosses zero in its middle, where the heading is furthest off,
   and the ends of a turn ramp through small rates. Stretches shorter than ``min_run_s`` go too.
2. *Heading*: one course per straight stretch, the principal axis of its RTK fixes (a 0.3 m step
   between two fixes with 1.5 cm of noise would give ±0.07 rad; the line through a whole run
   gives about a milliradian). A short stretch borrows from its neighbours through the gyro
   (the IMU's integrated z rate), each estimate weighted by its variance, the gyro's drift
   growing with the time between them. Between stretches (turns, corrections, stops) the heading
   is the gyro's, offset to meet the courses of the stretches on both sides.

The POI heading is the direction of travel; :class:`RobotTrack` gives the robot's pose (position
between fixes, heading as above) at camera frame stamps. Times are robot-clock seconds; positions
local ENU metres; headings radians ENU (counter-clockwise from east).

``data/pois.parquet``: ``poi_id`` (``<session>-<k>``, k the POI's index along the session's
path), ``session``, ``terrain`` (session.yaml), ``t``, ``x``, ``y``, ``heading``, and ``run``
(the straight stretch it belongs to), ``s_m`` (travelled distance along the path).

This module knows nothing of the simulator: it reads the ingested tables only.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from scipy import ndimage

from uavterrain.dataset.errors import DatasetError
from uavterrain.ingest.errors import IngestError
from uavterrain.ingest.motion import read_odometry, read_position

POI_COLUMNS = ("poi_id", "session", "terrain", "t", "x", "y", "heading", "run", "s_m")
#: the smallest RTK sigma assumed for a course fit, m (a stated 0 would give infinite weight)
MIN_FIX_SIGMA_M = 0.002


class PoiError(DatasetError, ValueError):
    """The tables cannot give POIs (missing columns, too few fixes, bad parameters)."""


@dataclass(frozen=True)
class PoiConfig:
    """``params.yaml`` ``patches.pois``."""

    spacing_m: float            # travelled distance between POIs
    min_speed_mps: float        # smoothed odometry speed a straight sample must exceed
    max_yaw_rate_radps: float   # smoothed |omega_z| a straight sample must stay below
    smoothing_s: float          # moving average of odometry speed and yaw rate
    guard_s: float              # samples this close to a non-straight one are dropped
    min_run_s: float            # straight stretches shorter than this are dropped
    max_rtk_sigma_m: float      # fixes stating a larger horizontal sigma are not used
    gyro_drift_radps: float     # heading drift assumed for the gyro between stretches

    @classmethod
    def from_params(cls, section: Mapping[str, Any]) -> PoiConfig:
        keys = [f for f in cls.__dataclass_fields__]
        if not isinstance(section, Mapping) or set(section) != set(keys):
            raise PoiError(f"params patches.pois must hold exactly {keys}, got {section!r}")
        values = {}
        for key in keys:
            value = section[key]
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 0:
                raise PoiError(f"params patches.pois.{key} must be a number >= 0, got {value!r}")
            values[key] = float(value)
        if not values["spacing_m"] > 0 or not values["max_yaw_rate_radps"] > 0:
            raise PoiError("params patches.pois: spacing_m and max_yaw_rate_radps must be > 0")
        return cls(**values)


def _columns(table: pd.DataFrame, columns: tuple[str, ...], what: str) -> pd.DataFrame:
    missing = [c for c in columns if c not in table.columns]
    if missing:
        raise PoiError(f"{what} table lacks columns {missing}")
    out = table[list(columns)].astype(np.float64).dropna().sort_values("t")
    out = out[~out["t"].duplicated()]
    if len(out) < 2:
        raise PoiError(f"{what} table has fewer than two rows with finite {list(columns)}")
    return out


def straight_mask(wheel_odom: pd.DataFrame, config: PoiConfig) -> tuple[np.ndarray, np.ndarray]:
    """``(t (N,) s, straight (N,) bool)`` at the wheel-odometry stamps; see the module docstring."""
    odom = _columns(wheel_odom, ("t", "v", "omega"), "wheel_odom")
    t = odom["t"].to_numpy()
    dt = float(np.median(np.diff(t)))
    window = max(1, round(config.smoothing_s / dt))
    v = ndimage.uniform_filter1d(odom["v"].to_numpy(), window, mode="nearest")
    w = ndimage.uniform_filter1d(odom["omega"].to_numpy(), window, mode="nearest")
    ok = (v > config.min_speed_mps) & (np.abs(w) < config.max_yaw_rate_radps)
    # a gap in the stream is not evidence of straight driving
    ok[1:] &= np.diff(t) < 5 * dt
    guard = round(config.guard_s / dt)
    if guard:
        ok &= ~ndimage.binary_dilation(~ok, iterations=guard)
    for a, b in _runs(ok):
        if t[b] - t[a] < config.min_run_s:
            ok[a:b + 1] = False
    return t, ok


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """``(first, last)`` indices of each run of True in ``mask``."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1))


def straight_intervals(wheel_odom: pd.DataFrame, config: PoiConfig) -> np.ndarray:
    """(K, 2) ``[t_start, t_end]`` s of the straight stretches, in time order."""
    t, ok = straight_mask(wheel_odom, config)
    return np.array([[t[a], t[b]] for a, b in _runs(ok)], dtype=np.float64).reshape(-1, 2)


def gyro_yaw(imu: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """``(t (N,), yaw (N,))``: the integral of the IMU's z rate (rad, arbitrary origin)."""
    table = _columns(imu, ("t", "wz"), "imu")
    t, w = table["t"].to_numpy(), table["wz"].to_numpy()
    return t, np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * np.diff(t))])


def _wrap(angle: np.ndarray) -> np.ndarray:
    return np.angle(np.exp(1j * np.asarray(angle, dtype=np.float64)))


def fit_course(xy_m: np.ndarray, sigma_m: float) -> tuple[float, float]:
    """Course (rad) of (N, 2) points along one straight line, and its standard error (rad).

    The principal axis (total least squares), signed by the travel from first to last point.
    The error is the slope error of a line fit, ``σ·sqrt(12/N)/L``, with σ the larger of the
    stated fix sigma and the points' own scatter about the line.
    """
    p = np.asarray(xy_m, dtype=np.float64)
    centred = p - p.mean(axis=0)
    _, singular, vt = np.linalg.svd(centred, full_matrices=False)
    axis = vt[0]
    if np.dot(p[-1] - p[0], axis) < 0:
        axis = -axis
    length = float(np.ptp(centred @ axis))
    scatter = float(singular[1] / np.sqrt(max(len(p) - 2, 1))) if len(singular) > 1 else 0.0
    sigma = max(sigma_m, scatter, MIN_FIX_SIGMA_M)
    return float(np.arctan2(axis[1], axis[0])), sigma * np.sqrt(12.0 / len(p)) / max(length, 1e-3)


@dataclass(frozen=True)
class RobotTrack:
    """The robot's planar pose over a session, from RTK fixes, straight stretches and the gyro."""

    rtk_t: np.ndarray         # (M,) s, fixes used
    rtk_xy: np.ndarray        # (M, 2) m ENU
    intervals: np.ndarray     # (K, 2) s, straight stretches
    course: np.ndarray        # (K,) rad, heading of each stretch (combined estimate)
    course_sigma: np.ndarray  # (K,) rad, its standard error
    gyro_t: np.ndarray        # (N,) s
    gyro_yaw: np.ndarray      # (N,) rad, integrated z rate

    @property
    def span(self) -> tuple[float, float]:
        return float(self.rtk_t[0]), float(self.rtk_t[-1])

    def position_at(self, t: np.ndarray) -> np.ndarray:
        """(N, 2) m: the fixes interpolated linearly at robot-clock times ``t`` (N,).

        NaN outside the fixes' span: a pose is never extrapolated.
        """
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        inside = (t >= self.rtk_t[0]) & (t <= self.rtk_t[-1])
        xy = np.column_stack([np.interp(t, self.rtk_t, self.rtk_xy[:, k]) for k in range(2)])
        xy[~inside] = np.nan
        return xy

    def is_straight(self, t: float) -> bool:
        """Whether robot-clock time ``t`` (s) lies inside a straight stretch."""
        k = int(np.searchsorted(self.intervals[:, 0], t, side="right")) - 1
        return bool(k >= 0 and t <= self.intervals[k, 1])

    def heading_at(self, t: np.ndarray) -> np.ndarray:
        """(N,) rad in (−π, π]: the course inside a stretch, the bridged gyro between."""
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        g = np.interp(t, self.gyro_t, self.gyro_yaw)
        if len(self.course) == 0:
            return np.full(len(t), np.nan)
        # offsets gyro -> course at each stretch's ends, unwrapped so a bridge never spins
        t_knots = self.intervals.ravel()
        g_knots = np.interp(t_knots, self.gyro_t, self.gyro_yaw)
        offsets = np.unwrap(np.repeat(self.course, 2) - g_knots)
        heading = g + np.interp(t, t_knots, offsets)
        k = np.searchsorted(self.intervals[:, 0], t, side="right") - 1
        within = (k >= 0) & (t <= self.intervals[np.maximum(k, 0), 1])
        heading[within] = self.course[k[within]]
        return _wrap(heading)


def build_robot_track(rtk: pd.DataFrame, wheel_odom: pd.DataFrame, imu: pd.DataFrame,
                      config: PoiConfig) -> RobotTrack:
    """A session's :class:`RobotTrack` from its ingested ``rtk``, ``wheel_odom``, ``imu`` tables."""
    stated = {"sigma_x", "sigma_y"} <= set(rtk.columns)
    table = rtk if stated else rtk.assign(sigma_x=0.0, sigma_y=0.0)
    fixes = _columns(table.fillna({"sigma_x": 0.0, "sigma_y": 0.0}),
                     ("t", "x", "y", "sigma_x", "sigma_y"), "rtk")
    # the stated per-axis sigma; fixes degraded beyond the limit would bend the path
    sigma = np.hypot(fixes["sigma_x"], fixes["sigma_y"]).to_numpy() / np.sqrt(2)
    good = sigma <= config.max_rtk_sigma_m
    if good.sum() < 2:
        raise PoiError(f"fewer than two RTK fixes state a sigma <= {config.max_rtk_sigma_m} m "
                       f"(of {len(fixes)})")
    t_fix, xy, sigma = fixes["t"].to_numpy()[good], fixes[["x", "y"]].to_numpy()[good], sigma[good]
    intervals = straight_intervals(wheel_odom, config)
    gyro_t, yaw = gyro_yaw(imu)
    courses, sigmas, kept = [], [], []
    for k, (a, b) in enumerate(intervals):
        inside = (t_fix >= a) & (t_fix <= b)
        if inside.sum() >= 3:
            course, se = fit_course(xy[inside], float(np.median(sigma[inside])))
            courses.append(course), sigmas.append(se), kept.append(k)
    intervals = intervals[kept]
    course, course_sigma = _combine_courses(intervals, np.array(courses), np.array(sigmas),
                                            gyro_t, yaw, config.gyro_drift_radps)
    return RobotTrack(t_fix, xy, intervals, course, course_sigma, gyro_t, yaw)


def _combine_courses(intervals: np.ndarray, course: np.ndarray, sigma: np.ndarray,
                     gyro_t: np.ndarray, gyro: np.ndarray,
                     drift_radps: float) -> tuple[np.ndarray, np.ndarray]:
    """Each stretch's course as the variance-weighted mean of its own fit and every other
    stretch's, carried over by the gyro's heading change (variance + (drift·Δt)²)."""
    if len(course) == 0:
        return course, sigma
    mid = intervals.mean(axis=1)
    g = np.array([np.mean(np.interp(np.linspace(a, b, 16), gyro_t, gyro)) for a, b in intervals])
    dt = np.abs(mid[:, None] - mid[None, :])
    var = sigma[None, :] ** 2 + (drift_radps * dt) ** 2          # [i, j]: j's estimate at i
    predicted = course[None, :] + (g[:, None] - g[None, :])
    weight = 1.0 / var
    # average on the circle around each stretch's own fit
    residual = _wrap(predicted - course[:, None])
    combined = course + np.sum(weight * residual, axis=1) / np.sum(weight, axis=1)
    return _wrap(combined), 1.0 / np.sqrt(np.sum(weight, axis=1))


def sample_pois(track: RobotTrack, spacing_m: float) -> pd.DataFrame:
    """POIs every ``spacing_m`` of travelled distance, kept inside the straight stretches.

    Returns columns ``k`` (index along the path), ``t``, ``x``, ``y``, ``heading``, ``run``,
    ``s_m``. The distance runs along the polyline through the fixes.
    """
    step = np.hypot(*np.diff(track.rtk_xy, axis=0).T)
    moved = np.concatenate([[True], step > 0])
    s = np.concatenate([[0.0], np.cumsum(step)])[moved]
    t_fix, xy = track.rtk_t[moved], track.rtk_xy[moved]
    k = np.arange(int(np.floor(s[-1] / spacing_m)) + 1)
    s_k = k * spacing_m
    t_k = np.interp(s_k, s, t_fix)
    run = np.searchsorted(track.intervals[:, 0], t_k, side="right") - 1 \
        if len(track.intervals) else np.full(len(k), -1)
    keep = (run >= 0) & (t_k <= track.intervals[np.maximum(run, 0), 1]) if len(track.intervals) \
        else np.zeros(len(k), bool)
    k, s_k, t_k, run = k[keep], s_k[keep], t_k[keep], run[keep]
    return pd.DataFrame({"k": k, "t": t_k, "x": np.interp(s_k, s, xy[:, 0]),
                         "y": np.interp(s_k, s, xy[:, 1]), "heading": track.course[run],
                         "run": run, "s_m": s_k})


def make_pois(session: str, terrain: str, track: RobotTrack, config: PoiConfig) -> pd.DataFrame:
    """One session's POI table with the columns of :data:`POI_COLUMNS`."""
    pois = sample_pois(track, config.spacing_m)
    width = max(5, len(str(int(pois["k"].max())))) if len(pois) else 5
    pois.insert(0, "poi_id", [f"{session}-{k:0{width}d}" for k in pois["k"]])
    pois.insert(1, "session", session)
    pois.insert(2, "terrain", terrain)
    return pois.drop(columns="k")[list(POI_COLUMNS)].reset_index(drop=True)


def read_session_track(session: str, interim_dir: Path, config: PoiConfig) -> RobotTrack:
    """:func:`build_robot_track` of a session's ingested tables under ``interim_dir``.

    Position and odometry come from whichever sources the bag had
    (:mod:`uavterrain.ingest.motion`): RTK or NavSatFix, else dead reckoning; wheel odometry,
    else the position track's speed and the gyro's yaw rate.
    """
    imu_path = Path(interim_dir) / session / "imu.parquet"
    if not imu_path.is_file():
        raise PoiError(f"session {session}: no imu table at {imu_path}; run the ingest stage")
    try:
        position = read_position(session, interim_dir)
        odometry = read_odometry(session, interim_dir)
    except IngestError as err:
        raise PoiError(str(err)) from err
    try:
        return build_robot_track(position, odometry, pd.read_parquet(imu_path), config)
    except PoiError as err:
        raise PoiError(f"session {session}: {err}") from err
