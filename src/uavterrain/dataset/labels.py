"""Terrain labels from proprioception: the ``labels`` stage (paper Sec. III-C).

Each point of interest (POI, ``data/pois.parquet``) at robot-clock time ``t`` gets a window
W = [t − α, t + α] with 2α = ``robot_length_m / speed_mps`` (the time to drive one robot length at
the commanded speed: 1.52 m / 1.5 m/s = 1.013 s for the Warthog), and three metrics over it:

- ``m_z`` = ln(1 + B), B (m²/s⁴) the ``band_hz`` bandpower of the Welch PSD of the IMU's z
  specific force. The samples inside W are trimmed symmetrically to a whole number of Welch
  segments (``nperseg``, ``noverlap``, ``window``, ``detrend``), so the PSD is centred on ``t``.
  ``integration: trapezoid`` integrates the PSD linearly interpolated onto the exact band edges;
  ``rectangle`` sums the bins whose centres lie in the band times the bin width. ``auto`` settings
  follow each session's measured IMU rate f_s (:meth:`VibrationConfig.resolve`): ``band_hz``
  [1, min(30, 0.8 · f_s / 2)] Hz, ``nperseg`` the IMU samples in one window (floor(2α · f_s)),
  ``noverlap`` half the segment.
- ``m_omega`` (rad/s): ``omega_aggregation`` (``mean`` or ``rms``) over the IMU samples inside W of
  the instantaneous roll/pitch-rate norm ‖(ω_x, ω_y)‖.
- ``m_p`` (J): battery energy over W, ∫ I·V dt with the power linearly interpolated onto the
  window edges and the trapezoid rule between samples (at 10 Hz a window holds ~10 samples; plain
  sums jitter by ±10 % with the sub-sample placement of the window, this does not).

**Absent inputs make absent labels.** A session without a battery table (a bag without the
battery topic: the reader returns ``None``) has no ``m_p``; since a label column must mean the
same on every row, ``m_p`` is then left out for the whole campaign (no zeros, no NaN column) and
:attr:`LabelSet.absent` says why, naming the sessions. The IMU is required.

A window is only labelled when the streams its metrics read cover it without a gap: every stamp
interval that touches W (from the last sample at or before t − α to the first at or after t + α)
must be at most ``max_gap_factor`` × that stream's median interval, and those samples must be
finite. Other POIs are dropped and returned with their reason (``outside_recording``, ``imu_gap``,
``imu_nan``, ``battery_gap``, ``battery_nan``), never interpolated over.

Smoothing: a sampled Gaussian N(0, σ²) with σ = ``sigma_poi`` in **POI index steps** (0.5 steps
= 0.15 m of travel at the 0.30 m POI spacing: weights 0.107, 0.787, 0.107 at offsets −1, 0, 1),
applied along each *run* of consecutive POIs of a session. A run ends where the next POI is more
than ``max_step_m`` away or ``max_step_s`` later (a turn, a removed correction, a dropped POI), so
labels never blur across a gap; at run ends the kernel is renormalised over the POIs present.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from scipy import signal

from uavterrain.core.contracts import METRICS, present_metrics, require_columns
from uavterrain.core.params import ParamsError, read_choice, read_number, require_keys
from uavterrain.core.robot import RobotConfig
from uavterrain.dataset.errors import DatasetError

__all__ = ["AUTO", "AUTO_BAND_MAX_HZ", "AUTO_BAND_MIN_HZ", "AUTO_NYQUIST_SHARE", "INPUT_OF",
           "LABEL_COLUMNS", "METRICS", "LabelConfig", "LabelError", "LabelSet", "SmoothingConfig",
           "VibrationConfig", "check_windows", "compute_bumpiness", "compute_energy",
           "compute_labels", "compute_session_labels", "compute_vibration", "integrate_band",
           "interim_reader", "label_columns", "label_metrics", "make_gaussian_kernel",
           "median_by_terrain", "smooth_runs", "split_runs", "write_labels"]

#: every column a labels file can hold; one whose metric's input is absent holds fewer
LABEL_COLUMNS = ("poi_id", *METRICS, *(f"{m}_raw" for m in METRICS))
UNITS = {"m_z": "ln(1 + (m/s^2)^2)", "m_omega": "rad/s", "m_p": "J"}
IMU_COLUMNS, BATTERY_COLUMNS = ("t", "az", "wx", "wy"), ("t", "voltage_v", "current_a")
POI_COLUMNS = ("poi_id", "session", "t", "x", "y")
#: the ingested table each metric reads; only the battery may be absent from a session
INPUT_OF = {"m_z": "imu", "m_omega": "imu", "m_p": "battery"}
AUTO = "auto"
#: ``band_hz: auto`` = [AUTO_BAND_MIN_HZ, min(AUTO_BAND_MAX_HZ, AUTO_NYQUIST_SHARE · Nyquist)]:
#: the paper's band where the IMU resolves it, else stopped short of Nyquist, where the IMU's
#: anti-alias filter already attenuates
AUTO_BAND_MIN_HZ, AUTO_BAND_MAX_HZ, AUTO_NYQUIST_SHARE = 1.0, 30.0, 0.8


def label_columns(metrics: tuple[str, ...] | list[str]) -> tuple[str, ...]:
    """The columns of a labels file holding ``metrics``: poi_id, the smoothed, then the raw."""
    return ("poi_id", *metrics, *(f"{m}_raw" for m in metrics))


def label_metrics(labels: pd.DataFrame) -> tuple[str, ...]:
    """The metrics a labels table holds, in :data:`METRICS` order (each smoothed and raw)."""
    return present_metrics(labels.columns, "labels table", LabelError)


class LabelError(DatasetError, ValueError):
    """Label parameters are invalid, or a session's streams cannot be labelled as configured."""


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


