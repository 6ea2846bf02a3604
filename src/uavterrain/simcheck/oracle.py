"""The oracle floor of the terrain labels: how well the TRUE world under a patch predicts them.

Sim side (reads ``data/sim_truth``; the pipeline never imports it). For every POI the 1.5 m × 1.5 m
patch aligned with its heading (u forward, v left, as the patches are cut) is sampled from the
session's world rasters on a 5 cm grid, and summarised into engineered features:

- material fractions (one per :data:`~uavterrain.sim.world.materials.MATERIALS`), mean Crr over the
  patch and along the two wheel tracks, mean hidden tyre-damping factor;
- slope of the wheel surface (``height_m + hidden_relief_m``) along and across the heading (a
  least-squares plane, grade = dz/du), its rms residual (m) and range, the rms of the hidden relief;
- along each wheel track (v = ±track/2): rms of the linearly detrended profile (m), of its
  curvature d²z/du² (1/m), and of the curvature of the profile averaged over a wheel's 0.3 m
  contact (what the body feels), plus their logarithms (M_z is a log of a bandpower);
- vegetation: vegetated fraction, mean canopy height (m) and leaf-area index;
- discrete objects whose centre lies in the patch: counts per kind, tallest (m).

A ridge regression (NumPy least squares on standardised features) is cross-validated in blocked
folds (each session's POIs cut into ``folds`` contiguous stretches: neighbouring patches overlap
by 80 %, random folds would leak) on labels min–max normalised within each experiment ("whole",
then one per terrain, as the rows of Table I). Its RMSE is the floor an image model can approach:
what remains is sensor noise, speed changes, hidden moisture and the window's own blur. The
constant predictor (the training folds' mean) is its reference.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import ndimage

from uavterrain.core.contracts import METRICS
from uavterrain.sim.record.truth import read_world
from uavterrain.sim.world.materials import MATERIALS
from uavterrain.sim.world.world import World
from uavterrain.simcheck.errors import SimCheckError

__all__ = ["OracleError", "RidgeModel", "assign_block_folds", "compute_oracle_floor",
           "extract_patch_features", "fit_ridge", "read_patch_features"]

OBJECT_KINDS = ("rock", "stone", "root", "log", "hole", "rut")
#: length (m) over which a wheel averages the ground (tyre contact + rigid-wheel bridging)
WHEEL_CONTACT_M = 0.30
#: ridge strengths (per sample, on standardised features) the inner CV chooses from
RIDGE_ALPHAS = (1e-3, 1e-2, 1e-1, 1.0, 10.0)


class OracleError(SimCheckError, ValueError):
    """Inputs of the oracle are missing, misaligned or too few to cross-validate."""


def _patch_grid(pois: pd.DataFrame, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """ENU points (P, K) of patch-frame offsets ``u`` (forward), ``v`` (left), metres."""
    c, s = np.cos(pois["heading"].to_numpy())[:, None], np.sin(pois["heading"].to_numpy())[:, None]
    x0, y0 = pois["x"].to_numpy()[:, None], pois["y"].to_numpy()[:, None]
    return x0 + u * c - v * s, y0 + u * s + v * c


def _curvature_rms(profile: np.ndarray, step_m: float) -> np.ndarray:
    """rms (1/m) of d²z/du² of (P, K) profiles sampled every ``step_m``."""
    return np.sqrt(np.mean((np.diff(profile, 2, axis=1) / step_m**2) ** 2, axis=1))


def _detrended_rms(z: np.ndarray, design: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares fit of (P, K) profiles on a (K, D) design: (coefficients (P, D), rms (P,))."""
    coef, *_ = np.linalg.lstsq(design, z.T, rcond=None)
    residual = z - (design @ coef).T
    return coef.T, np.sqrt(np.mean(residual**2, axis=1))


