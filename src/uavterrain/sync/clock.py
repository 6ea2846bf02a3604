"""The drone clock's offset to the robot clock, from the marker track and the robot's motion."""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass

import numpy as np
from scipy import optimize

from uavterrain.sync.config import SyncConfig
from uavterrain.sync.errors import SyncError
from uavterrain.sync.registration import MarkerTrack, fit_similarity

#: offsets closer than this to the best one belong to its basin, not to a rival minimum
BASIN_S = 3.0


#: fewest frames of a piece of track that gets its own similarity
MIN_PIECE_FRAMES = 4


#: a residual beyond this many times the median residual is a gross error (false detection,
#: slipped registration), not noise
OUTLIER_FACTOR = 6.0


#: times the fine search may follow a minimum past its bracket
MAX_RECENTRE = 5


#: residual scales assumed before a fit measures them, and the least they may become
PRIOR_SIGMA = {"track": 0.05, "heading": math.radians(1.5)}


SIGMA_FLOOR = {"track": 0.01, "heading": math.radians(0.3)}


#: the coarse search fits at most this many frames per candidate (evenly spread)
COARSE_MAX_FRAMES = 400


def yaw_from_gyro(t_s: np.ndarray, wz_radps: np.ndarray) -> np.ndarray:
    """(N,) rad: the robot's heading change since ``t_s[0]``, the integral of the z rate.

    The gyro's bias makes it drift slowly (~0.1 rad in 100 s); each piece of track gets its own
    constant, which absorbs that.
    """
    t, w = np.asarray(t_s, np.float64), np.asarray(wz_radps, np.float64)
    return np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * np.diff(t))])


@dataclass(frozen=True)
class RobotMotion:
    """What the drone's track is aligned with, in the robot clock."""

    rtk_t: np.ndarray     # (M,) s
    rtk_xy: np.ndarray    # (M, 2) ENU m
    yaw_t: np.ndarray     # (K,) s, IMU stamps
    yaw_rad: np.ndarray   # (K,) heading change integrated from the gyro


@dataclass
class ChannelFit:
    """One kind of evidence aligned at one offset: ``track`` (m) or ``heading`` (rad)."""

    name: str
    rows: np.ndarray        # (n,) frames used
    residual: np.ndarray    # (n, 2) m or (n, 1) rad
    model: np.ndarray       # (n, 2) track mapped into ENU, or (n, 1) heading + piece constant
    scale: float = math.nan  # track: fitted similarity scale (1: the marker's metres are right)
    pieces: int = 0

    @property
    def rms(self) -> float:
        return float(np.sqrt(np.mean(np.sum(self.residual**2, axis=1)))) if len(self.rows) \
            else math.inf

    @property
    def sse(self) -> float:
        return float(np.sum(self.residual**2))


def track_pieces(track: MarkerTrack, window_s: float) -> np.ndarray:
    """(N,) piece id of each frame: its registration segment cut into windows of ~``window_s``.

    Each piece gets its own similarity (and heading constant), which absorbs what builds up
    slowly: registration drift, the scale changing with the ground height under a monocular
    camera, the drone's yaw drift, the gyro's bias.
    """
    t = track.t_drone - track.t_drone[0]
    span = max(float(t[-1]), 1e-9)
    count = max(1, int(round(span / window_s)))
    window = np.minimum((t / span * count).astype(int), count - 1)
    return track.segment * count + window


def _piece_groups(pieces: np.ndarray) -> Iterator[np.ndarray]:
    for p in np.unique(pieces):
        part = pieces == p
        if part.sum() >= MIN_PIECE_FRAMES:
            yield part  # fewer frames fit a piece's own model too easily: they only hide misfit


def fit_track(offset_s: float, track: MarkerTrack, motion: RobotMotion, rows: np.ndarray,
              pieces: np.ndarray) -> ChannelFit:
    """Marker track at ``t_drone + offset_s`` onto the RTK track, one similarity per piece."""
    t = track.t_drone[rows] + offset_s
    z_rtk = (np.interp(t, motion.rtk_t, motion.rtk_xy[:, 0])
             + 1j * np.interp(t, motion.rtk_t, motion.rtk_xy[:, 1]))
    z = track.xy_m[rows, 0] + 1j * track.xy_m[rows, 1]
    model = np.full(len(rows), np.nan + 0j)
    scales = []
    for part in _piece_groups(pieces[rows]):
        a, b = fit_similarity(z[part], z_rtk[part])
        model[part] = a * z[part] + b
        if np.std(z_rtk[part]) > 1.0:
            scales.append(abs(a))  # a piece where the robot stands still says nothing of scale
    keep = np.isfinite(model)
    res = z_rtk[keep] - model[keep]
    return ChannelFit("track", rows[keep], np.column_stack([res.real, res.imag]),
                      np.column_stack([model[keep].real, model[keep].imag]),
                      float(np.median(scales)) if scales else math.nan,
                      len(np.unique(pieces[rows[keep]])))