@dataclass(frozen=True)
class VibrationConfig:
    """How M_z turns a window of z acceleration into a bandpower.

    ``None`` in ``band_hz``, ``nperseg`` or ``noverlap`` is params.yaml's ``auto``: fixed per
    session from its IMU rate by :meth:`resolve`.
    """

    band_hz: tuple[float, float] | None
    nperseg: int | None
    noverlap: int | None
    window: str
    detrend: str          # "constant" | "linear", per Welch segment
    integration: str      # "trapezoid" | "rectangle"

    @classmethod
    def from_params(cls, p: Mapping[str, Any], path: str = "labels.vibration") -> VibrationConfig:
        keys = ("band_hz", "nperseg", "noverlap", "window", "detrend", "integration")
        require_keys(p, keys, path, LabelError)
        band = p["band_hz"]
        if band != AUTO and (
                not isinstance(band, (list, tuple)) or len(band) != 2
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in band)
                or not 0 <= band[0] < band[1]):
            raise LabelError(f"params {path}.band_hz: expected [f_min, f_max] with "
                             f"0 <= f_min < f_max (Hz), or auto, got {band!r}")
        nperseg, noverlap = p["nperseg"], p["noverlap"]
        if ((nperseg != AUTO and not (_is_int(nperseg) and nperseg >= 4))
                or (noverlap != AUTO and not (_is_int(noverlap) and noverlap >= 0))
                or (_is_int(nperseg) and _is_int(noverlap) and not noverlap < nperseg)):
            raise LabelError(f"params {path}: need nperseg an integer >= 4 or auto, noverlap an "
                             f"integer 0 <= noverlap < nperseg or auto, got {nperseg!r}, "
                             f"{noverlap!r}")
        try:  # an auto segment's length is known per session only; any length tells a bad name
            signal.get_window(p["window"], nperseg if _is_int(nperseg) else 16)
        except (ValueError, TypeError) as err:
            raise LabelError(f"params {path}.window: {err}") from err
        return cls(None if band == AUTO else (float(band[0]), float(band[1])),
                   nperseg if _is_int(nperseg) else None,
                   noverlap if _is_int(noverlap) else None, str(p["window"]),
                   read_choice(p, "detrend", path, ("constant", "linear"), LabelError),
                   read_choice(p, "integration", path, ("trapezoid", "rectangle"), LabelError))

    @property
    def is_resolved(self) -> bool:
        return None not in (self.band_hz, self.nperseg, self.noverlap)

    def resolve(self, fs_hz: float, window_s: float, what: str = "imu") -> VibrationConfig:
        """The settings for an IMU sampled at ``fs_hz`` and windows ``window_s`` long, ``auto``
        replaced: band [1, min(30, 0.8 · fs/2)] Hz, nperseg = floor(window_s · fs) (the fewest
        samples a window holds), noverlap = nperseg // 2. Explicit values are kept as they are
        (:func:`compute_vibration` refuses those that do not fit the rate)."""
        band = self.band_hz
        if band is None:
            top = min(AUTO_BAND_MAX_HZ, AUTO_NYQUIST_SHARE * fs_hz / 2)
            if not top > AUTO_BAND_MIN_HZ:
                raise LabelError(f"{what}: labels.vibration.band_hz auto needs "
                                 f"{AUTO_NYQUIST_SHARE:g} x Nyquist above {AUTO_BAND_MIN_HZ:g} "
                                 f"Hz; a stream sampled at {fs_hz:.3g} Hz leaves no band")
            band = (AUTO_BAND_MIN_HZ, top)
        # stamps in epoch seconds blur window · fs by ~1e-5 samples: not a sample less for it
        nperseg = self.nperseg if self.nperseg is not None else int(np.floor(window_s * fs_hz
                                                                             + 1e-3))
        noverlap = self.noverlap if self.noverlap is not None else nperseg // 2
        if nperseg < 4 or not 0 <= noverlap < nperseg:
            raise LabelError(f"{what}: labels.vibration gives nperseg {nperseg} and noverlap "
                             f"{noverlap} at {fs_hz:.3g} Hz over {window_s:.4g} s windows; "
                             "need nperseg >= 4 and 0 <= noverlap < nperseg")
        return replace(self, band_hz=band, nperseg=nperseg, noverlap=noverlap)

    def describe(self, fs_hz: float) -> dict[str, Any]:
        """What a resolved config used, for the labels report."""
        if not self.is_resolved:
            raise LabelError("describe() needs resolved settings (VibrationConfig.resolve)")
        return {"rate_hz": float(fs_hz), "band_hz": [float(v) for v in self.band_hz],
                "nperseg": int(self.nperseg), "noverlap": int(self.noverlap)}