def extract_patch_features(world: World, pois: pd.DataFrame, patch_m: float = 1.5,
                           step_m: float = 0.05, track_m: float = 1.08,
                           strip_m: float | None = None, visible_only: bool = False
                           ) -> pd.DataFrame:
    """Engineered true-world features of each POI's patch: ``poi_id`` + one column per feature.

    ``pois``: poi_id, x, y (m, the world's ENU frame), heading (rad, ENU); ``track_m`` is the
    distance between the left and right wheels (Warthog 1.08 m). The wheel-track features cover
    ``strip_m`` along the heading (default ``patch_m``: only what the patch shows; the wheels
    actually sweep robot length + wheelbase = 2.44 m during a label's window).

    ``visible_only``: what a camera could see, no more: relief from the rendered surface
    ``height_m`` (not the wheel surface with the hidden relief), and no rolling resistance, tyre
    damping or hidden-relief columns (they carry the hidden moisture, compaction and rocks).
    """
    missing = [c for c in ("poi_id", "x", "y", "heading") if c not in pois.columns]
    if missing:
        raise OracleError(f"pois lack columns {missing}")
    axis = np.arange(-patch_m / 2, patch_m / 2 + 1e-9, step_m)
    uu, vv = (a.ravel() for a in np.meshgrid(axis, axis, indexing="ij"))
    x, y = _patch_grid(pois, uu, vv)
    out: dict[str, np.ndarray] = {}
    material = world.sample("material", x, y, order=0).astype(np.int64)
    for m in MATERIALS:
        out[f"frac_{m.name}"] = (material == m.index).mean(axis=1)
    def surface_at(px: np.ndarray, py: np.ndarray) -> np.ndarray:
        return world.sample("height_m", px, py) if visible_only else world.wheel_surface_at(px, py)

    if not visible_only:
        out["crr_mean"] = world.sample("crr", x, y).mean(axis=1)
        out["damping_mean"] = world.sample("damping_scale", x, y).mean(axis=1)
    surface = surface_at(x, y)
    coef, rms = _detrended_rms(surface, np.column_stack([np.ones_like(uu), uu, vv]))
    out["slope_along"], out["slope_across"] = coef[:, 1], np.abs(coef[:, 2])
    out["rough_rms_m"], out["log_rough_rms"] = rms, np.log(rms + 1e-4)
    out["rough_range_m"] = surface.max(axis=1) - surface.min(axis=1)
    if not visible_only:
        out["hidden_rms_m"] = np.sqrt(np.mean(world.sample("hidden_relief_m", x, y) ** 2,
                                              axis=1))
    strip = axis if strip_m is None else np.arange(-strip_m / 2, strip_m / 2 + 1e-9, step_m)
    line = np.column_stack([np.ones_like(strip), strip])
    track_rms, curv_rms, envelope_rms, crr_tracks = [], [], [], []
    contact = max(1, round(WHEEL_CONTACT_M / step_m))
    for side in (-track_m / 2, track_m / 2):
        tx, ty = _patch_grid(pois, strip, np.full_like(strip, side))
        profile = surface_at(tx, ty)
        track_rms.append(_detrended_rms(profile, line)[1])
        curv_rms.append(_curvature_rms(profile, step_m))
        # a 0.6 m wheel bridges what is shorter than its contact: the body feels the smoothed track
        envelope_rms.append(_curvature_rms(
            ndimage.uniform_filter1d(profile, contact, axis=1, mode="nearest"), step_m))
        crr_tracks.append(world.sample("crr", tx, ty).mean(axis=1))
    out["track_rms_m"], out["track_curv_per_m"] = np.mean(track_rms, 0), np.mean(curv_rms, 0)
    out["envelope_curv_per_m"] = np.mean(envelope_rms, 0)
    out["log_track_rms"] = np.log(out["track_rms_m"] + 1e-4)
    out["log_track_curv"] = np.log(out["track_curv_per_m"] + 1e-3)
    out["log_envelope_curv"] = np.log(out["envelope_curv_per_m"] + 1e-3)
    if not visible_only:
        out["crr_tracks"] = np.mean(crr_tracks, 0)
    canopy = world.sample("canopy_height_m", x, y)
    out["veg_fraction"] = (canopy > 0.05).mean(axis=1)
    out["canopy_height_m"] = canopy.mean(axis=1)
    out["lai_mean"] = (canopy * world.sample("leaf_area_density", x, y)).mean(axis=1)
    out.update(_object_features(world.objects, pois, patch_m))
    return pd.DataFrame({"poi_id": pois["poi_id"].to_numpy(), **out})