def fit_heading(offset_s: float, track: MarkerTrack, motion: RobotMotion, rows: np.ndarray,
                pieces: np.ndarray) -> ChannelFit:
    """Marker angle against the gyro heading at ``t_drone + offset_s``, a constant per piece."""
    gap = track.angle_rad[rows] - np.interp(track.t_drone[rows] + offset_s, motion.yaw_t,
                                            motion.yaw_rad)
    res = np.full(len(rows), np.nan)
    for part in _piece_groups(pieces[rows]):
        res[part] = np.angle(np.exp(1j * (gap[part] - np.angle(np.exp(1j * gap[part]).sum()))))
    keep = np.isfinite(res)
    return ChannelFit("heading", rows[keep], res[keep, None],
                      (track.angle_rad[rows] - res)[keep, None], pieces=len(
                          np.unique(pieces[rows[keep]])))


CHANNELS = {"track": fit_track, "heading": fit_heading}


def moving_frames(track: MarkerTrack, min_speed_mps: float) -> np.ndarray:
    """(N,) bool: located frames whose marker moves faster than ``min_speed_mps`` over ≥ 1 s.

    A span of at least a second keeps detection jitter at high frame rates from looking like
    motion.
    """
    moving = np.zeros(track.frames_total, bool)
    located = np.isfinite(track.xy_m[:, 0])
    for s in np.unique(track.segment[located]):
        rows = np.flatnonzero(located & (track.segment == s))
        t, xy = track.t_drone[rows], track.xy_m[rows]
        ahead = np.searchsorted(t, t + 1.0 - 1e-9)
        has = ahead < len(rows)
        speed = np.zeros(len(rows))
        speed[has] = (np.linalg.norm(xy[ahead[has]] - xy[has], axis=1)
                      / (t[ahead[has]] - t[has]))
        fast = speed > min_speed_mps
        moving[rows[fast]] = True  # a step is motion for both of its ends
        moving[rows[ahead[has & fast]]] = True
    return moving


def _channel_rows(name: str, track: MarkerTrack, motion: RobotMotion, offset: float,
                  margin: float = 0.0) -> np.ndarray:
    t = track.t_drone + offset
    span = motion.rtk_t if name == "track" else motion.yaw_t
    usable = np.isfinite(track.xy_m[:, 0]) if name == "track" else track.detected
    return np.flatnonzero(usable & (t >= span[0] + margin) & (t <= span[-1] - margin))


@dataclass
class OffsetEstimate:
    offset_s: float             # t_robot = t_drone + offset_s
    stderr_s: float             # from the cost curvature, inflated for correlated residuals
    channels: dict[str, ChannelFit]
    sigma: dict[str, float]     # residual scale of each channel used (m, rad)
    alone_s: dict[str, tuple[float, float]]  # each channel's own (offset, stderr)
    dropped: dict[str, str]     # channel -> why it was left out
    outliers: int               # frames dropped as outliers before the final fit
    ambiguity: float            # best coarse cost / best outside the minimum's basin
    grid_s: np.ndarray          # (G,) coarse candidate offsets
    grid_cost: np.ndarray       # (G,) their normalised RMS (NaN: not a valid candidate)
    pieces: np.ndarray          # (N,) piece of each frame in the fine fit

    @property
    def frames_used(self) -> int:
        return len(set().union(*(set(c.rows.tolist()) for c in self.channels.values())))

    @property
    def residual_m(self) -> float:
        return self.channels["track"].rms if "track" in self.channels else math.nan