@dataclass(frozen=True)
class SmoothingConfig:
    """Sampled Gaussian over POI index steps, restricted to runs of consecutive POIs."""

    sigma_poi: float      # POI index steps; 0 turns smoothing off
    truncate: float       # kernel radius = ceil(truncate * sigma_poi) steps
    max_step_m: float     # a larger distance between consecutive POIs ends a run
    max_step_s: float     # so does a larger time step

    @classmethod
    def from_params(cls, p: Mapping[str, Any], path: str = "labels.smoothing") -> SmoothingConfig:
        require_keys(p, ("sigma_poi", "truncate", "max_step_m", "max_step_s"), path, LabelError)
        return cls(*(read_number(p, key, path, strict_low=key != "sigma_poi", error=LabelError)
                     for key in ("sigma_poi", "truncate", "max_step_m", "max_step_s")))


@dataclass(frozen=True)
class LabelConfig:
    """The ``labels`` section of params.yaml (every key required: params.yaml is the one source)."""

    robot_length_m: float
    speed_mps: float
    max_gap_factor: float
    omega_aggregation: str        # "mean" | "rms"
    vibration: VibrationConfig
    smoothing: SmoothingConfig

    @property
    def window_s(self) -> float:
        """2α (s): the time to drive one robot length at the nominal speed."""
        return self.robot_length_m / self.speed_mps

    @classmethod
    def from_params(cls, p: Mapping[str, Any], robot: Mapping[str, Any]) -> LabelConfig:
        """``p``: params ``labels``; ``robot``: params ``robot`` (the window spans its length)."""
        require_keys(p, ("speed_mps", "max_gap_factor", "omega_aggregation", "vibration",
                         "smoothing"), "labels", LabelError)
        try:
            robot_length_m = RobotConfig.from_params(robot).length_m
        except ParamsError as err:
            raise LabelError(str(err)) from err
        return cls(robot_length_m, read_number(p, "speed_mps", "labels", error=LabelError),
                   read_number(p, "max_gap_factor", "labels", low=1.0, error=LabelError),
                   read_choice(p, "omega_aggregation", "labels", ("mean", "rms"), LabelError),
                   VibrationConfig.from_params(p["vibration"]),
                   SmoothingConfig.from_params(p["smoothing"]))