def _object_features(objects: pd.DataFrame, pois: pd.DataFrame,
                     patch_m: float) -> dict[str, np.ndarray]:
    counts = {f"n_{k}": np.zeros(len(pois)) for k in OBJECT_KINDS}
    tallest = np.zeros(len(pois))
    if len(objects):
        heading = pois["heading"].to_numpy()[:, None]
        dx = objects["x"].to_numpy()[None] - pois["x"].to_numpy()[:, None]
        dy = objects["y"].to_numpy()[None] - pois["y"].to_numpy()[:, None]
        u = dx * np.cos(heading) + dy * np.sin(heading)
        v = -dx * np.sin(heading) + dy * np.cos(heading)
        inside = (np.abs(u) <= patch_m / 2) & (np.abs(v) <= patch_m / 2)
        kinds = objects["kind"].to_numpy()
        for k in OBJECT_KINDS:
            counts[f"n_{k}"] = (inside & (kinds == k)[None]).sum(axis=1).astype(float)
        heights = (np.nan_to_num(pd.to_numeric(objects["height_m"], errors="coerce")
                                 .to_numpy(dtype=float))
                   if "height_m" in objects else np.zeros(len(objects)))
        tallest = np.where(inside, np.abs(heights)[None], 0.0).max(axis=1)
    return {**counts, "object_max_height_m": tallest}


def read_patch_features(truth_dir: Path | str, pois: pd.DataFrame,
                        visible_only: bool = False) -> pd.DataFrame:
    """:func:`extract_patch_features` of every session of ``pois`` from its sim-truth world."""
    parts = [extract_patch_features(read_world(truth_dir, session), group,
                                    visible_only=visible_only)
             for session, group in pois.groupby("session", sort=False)]
    return pd.concat(parts, ignore_index=True)


@dataclass(frozen=True)
class RidgeModel:
    """A ridge regression fitted by :func:`fit_ridge`; predicts inside the training range."""

    mean: np.ndarray       # (D,) feature means of the training set
    scale: np.ndarray      # (D,) their standard deviations (1 for constant features)
    coef: np.ndarray       # (D,) on standardised features
    intercept: float
    low: np.ndarray        # (D,) training range: a linear model must not extrapolate a feature
    high: np.ndarray       # it never saw (a root count twice the training maximum)

    def predict(self, features: np.ndarray) -> np.ndarray:
        clipped = np.clip(features, self.low, self.high)
        return self.intercept + ((clipped - self.mean) / self.scale) @ self.coef


def fit_ridge(features: np.ndarray, target: np.ndarray, alpha: float = 1e-3) -> RidgeModel:
    """Ridge regression on standardised (N, D) ``features``; ``alpha`` per sample (N·alpha·I)."""
    mean, scale = features.mean(axis=0), features.std(axis=0)
    scale = np.where(scale > 1e-12, scale, 1.0)
    z = (features - mean) / scale
    gram = z.T @ z + alpha * len(z) * np.eye(z.shape[1])
    coef = np.linalg.solve(gram, z.T @ (target - target.mean()))
    return RidgeModel(mean, scale, coef, float(target.mean()), features.min(axis=0),
                      features.max(axis=0))