class _Objective:
    """Σ over channels of SSE / σ², at fixed frames per channel."""

    def __init__(self, track: MarkerTrack, motion: RobotMotion, pieces: np.ndarray,
                 rows: Mapping[str, np.ndarray], sigma: Mapping[str, float]) -> None:
        self.track, self.motion, self.pieces = track, motion, pieces
        self.rows, self.sigma = dict(rows), dict(sigma)

    def fits(self, offset: float) -> dict[str, ChannelFit]:
        return {c: CHANNELS[c](offset, self.track, self.motion, r, self.pieces)
                for c, r in self.rows.items()}

    def __call__(self, offset: float) -> float:
        return sum(f.sse / self.sigma[c] ** 2 for c, f in self.fits(offset).items())

    def minimise(self, centre: float, half_width: float) -> float:
        """The minimum near ``centre``, following it when it sits on the bracket's edge."""
        for _ in range(MAX_RECENTRE):
            # over the step from ``centre``: Brent's tolerance is relative to |x|, and clock
            # offsets can be ~1e9 s
            step = optimize.minimize_scalar(lambda d, c: self(c + d), args=(centre,),
                                            method="bounded", bounds=(-half_width, half_width),
                                            options={"xatol": 1e-5}).x
            centre += float(step)
            if abs(step) < 0.9 * half_width:
                break
        return float(centre)

    def stderr(self, offset: float, h: float = 0.02) -> float:
        """Gauss–Newton: var = 2 / J'' with unit-variance residuals, each channel's share of
        J'' shrunk for its correlated neighbours (registration drift, RTK multipath)."""
        information = 0.0
        for channel, rows in self.rows.items():
            one = _Objective(self.track, self.motion, self.pieces, {channel: rows}, self.sigma)
            curvature = (one(offset + h) + one(offset - h) - 2 * one(offset)) / h**2
            r = one.fits(offset)[channel].residual
            r = r - r.mean(axis=0)
            lag1 = float(np.sum(r[1:] * r[:-1]) / max(np.sum(r * r), 1e-300)) if len(r) > 3 else 0
            information += max(curvature, 0.0) * (1 - lag1) / (1 + lag1) if 0 < lag1 < 1 \
                else max(curvature, 0.0)
        return math.sqrt(2 / information) if information > 0 else math.inf