def estimate_period_s(t: np.ndarray, what: str) -> float:
    """Median stamp interval (s) of an increasing stream; LabelError when it is not one."""
    dt = np.diff(t)
    if len(t) < 2 or not np.all(dt > 0):
        raise LabelError(f"{what}: needs >= 2 strictly increasing stamps")
    return float(np.median(dt))


def check_windows(t: np.ndarray, finite: np.ndarray, start_s: np.ndarray, end_s: np.ndarray,
                  max_gap_factor: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per window ``[start_s, end_s]``: (outside the stream, has a gap, has a non-finite sample).

    ``t`` (s) increasing, ``finite`` (N,) bool per sample. The intervals checked are those from the
    last sample at or before ``start_s`` to the first at or after ``end_s``.
    """
    period = estimate_period_s(t, "stream")
    lo = np.searchsorted(t, start_s, side="right") - 1
    hi = np.searchsorted(t, end_s, side="left")
    outside = (lo < 0) | (hi >= len(t))
    lo, hi = np.clip(lo, 0, len(t) - 1), np.clip(hi, 0, len(t) - 1)
    gaps = np.concatenate([[0], np.cumsum(np.diff(t) > max_gap_factor * period)])
    bad = np.concatenate([[0], np.cumsum(~finite)])
    return outside, (gaps[hi] - gaps[lo]) > 0, (bad[hi + 1] - bad[lo]) > 0


def integrate_band(f_hz: np.ndarray, psd: np.ndarray, band_hz: tuple[float, float],
                   rule: str = "trapezoid") -> np.ndarray:
    """∫ over ``band_hz`` of a one-sided PSD (units²/Hz) on the grid ``f_hz``: (...,) units².

    ``psd`` is (..., F). ``trapezoid`` interpolates the PSD linearly onto the band edges, which
    must lie inside the grid; ``rectangle`` sums the in-band bins times the bin width.
    """
    lo, hi = band_hz
    if rule == "rectangle":
        inside = (f_hz >= lo) & (f_hz <= hi)
        return psd[..., inside].sum(axis=-1) * (f_hz[1] - f_hz[0])
    if rule != "trapezoid":
        raise LabelError(f"unknown integration rule {rule!r}: trapezoid | rectangle")
    if not f_hz[0] <= lo < hi <= f_hz[-1]:
        raise LabelError(f"band {band_hz} Hz is not inside the PSD grid "
                         f"[{f_hz[0]}, {f_hz[-1]}] Hz")

    def at(f: float) -> np.ndarray:
        j = int(np.clip(np.searchsorted(f_hz, f), 1, len(f_hz) - 1))
        w = (f - f_hz[j - 1]) / (f_hz[j] - f_hz[j - 1])
        return (1 - w) * psd[..., j - 1] + w * psd[..., j]

    inside = (f_hz > lo) & (f_hz < hi)
    grid = np.concatenate([[lo], f_hz[inside], [hi]])
    values = np.concatenate([at(lo)[..., None], psd[..., inside], at(hi)[..., None]], axis=-1)
    return np.trapezoid(values, grid, axis=-1)


def compute_vibration(t: np.ndarray, az: np.ndarray, start_s: np.ndarray, end_s: np.ndarray,
                      config: VibrationConfig, what: str = "imu") -> np.ndarray:
    """M_z = ln(1 + B) per window, B the bandpower ((m/s²)²) of ``az`` (m/s², (N,)) over it.

    Raises :class:`LabelError` when the band reaches the stream's Nyquist frequency or the window
    length is shorter than one Welch segment; a window left short by missing samples gives NaN.
    ``auto`` settings are resolved for this stream and the shortest window given.
    """
    fs = 1.0 / estimate_period_s(t, what)
    if not config.is_resolved:
        if len(start_s) == 0:
            return np.zeros(0)
        config = config.resolve(fs, float(np.min(np.asarray(end_s) - start_s)), what)
    if config.band_hz[1] >= fs / 2 * (1 - 1e-6):  # stamps in epoch seconds blur fs by ~1e-8
        raise LabelError(f"{what}: the M_z band {config.band_hz} Hz reaches the Nyquist frequency "
                         f"{fs / 2:.3g} Hz of a stream sampled at {fs:.3g} Hz; lower "
                         f"labels.vibration.band_hz or record faster")
    if len(start_s) == 0:
        return np.zeros(0)
    # the fewest samples a window holds (less ~1e-5 of a sample of epoch-stamp rounding)
    nominal = int(np.floor(np.min(np.asarray(end_s) - start_s) * fs + 1e-3))
    if nominal < config.nperseg:
        raise LabelError(f"{what}: a window of {nominal} samples at {fs:.3g} Hz is shorter than "
                         f"one Welch segment, labels.vibration.nperseg = {config.nperseg}")
    first = np.searchsorted(t, start_s, side="left")
    count = np.searchsorted(t, end_s, side="right") - first
    step = config.nperseg - config.noverlap
    used = config.nperseg + step * ((count - config.nperseg) // step)
    start = first + (count - used) // 2
    out = np.full(len(count), np.nan)  # a window short of one segment (stamp jitter) stays NaN
    for n in np.unique(used[count >= config.nperseg]):
        rows = np.flatnonzero(used == n)
        segments = az[start[rows, None] + np.arange(n)]
        f, psd = signal.welch(segments, fs=fs, window=config.window, nperseg=config.nperseg,
                              noverlap=config.noverlap, detrend=config.detrend, axis=-1)
        out[rows] = np.log1p(integrate_band(f, psd, config.band_hz, config.integration))
    return out


def compute_bumpiness(t: np.ndarray, wx: np.ndarray, wy: np.ndarray, start_s: np.ndarray,
                      end_s: np.ndarray, aggregation: str = "mean") -> np.ndarray:
    """M_ω (rad/s) per window: mean (or rms) of ‖(ω_x, ω_y)‖ over the samples inside it.

    A window holding a non-finite sample gives NaN (others are unaffected).
    """
    norm = np.hypot(wx, wy)
    values = norm if aggregation == "mean" else norm**2
    finite = np.isfinite(values)
    # a NaN inside a running sum would poison every later window, not just its own
    cum = np.concatenate([[0.0], np.cumsum(np.where(finite, values, 0.0))])
    bad = np.concatenate([[0], np.cumsum(~finite)])
    first = np.searchsorted(t, start_s, side="left")
    last = np.searchsorted(t, end_s, side="right")
    mean = (cum[last] - cum[first]) / np.maximum(last - first, 1)
    mean[bad[last] > bad[first]] = np.nan
    return mean if aggregation == "mean" else np.sqrt(mean)


def compute_energy(t: np.ndarray, power_w: np.ndarray, start_s: np.ndarray,
                   end_s: np.ndarray) -> np.ndarray:
    """M_p (J) per window: trapezoid ∫ P dt of ``power_w`` (W) interpolated onto the edges.

    A window whose bracketing samples include a non-finite one gives NaN (others are unaffected).
    """
    t0 = t[0]
    t = t - t0  # epoch stamps (~1.7e9 s) would cost sub-microsecond precision in the products
    finite = np.isfinite(power_w)
    bad = np.concatenate([[0], np.cumsum(~finite)])
    power_w = np.where(finite, power_w, 0.0)  # kept out of the running sum, flagged below
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (power_w[1:] + power_w[:-1]) * np.diff(t))])

    def integral_to(x: np.ndarray) -> np.ndarray:
        k = np.clip(np.searchsorted(t, x, side="right") - 1, 0, len(t) - 2)
        u = x - t[k]
        p_x = power_w[k] + (power_w[k + 1] - power_w[k]) * u / (t[k + 1] - t[k])
        return cum[k] + 0.5 * (power_w[k] + p_x) * u

    start, end = np.asarray(start_s) - t0, np.asarray(end_s) - t0
    energy = integral_to(end) - integral_to(start)
    lo = np.clip(np.searchsorted(t, start, side="right") - 1, 0, len(t) - 1)
    hi = np.clip(np.searchsorted(t, end, side="left"), 0, len(t) - 1)
    energy[bad[hi + 1] > bad[lo]] = np.nan
    return energy


def make_gaussian_kernel(sigma_poi: float, truncate: float) -> np.ndarray:
    """The sampled, normalised Gaussian N(0, σ²) on integer offsets −r..r, r = ceil(truncate·σ)."""
    if sigma_poi == 0:
        return np.ones(1)
    radius = int(np.ceil(truncate * sigma_poi))
    k = np.arange(-radius, radius + 1)
    weights = np.exp(-0.5 * (k / sigma_poi) ** 2)
    return weights / weights.sum()


def split_runs(t: np.ndarray, x: np.ndarray, y: np.ndarray, max_step_m: float,
               max_step_s: float) -> np.ndarray:
    """Run index (N,) of time-ordered POIs: a new run after a step > max_step_m or > max_step_s."""
    if len(t) == 0:
        return np.zeros(0, dtype=np.int64)
    breaks = (np.hypot(np.diff(x), np.diff(y)) > max_step_m) | (np.diff(t) > max_step_s)
    return np.concatenate([[0], np.cumsum(breaks)])


def smooth_runs(values: np.ndarray, runs: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    """Convolve (N,) or (N, K) ``values`` with ``kernel`` inside each run, renormalised at ends."""
    values = np.asarray(values, dtype=np.float64)
    radius = len(kernel) // 2
    total = np.zeros_like(values)
    weight = np.zeros(len(values))
    for offset, w in zip(range(-radius, radius + 1), kernel):
        src = np.arange(len(values)) + offset
        ok = (src >= 0) & (src < len(values))
        ok[ok] &= runs[src[ok]] == runs[ok]
        total[ok] += w * values[src[ok]]
        weight[ok] += w
    return total / (weight[:, None] if values.ndim == 2 else weight)



def compute_session_labels(pois: pd.DataFrame, imu: pd.DataFrame, battery: pd.DataFrame | None,
                           config: LabelConfig, session: str = "?"
                           ) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Raw metrics of one session's POIs: (``poi_id`` + ``*_raw`` of the kept, dropped + reason).

    ``imu``: t (s), az (m/s²), wx, wy (rad/s); ``battery``: t (s), voltage_v (V), current_a (A,
    discharge positive), or ``None``: no ``m_p_raw`` and no battery checks; ``pois``: poi_id,
    t (s), same clock. Reasons are checked in the order outside_recording, imu_gap, imu_nan,
    battery_gap, battery_nan; a POI gets the first. A window that passes them but holds fewer IMU
    samples than one Welch segment is ``imu_short``.
    """
    require_columns(imu, IMU_COLUMNS, f"session {session}: imu table", LabelError)
    if battery is not None:
        require_columns(battery, BATTERY_COLUMNS, f"session {session}: battery table", LabelError)
    half = config.window_s / 2
    t_poi = pois["t"].to_numpy(np.float64)
    start, end = t_poi - half, t_poi + half
    t_imu = imu["t"].to_numpy(np.float64)
    az, wx, wy = (imu[c].to_numpy(np.float64) for c in ("az", "wx", "wy"))
    fs = 1.0 / estimate_period_s(t_imu, f"session {session}: imu table")
    vibration = config.vibration.resolve(fs, config.window_s, f"session {session}: imu table")
    out_i, gap_i, nan_i = check_windows(t_imu, np.isfinite(az) & np.isfinite(wx) & np.isfinite(wy),
                                        start, end, config.max_gap_factor)
    checks = [("imu_nan", nan_i), ("imu_gap", gap_i)]
    outside = out_i
    if battery is not None:
        t_bat = battery["t"].to_numpy(np.float64)
        power = (battery["current_a"].to_numpy(np.float64)
                 * battery["voltage_v"].to_numpy(np.float64))
        estimate_period_s(t_bat, f"session {session}: battery table")
        out_b, gap_b, nan_b = check_windows(t_bat, np.isfinite(power), start, end,
                                            config.max_gap_factor)
        checks = [("battery_nan", nan_b), ("battery_gap", gap_b), *checks]
        outside = out_i | out_b
    reason = np.full(len(t_poi), "", dtype=object)
    for name, mask in (*checks, ("outside_recording", outside)):  # the last assigned wins
        reason[mask] = name
    keep = reason == ""
    raw = pd.DataFrame({"poi_id": pois["poi_id"].to_numpy()[keep]})
    raw["m_z_raw"] = compute_vibration(t_imu, az, start[keep], end[keep], vibration,
                                       f"session {session}: imu table")
    raw["m_omega_raw"] = compute_bumpiness(t_imu, wx, wy, start[keep], end[keep],
                                           config.omega_aggregation)
    if battery is not None:
        raw["m_p_raw"] = compute_energy(t_bat, power, start[keep], end[keep])
    # after the gap checks only stamp jitter can leave a window short of one Welch segment
    short = ~np.isfinite(raw["m_z_raw"].to_numpy())
    bad = ~np.isfinite(raw.drop(columns="poi_id").to_numpy()).all(axis=1)
    reason[np.flatnonzero(keep)[bad]] = np.where(short[bad], "imu_short", "non_finite")
    dropped = pd.DataFrame({"poi_id": pois["poi_id"].to_numpy()[reason != ""],
                            "session": session, "reason": reason[reason != ""]})
    return raw[~bad].reset_index(drop=True), dropped


@dataclass
class LabelSet:
    """``labels``: a row per labelled POI (:func:`label_columns` of ``metrics``); ``dropped``:
    poi_id, session, reason; ``metrics``: those computed; ``absent``: metric -> why not (the
    missing ``input`` table and the ``sessions`` lacking it); ``vibration``: per session the IMU
    rate and the M_z band and Welch segment used (:meth:`VibrationConfig.describe`)."""

    labels: pd.DataFrame
    dropped: pd.DataFrame
    metrics: tuple[str, ...] = METRICS
    absent: dict[str, dict[str, Any]] = field(default_factory=dict)
    vibration: dict[str, dict[str, Any]] = field(default_factory=dict)

    def drop_counts(self) -> pd.DataFrame:
        """Dropped POIs per session and reason."""
        return (self.dropped.groupby(["session", "reason"]).size().rename("pois").reset_index())

    def report(self) -> dict[str, Any]:
        """The metrics computed, the absent ones with their reason, and the M_z settings per
        session: the part of ``results/labels_summary.json`` that says what the labels are."""
        return {"metrics": list(self.metrics), "absent": self.absent,
                "vibration": self.vibration}


#: ``read(session, table)``: an ingested table, or ``None`` when the session has none
TableReader = Callable[[str, str], pd.DataFrame | None]


def interim_reader(interim_dir: Path | str | None = None) -> TableReader:
    """:func:`uavterrain.ingest.bags.read_table` on ``interim_dir`` (default ``data/interim``),
    ``None`` for a table ingest did not write (a bag without that topic)."""
    from uavterrain.core import paths
    from uavterrain.ingest.bags import read_table

    folder = Path(interim_dir) if interim_dir is not None else paths.data_dir() / "interim"

    def read(session: str, table: str) -> pd.DataFrame | None:
        if not (folder / session / f"{table}.parquet").is_file():
            return None
        return read_table(session, table, interim_dir=folder)

    return read


def _absent_metrics(lacking: Mapping[str, list[str]]) -> dict[str, dict[str, Any]]:
    """metric -> its reason, for each metric whose input table some session lacks."""
    out = {}
    for metric in METRICS:
        sessions = lacking.get(INPUT_OF[metric], [])
        if sessions:
            out[metric] = {"input": INPUT_OF[metric], "sessions": list(sessions),
                           "reason": f"no {INPUT_OF[metric]} table in session"
                                     f"{'s' * (len(sessions) > 1)} {', '.join(sessions)}"}
    return out


def compute_labels(pois: pd.DataFrame, config: LabelConfig, read: TableReader | None = None,
                   progress: bool = False) -> LabelSet:
    """Label every POI of ``pois`` (docs/design.md ``data/pois.parquet``), session by session.

    ``read(session, table)`` returns an ingested table (``imu``, ``battery``) or ``None`` when
    the session has none; by default :func:`interim_reader` on ``data/interim``. A metric is
    computed only when every session has its input (``m_p``: the battery table); the others are
    listed in ``absent``. Labels keep the order of ``pois``.
    """
    require_columns(pois, POI_COLUMNS, "pois table", LabelError)
    if pois["poi_id"].duplicated().any():
        raise LabelError(f"pois table: poi_id not unique, e.g. "
                         f"{pois['poi_id'][pois['poi_id'].duplicated()].iloc[0]!r}")
    if read is None:
        read = interim_reader()
    kernel = make_gaussian_kernel(config.smoothing.sigma_poi, config.smoothing.truncate)
    sessions = list(dict.fromkeys(pois["session"]))
    # M_p is all or nothing, so whether every session has a battery is known before any POI
    # is checked against it (the tables are 10 Hz: small beside the IMU's)
    batteries = {s: read(s, "battery") for s in sessions}
    absent = _absent_metrics({"battery": [s for s, b in batteries.items() if b is None]})
    metrics = tuple(m for m in METRICS if m not in absent)
    columns = label_columns(metrics)
    if progress:
        from tqdm.auto import tqdm
        sessions = tqdm(sessions, desc="labels")
    parts, dropped, vibration = [], [], {}
    for session in sessions:
        group = pois[pois["session"] == session].sort_values("t", kind="stable")
        imu = read(session, "imu")
        if imu is None:
            raise LabelError(f"session {session}: no imu table; M_z and M_ω need it (run the "
                             "ingest stage, or check ingest.topics.imu)")
        battery = batteries[session] if "m_p" in metrics else None
        raw, gone = compute_session_labels(group, imu, battery, config, session)
        fs = 1.0 / estimate_period_s(imu["t"].to_numpy(np.float64), f"session {session}: imu")
        vibration[session] = config.vibration.resolve(fs, config.window_s).describe(fs)
        kept = group.set_index("poi_id").loc[raw["poi_id"]]
        runs = split_runs(kept["t"].to_numpy(), kept["x"].to_numpy(), kept["y"].to_numpy(),
                          config.smoothing.max_step_m, config.smoothing.max_step_s)
        smooth = smooth_runs(raw[[f"{m}_raw" for m in metrics]].to_numpy(), runs, kernel)
        for k, m in enumerate(metrics):
            raw[m] = smooth[:, k]
        parts.append(raw)
        dropped.append(gone)
    labels = pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=columns)
    order = pd.Series(np.arange(len(pois)), index=pois["poi_id"].to_numpy())
    labels = labels.iloc[np.argsort(order[labels["poi_id"]].to_numpy(), kind="stable")]
    gone = (pd.concat(dropped, ignore_index=True) if dropped
            else pd.DataFrame(columns=["poi_id", "session", "reason"]))
    return LabelSet(labels[list(columns)].reset_index(drop=True), gone, metrics, absent,
                    vibration)