def assign_block_folds(pois: pd.DataFrame, folds: int) -> np.ndarray:
    """Fold index (N,) per POI: each session's POIs in time order cut into ``folds`` stretches."""
    fold = np.empty(len(pois), dtype=np.int64)
    for rows in pois.groupby("session", sort=False).indices.values():
        order = rows[np.argsort(pois["t"].to_numpy()[rows], kind="stable")]
        fold[order] = np.minimum(np.arange(len(order)) * folds // len(order), folds - 1)
    return fold


def _select_alpha(x: np.ndarray, y: np.ndarray, fold: np.ndarray,
                  alphas: tuple[float, ...]) -> float:
    """The ridge strength with the lowest blocked-CV error over the folds given (inner loop)."""
    errors = []
    for alpha in alphas:
        sse = 0.0
        for f in np.unique(fold):
            test = fold == f
            sse += float(np.sum((fit_ridge(x[~test], y[~test], alpha).predict(x[test])
                                 - y[test]) ** 2))
        errors.append(sse)
    return alphas[int(np.argmin(errors))]


def cross_validated_rmse(x: np.ndarray, y: np.ndarray, fold: np.ndarray,
             alphas: tuple[float, ...]) -> tuple[float, float, list[float]]:
    """Outer blocked CV; the ridge strength is chosen inside each training set (nested)."""
    pred, const, chosen = np.empty_like(y), np.empty_like(y), []
    for f in np.unique(fold):
        test = fold == f
        inner = np.unique(fold[~test], return_inverse=True)[1]
        alpha = _select_alpha(x[~test], y[~test], inner, alphas) if len(alphas) > 1 else alphas[0]
        pred[test] = fit_ridge(x[~test], y[~test], alpha).predict(x[test])
        const[test] = y[~test].mean()
        chosen.append(alpha)
    return (float(np.sqrt(np.mean((pred - y) ** 2))), float(np.sqrt(np.mean((const - y) ** 2))),
            chosen)


def compute_oracle_floor(features: pd.DataFrame, labels: pd.DataFrame, pois: pd.DataFrame,
                         folds: int = 5, alphas: tuple[float, ...] = RIDGE_ALPHAS,
                         min_pois: int = 50) -> pd.DataFrame:
    """Cross-validated RMSE of the oracle and of the constant predictor, per experiment and label.

    Joined on ``poi_id``: ``features`` (:func:`extract_patch_features`), ``labels`` (``m_z``,
    ``m_omega``, ``m_p``) and ``pois`` (session, terrain, t). Each experiment ("whole", then
    every terrain with at least ``min_pois`` POIs) min–max normalises its labels over its own
    POIs. The ridge strength is picked from ``alphas`` by an inner blocked CV of each outer
    training set. Columns: experiment, metric, pois, rmse_oracle, rmse_constant, skill
    (1 − oracle/constant), alpha (median of the strengths chosen).
    """
    table = (pois[["poi_id", "session", "terrain", "t"]].merge(labels, on="poi_id")
             .merge(features, on="poi_id"))
    names = [c for c in features.columns if c != "poi_id"]
    if len(table) < folds * 2:
        raise OracleError(f"only {len(table)} POIs have features and labels; need >= {2 * folds}")
    experiments = [("whole", np.ones(len(table), bool))]
    experiments += [(str(t), (table["terrain"] == t).to_numpy())
                    for t, n in table["terrain"].value_counts(sort=False).items() if n >= min_pois]
    rows = []
    for name, mask in experiments:
        subset = table[mask]
        fold = assign_block_folds(subset, folds)
        x = subset[names].to_numpy(np.float64)
        # the metrics the labels hold: without a battery in every session there is no m_p
        for metric in (m for m in METRICS if m in table.columns):
            y = subset[metric].to_numpy(np.float64)
            span = y.max() - y.min()
            y = (y - y.min()) / (span if span > 0 else 1.0)
            oracle, constant, chosen = cross_validated_rmse(x, y, fold, tuple(alphas))
            rows.append({"experiment": name, "metric": metric, "pois": int(mask.sum()),
                         "rmse_oracle": oracle, "rmse_constant": constant,
                         "skill": 1.0 - oracle / constant if constant > 0 else np.nan,
                         "alpha": float(np.median(chosen))})
    return pd.DataFrame(rows)