def _coarse_search(track: MarkerTrack, motion: RobotMotion, config: SyncConfig,
                   moving: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(G,) candidate offsets and (G,) their cost (NaN where not valid).

    The cost is the mean over channels of (RMS / that channel's best RMS)²: each channel
    counts by how sharply it prefers an offset, not by its units or noise. Whole registration
    segments, not windows: a short window alone can fit a wrong offset.
    """
    located = np.flatnonzero(track.detected)
    t_loc = track.t_drone[located]
    step = config.coarse_step_s
    grid = motion.rtk_t[0] - t_loc[-1] + step * np.arange(
        int(np.ceil((np.ptp(motion.rtk_t) + np.ptp(t_loc)) / step)) + 1)
    thin = np.zeros(track.frames_total, bool)
    thin[located[np.linspace(0, len(located) - 1,
                             min(len(located), COARSE_MAX_FRAMES)).astype(int)]] = True
    rms = np.full((len(CHANNELS), len(grid)), np.nan)
    for i, offset in enumerate(grid):
        t = track.t_drone + offset
        inside = (t >= motion.rtk_t[0]) & (t <= motion.rtk_t[-1])
        if (inside & moving).sum() < config.min_motion_overlap * moving.sum():
            continue
        for j, (name, fit) in enumerate(CHANNELS.items()):
            rows = _channel_rows(name, track, motion, offset)
            rows = rows[thin[rows]]
            if len(rows) >= min(config.min_frames, thin.sum()):
                result = fit(offset, track, motion, rows, track.segment)
                if len(result.rows) >= MIN_PIECE_FRAMES:
                    rms[j, i] = result.rms
    usable = np.isfinite(rms).any(axis=1)
    if not usable.any():
        return grid, np.full(len(grid), np.nan)
    ratio = rms[usable] / np.nanmin(rms[usable], axis=1, keepdims=True)
    cost = np.mean(ratio**2, axis=0)  # NaN where any usable channel is missing
    return grid, cost


def estimate_offset(track: MarkerTrack, motion: RobotMotion, config: SyncConfig) -> OffsetEstimate:
    """The clock offset aligning the marker with the robot's motion; raises :class:`SyncError`
    when nothing can be estimated (see the module docstring)."""
    moving = moving_frames(track, config.min_speed_mps)
    if track.detected.sum() < config.min_frames:
        raise SyncError(f"the marker is detected in {track.detected.sum()} of "
                        f"{track.frames_total} frames (at least {config.min_frames} needed)")
    if not moving.any():
        raise SyncError(f"the marker never moves faster than {config.min_speed_mps} m/s: no "
                        "motion to align")
    grid, cost = _coarse_search(track, motion, config, moving)
    valid = np.flatnonzero(np.isfinite(cost))
    if not len(valid):
        raise SyncError(f"no offset keeps {config.min_motion_overlap:.0%} of the marker's motion "
                        f"inside the RTK recording ({np.ptp(motion.rtk_t):.1f} s of fixes, "
                        f"{np.ptp(track.t_drone[track.detected]):.1f} s of tracked video)")
    best = int(np.nanargmin(cost))
    if best in (valid[0], valid[-1]):
        raise SyncError(f"the best offset {grid[best]:.2f} s lies at the edge of the searchable "
                        f"range [{grid[valid[0]]:.2f}, {grid[valid[-1]]:.2f}] s")
    rivals = np.isfinite(cost) & (np.abs(grid - grid[best]) > BASIN_S)
    ambiguity = float(cost[best] / np.nanmin(cost[rivals])) if rivals.any() else 0.0

    pieces, margin = track_pieces(track, config.window_s), 2 * config.coarse_step_s
    rows = {c: _channel_rows(c, track, motion, grid[best], margin) for c in CHANNELS}
    rows = {c: r for c, r in rows.items() if len(r) >= config.min_frames}
    objective = _Objective(track, motion, pieces, rows, PRIOR_SIGMA)
    limits = {"track": config.max_residual_m,
              "heading": math.radians(config.max_heading_residual_deg)}
    dropped: dict[str, str] = {c: f"fewer than {config.min_frames} frames" for c in CHANNELS
                               if c not in rows}
    outliers, offset = 0, grid[best]
    for _ in range(4):
        offset = objective.minimise(grid[best], margin)
        fits, changed = objective.fits(offset), False
        for c, fit in fits.items():
            dof = fit.residual.size - (4 if c == "track" else 1) * fit.pieces
            objective.sigma[c] = max(fit.rms * math.sqrt(fit.residual.size / max(dof, 1)),
                                     SIGMA_FLOOR[c])
            # a false detection or a slipped registration: far outside the residual's spread
            distance = np.linalg.norm(fit.residual, axis=1)
            bad = distance > max(OUTLIER_FACTOR * np.median(distance), 3 * SIGMA_FLOOR[c])
            if bad.any():
                objective.rows[c], changed = fit.rows[~bad], True
                outliers += int(bad.sum())
        for c, fit in objective.fits(offset).items():
            if fit.rms > limits[c] and len(objective.rows) > 1:
                unit = "m" if c == "track" else "rad"
                dropped[c] = f"residual {fit.rms:.3g} {unit} above {limits[c]:.3g} {unit}"
                del objective.rows[c], objective.sigma[c]
                changed = True
        if not changed:
            break
    offset = objective.minimise(grid[best], margin)
    alone = {}
    for c, r in objective.rows.items():
        one = _Objective(track, motion, pieces, {c: r}, objective.sigma)
        x = one.minimise(grid[best], margin)
        alone[c] = (x, one.stderr(x))
    return OffsetEstimate(offset, objective.stderr(offset), objective.fits(offset),
                          dict(objective.sigma), alone, dropped, outliers, ambiguity, grid, cost,
                          pieces)


def fine_cost(estimate: OffsetEstimate, track: MarkerTrack, motion: RobotMotion,
              offsets_s: np.ndarray) -> np.ndarray:
    """(G,) the final objective Σ SSE/σ² at ``offsets_s`` (its frames, pieces and σ fixed)."""
    objective = _Objective(track, motion, estimate.pieces,
                           {c: f.rows for c, f in estimate.channels.items()}, estimate.sigma)
    return np.array([objective(float(x)) for x in np.atleast_1d(offsets_s)])


def check_estimate(estimate: OffsetEstimate, config: SyncConfig) -> list[str]:
    """Reasons to reject an estimate (empty when it passes every check)."""
    problems = []
    if estimate.frames_used < config.min_frames:
        problems.append(f"only {estimate.frames_used} frames aligned (at least "
                        f"{config.min_frames} needed)")
    for c, fit in estimate.channels.items():
        limit = config.max_residual_m if c == "track" else math.radians(
            config.max_heading_residual_deg)
        if fit.rms > limit:
            problems.append(f"{c} residual {fit.rms:.3g} exceeds {limit:.3g}")
    if estimate.ambiguity > config.max_ambiguity:
        problems.append(f"ambiguous: an offset {BASIN_S} s or more away fits almost as well "
                        f"(cost ratio {estimate.ambiguity:.2f} > {config.max_ambiguity})")
    if not estimate.stderr_s <= config.max_stderr_s:
        problems.append(f"standard error {estimate.stderr_s:.3g} s above {config.max_stderr_s} s")
    if len(estimate.alone_s) == 2:
        (a, sa), (b, sb) = estimate.alone_s.values()
        if abs(a - b) > max(4 * math.hypot(sa, sb), config.max_stderr_s):
            problems.append(f"track and heading disagree: {a - b:+.3f} s apart "
                            f"(stderrs {sa:.3f}, {sb:.3f} s)")
    return problems