def median_by_terrain(labels: pd.DataFrame, pois: pd.DataFrame, column: str = "terrain",
                      suffix: str = "") -> pd.DataFrame:
    """Median of each metric the labels hold (``m_z`` …, or ``m_z_raw`` … with
    ``suffix="_raw"``) per terrain."""
    joined = labels.merge(pois[["poi_id", column]], on="poi_id", how="left")
    table = joined.groupby(column)[[f"{m}{suffix}" for m in label_metrics(labels)]].median()
    table.insert(0, "pois", joined.groupby(column).size())
    return table


def write_labels(labels: pd.DataFrame, path: Path | str) -> Path:
    """Write ``labels`` to parquet all or nothing (a temporary sibling renamed into place): the
    metrics it holds (:func:`label_metrics`), an absent one left out, not filled."""
    path = Path(path)
    require_columns(labels, ["poi_id"], "labels", LabelError)
    metrics = label_metrics(labels)
    path.parent.mkdir(parents=True, exist_ok=True)
    table = labels[list(label_columns(metrics))].copy()
    table.attrs["units"] = {**{m: UNITS[m] for m in metrics},
                            **{f"{m}_raw": UNITS[m] for m in metrics}}
    tmp = path.with_name(f".{path.name}.tmp")
    table.to_parquet(tmp, index=False)
    tmp.replace(path)
    return path
