"""The distance and blur ablations: Table I's fold models fine-tuned, then scored view by view.

Both experiments start from the Whole networks the ``train`` stage saved for each fold
(``results/cv/models/whole-<split>-<view>-<network>-fold<k>.pt``), keep that fold's held-out POIs
and label scaler (so every number is in Table I's normalised units), and train for
``ablation.epochs`` at ``ablation.lr`` on the other folds' POIs:

- **distance** (paper Fig. 3): the UGV network on ground views up to ``max_distance_m`` (Table
  I's stop at ``train.crossval.ugv_max_distance_m``); each held-out view is scored alone and binned
  by its distance to the camera. The reference is the same fold's UAV Whole network on the same
  held-out POIs.
- **blur** (paper Fig. 4): the UAV network on aerial patches blurred as the ground camera's pixel
  footprint at a distance d would blur them (:mod:`uavterrain.ablation.kernels`); d = 0 is the
  Whole network itself, scored the same way.

Scores are per view: ``rmse`` of the metric (``m_z``) over the views of a bin or level, per fold.
At most ``eval_views_per_bin`` held-out views per distance bin are scored (a seeded draw): the CPU
budget, and a bin's RMSE needs no more.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import torch
import yaml

from uavterrain.ablation.errors import AblationError
from uavterrain.core.params import read_number
from uavterrain.learn.crossval import GROUP_COLUMN, CrossValConfig, CrossValData, paired_pois
from uavterrain.learn.dataset import PatchDataset, prepare_patch, select_labels
from uavterrain.learn.folds import spatial_validation_split, validation_split
from uavterrain.learn.precision import choose_precision
from uavterrain.learn.training import Checkpoint, load_checkpoint, predict, train_model

SCORE_COLUMNS = ("experiment", "split", "fold", "poi_id", "view_row", "distance_m", "level_m",
                 "label", "prediction")


@dataclass(frozen=True)
class AblationConfig:
    """The ``ablation`` section of params.yaml."""

    splits: tuple[str, ...]
    folds: int | None               # the first k of Table I's folds; None: every fold
    metric: str
    max_distance_m: float
    bin_m: float
    epochs: int
    lr: float
    train_pois: int | None          # fine-tuning POIs per fold (a seeded draw); None: all
    eval_views_per_bin: int
    blur_distances_m: tuple[float, ...]
    useful_margin: float
    seed: int

    @classmethod
    def from_params(cls, p: Mapping[str, Any]) -> AblationConfig:
        keys = ("splits", "folds", "metric", "max_distance_m", "bin_m", "epochs", "lr",
                "train_pois", "eval_views_per_bin", "blur_distances_m", "useful_margin", "seed")
        unknown, missing = sorted(set(p) - set(keys)), [k for k in keys if k not in p]
        if unknown or missing:
            raise AblationError(f"params ablation: unknown keys {unknown}, missing {missing}")
        splits = tuple(p["splits"]) if isinstance(p["splits"], list) else ()
        if not splits or set(splits) - {"random", "spatial"}:
            raise AblationError(f"params ablation.splits: a list of random/spatial, "
                                f"got {p['splits']!r}")
        folds = p["folds"]
        if folds is not None and (isinstance(folds, bool) or not isinstance(folds, int)
                                  or folds < 1):
            raise AblationError(f"params ablation.folds: a positive integer or null, got {folds!r}")
        train_pois = p["train_pois"]
        if train_pois is not None and (isinstance(train_pois, bool)
                                       or not isinstance(train_pois, int) or train_pois < 10):
            raise AblationError(f"params ablation.train_pois: an integer >= 10 or null, "
                                f"got {train_pois!r}")
        levels = p["blur_distances_m"]
        if not (isinstance(levels, list) and levels
                and all(isinstance(v, (int, float)) and v > 0 for v in levels)):
            raise AblationError(f"params ablation.blur_distances_m: positive distances, "
                                f"got {levels!r}")
        where = "ablation"
        return cls(splits, folds, str(p["metric"]),
                   read_number(p, "max_distance_m", where, error=AblationError),
                   read_number(p, "bin_m", where, error=AblationError),
                   int(read_number(p, "epochs", where, low=0, strict_low=False, integer=True,
                                   error=AblationError)),
                   read_number(p, "lr", where, error=AblationError), train_pois,
                   int(read_number(p, "eval_views_per_bin", where, integer=True,
                                   error=AblationError)),
                   tuple(float(v) for v in levels),
                   read_number(p, "useful_margin", where, low=0.0, strict_low=False,
                               error=AblationError),
                   int(read_number(p, "seed", where, low=0, strict_low=False, integer=True,
                                   error=AblationError)))


@dataclass(frozen=True)
class GroundCameraModel:
    """What the footprint needs of the calibrated ground camera: height (m), focal (px), pitch."""

    height_m: float
    focal_px: float
    pitch_deg: float

    @property
    def pitch_rad(self) -> float:
        return math.radians(self.pitch_deg)


def read_ground_camera(path: Path) -> GroundCameraModel:
    """The ground camera of ``data/calibration.yaml``: mount height and pitch, K's fy."""
    try:
        doc = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
        mount, K = doc["mount"], doc["intrinsics"]["camera_matrix"]
        return GroundCameraModel(float(mount["height_m"]), float(K[1][1]),
                                 float(mount["pitch_deg"]))
    except (OSError, yaml.YAMLError, KeyError, TypeError, IndexError, ValueError) as err:
        raise AblationError(f"{path}: no ground camera mount and intrinsics "
                            f"({type(err).__name__}: {err}); run the calibration stage") from err


def checkpoint_path(models_dir: Path, split: str, view: str, fold: int, metric: str) -> Path:
    """Table I's Whole model of a fold: the joint network, else the metric's own."""
    for network in ("joint", metric):
        path = Path(models_dir) / f"whole-{split}-{view}-{network}-fold{fold}.pt"
        if path.is_file():
            return path
    raise AblationError(f"no Whole model of fold {fold} ({split}, {view}) in {models_dir}: the "
                        "train stage keeps them with train.crossval.save_models: whole")


def table_folds(models_dir: Path, split: str, config: AblationConfig) -> list[list[str]]:
    """Table I's held-out POIs of each fold, as its UGV checkpoints record them."""
    folds: list[list[str]] = []
    while True:
        try:
            path = checkpoint_path(models_dir, split, "ugv", len(folds), config.metric)
        except AblationError:
            break
        folds.append(list(load_checkpoint(path).meta["held_out"]))
    if len(folds) < 2:
        raise AblationError(f"{models_dir}: fewer than two Whole {split} folds to ablate")
    return folds


class ViewRows(torch.utils.data.Dataset):
    """Explicit rows of one view's patch array, each with its POI's normalised targets."""

    def __init__(self, array: np.ndarray, rows: Sequence[int], targets: np.ndarray,
                 size_px: int) -> None:
        self.array, self.rows, self.size_px = array, list(rows), size_px
        self.targets = np.asarray(targets, np.float32)

    def __len__(self) -> int:
        return len(self.rows)

    def __getitem__(self, item: int) -> tuple[torch.Tensor, torch.Tensor]:
        return (prepare_patch(self.array[self.rows[item]], self.size_px),
                torch.from_numpy(self.targets[item]))


def sample_views(views: pd.DataFrame, bin_m: float, per_bin: int, seed: int) -> pd.DataFrame:
    """At most ``per_bin`` rows of ``views`` in each ``bin_m`` distance bin (seeded draw)."""
    bins = np.floor(views["distance_m"].to_numpy() / bin_m).astype(int)
    rng = np.random.default_rng(seed)
    keep = []
    for b in np.unique(bins):
        rows = np.flatnonzero(bins == b)
        keep.extend(rows if len(rows) <= per_bin else rng.choice(rows, per_bin, replace=False))
    return views.iloc[np.sort(np.asarray(keep, int))]


def _score(model: torch.nn.Module, checkpoint: Checkpoint, array: np.ndarray,
           views: pd.DataFrame, data: CrossValData, metric: str, size_px: int,
           device: torch.device, precision: str) -> pd.DataFrame:
    scaler = checkpoint.scaler
    targets = scaler.transform(select_labels(data.labels, views["poi_id"], scaler.metrics))
    out = predict(model, ViewRows(array, views["row"].astype(int), targets, size_px), device,
                  precision=precision)
    k = scaler.metrics.index(metric)
    return pd.DataFrame({"poi_id": views["poi_id"].to_numpy(), "view_row": views["row"].to_numpy(),
                         "distance_m": views["distance_m"].to_numpy(),
                         "label": targets[:, k], "prediction": out[:, k]})


@dataclass
class FoldContext:
    """One fold of one split: its held-out POIs, its training and validation POIs."""

    split: str
    fold: int
    held_out: list[str]
    train_ids: list[str]
    val_ids: list[str]
    pool: list[str]          # every training POI of the fold (train_ids + val_ids are a draw)


def fold_contexts(data: CrossValData, crossval: CrossValConfig, config: AblationConfig,
                  models_dir: Path, split: str) -> list[FoldContext]:
    """Table I's folds (the first ``config.folds``), with the validation cut it used."""
    pois = paired_pois(data, crossval.ugv_max_distance_m)
    folds = table_folds(models_dir, split, config)
    used = len(folds) if config.folds is None else min(config.folds, len(folds))
    contexts = []
    for fold in range(used):
        pool = [p for k, part in enumerate(folds) if k != fold for p in part]
        train_val = pool
        rng = np.random.default_rng((config.seed, fold))
        if config.train_pois is not None and len(train_val) > config.train_pois:
            # the CPU budget: fine-tuning needs fewer POIs than training did
            train_val = sorted(rng.choice(train_val, config.train_pois, replace=False).tolist())
        if split == "random":
            train_ids, val_ids = validation_split(train_val, crossval.validation_fraction, rng)
        else:
            train_ids, val_ids = spatial_validation_split(
                pois, train_val, crossval.validation_fraction, crossval.block_m, rng,
                data.patch_size_m, group_column=GROUP_COLUMN)
        contexts.append(FoldContext(split, fold, folds[fold], list(train_ids), list(val_ids),
                                    pool))
    return contexts


def fine_tune(checkpoint: Checkpoint, data: CrossValData, array: np.ndarray, view: str,
              context: FoldContext, config: AblationConfig, crossval: CrossValConfig,
              max_distance_m: float | None, size_px: int, device: torch.device,
              precision: str) -> torch.nn.Module:
    """The checkpoint's network trained ``config.epochs`` more on the fold's training POIs."""
    model = checkpoint.model
    if config.epochs == 0:
        return model
    seed = int(config.seed * 1000 + context.fold)
    train_ds, val_ds = (PatchDataset(data.index, array, data.labels, ids, view,
                                     checkpoint.scaler, size_px, seed + salt, max_distance_m,
                                     augment=crossval.augment and salt == 0)
                        for salt, ids in enumerate((context.train_ids, context.val_ids)))
    model, _ = train_model(model, train_ds, val_ds, config.epochs, crossval.batch_size,
                           config.lr, seed, device, progress=False, precision=precision,
                           schedule="constant")
    return model


def _precision(crossval: CrossValConfig, device: torch.device, size_px: int) -> str:
    return choose_precision(crossval.precision, device, size_px=size_px).precision


def run_distance(data: CrossValData, crossval: CrossValConfig, config: AblationConfig,
                 models_dir: Path, size_px: int, device: torch.device) -> pd.DataFrame:
    """Per held-out view: the fine-tuned UGV network's score (``experiment`` ugv) and the fold's
    UAV Whole network on the same POIs (``experiment`` uav_whole); :data:`SCORE_COLUMNS`."""
    precision = _precision(crossval, device, size_px)
    parts = []
    for split in config.splits:
        for context in fold_contexts(data, crossval, config, models_dir, split):
            held = set(context.held_out)
            ugv = data.index[(data.index["view"] == "ugv") & data.index["poi_id"].isin(held)
                             & (data.index["distance_m"] <= config.max_distance_m)]
            ugv = sample_views(ugv, config.bin_m, config.eval_views_per_bin,
                               config.seed * 1000 + context.fold)
            checkpoint = load_checkpoint(checkpoint_path(models_dir, split, "ugv", context.fold,
                                                         config.metric))
            model = fine_tune(checkpoint, data, data.arrays["ugv"], "ugv", context, config,
                              crossval, config.max_distance_m, size_px, device, precision)
            scored = _score(model, checkpoint, data.arrays["ugv"], ugv, data, config.metric,
                            size_px, device, precision)
            parts.append(scored.assign(experiment="ugv", split=split, fold=context.fold,
                                       level_m=np.nan))
            # the constant predictor (the fold's training mean) on the same views
            constant = float(np.mean(checkpoint.scaler.transform(select_labels(
                data.labels, context.pool, checkpoint.scaler.metrics))[
                :, checkpoint.scaler.metrics.index(config.metric)]))
            parts.append(scored.assign(experiment="constant", prediction=constant, split=split,
                                       fold=context.fold, level_m=np.nan))
            uav_ckpt = load_checkpoint(checkpoint_path(models_dir, split, "uav", context.fold,
                                                       config.metric))
            uav = _first_views(data.index, "uav", held)
            scored = _score(uav_ckpt.model, uav_ckpt, data.arrays["uav"], uav, data,
                            config.metric, size_px, device, precision)
            parts.append(scored.assign(experiment="uav_whole", split=split, fold=context.fold,
                                       level_m=np.nan))
    return pd.concat(parts, ignore_index=True)[list(SCORE_COLUMNS)]


def _first_views(index: pd.DataFrame, view: str, poi_ids: set[str]) -> pd.DataFrame:
    """One view per POI (the first in the index): the drone's views of a POI are a second
    apart and alike."""
    rows = index[(index["view"] == view) & index["poi_id"].isin(poi_ids)]
    return rows.drop_duplicates("poi_id")


def run_blur(data: CrossValData, crossval: CrossValConfig, config: AblationConfig,
             models_dir: Path, size_px: int, device: torch.device,
             blurred: Mapping[float, np.ndarray]) -> pd.DataFrame:
    """Per held-out POI and blur level (``level_m``: the simulated distance, 0 = no blur): the
    UAV network fine-tuned on patches blurred to that level; ``blurred`` maps level -> the
    blurred UAV array (level 0 is the array itself)."""
    precision = _precision(crossval, device, size_px)
    parts = []
    for split in config.splits:
        for context in fold_contexts(data, crossval, config, models_dir, split):
            uav = _first_views(data.index, "uav", set(context.held_out))
            for level, array in sorted(blurred.items()):
                checkpoint = load_checkpoint(checkpoint_path(models_dir, split, "uav",
                                                             context.fold, config.metric))
                model = checkpoint.model if level == 0 else fine_tune(
                    checkpoint, data, array, "uav", context, config, crossval, None, size_px,
                    device, precision)
                scored = _score(model, checkpoint, array, uav, data, config.metric, size_px,
                                device, precision)
                parts.append(scored.assign(experiment="uav_blur", split=split,
                                           fold=context.fold, level_m=float(level)))
    return pd.concat(parts, ignore_index=True)[list(SCORE_COLUMNS)]


def rmse_by(scores: pd.DataFrame, by: str) -> pd.DataFrame:
    """RMSE per (split, experiment, fold, ``by``), then mean and std over folds and the count."""
    per_fold = (scores.assign(sq=(scores["prediction"] - scores["label"]) ** 2)
                .groupby(["split", "experiment", by, "fold"])
                .agg(mse=("sq", "mean"), n=("sq", "size")).reset_index())
    per_fold["rmse"] = np.sqrt(per_fold["mse"])
    return (per_fold.groupby(["split", "experiment", by])
            .agg(n=("n", "sum"), rmse_mean=("rmse", "mean"), rmse_std=("rmse", "std"),
                 folds=("fold", "nunique")).reset_index())


def distance_bins(scores: pd.DataFrame, bin_m: float, experiment: str = "ugv") -> pd.DataFrame:
    """One experiment's scores (the UGV network's, or the ``constant`` predictor's on the same
    views) binned by distance: ``bin`` (lower edge, m), ``bin_centre_m``."""
    ugv = scores[scores["experiment"] == experiment].copy()
    ugv["bin"] = np.floor(ugv["distance_m"] / bin_m) * bin_m
    table = rmse_by(ugv, "bin")
    table["bin_centre_m"] = table["bin"] + bin_m / 2
    return table


def useful_range_m(scores: pd.DataFrame, bin_m: float, margin: float) -> dict[str, Any]:
    """Per fold, the distance from which the UGV stops being useful: the lower edge of the first
    bin from which on every bin's UGV RMSE exceeds (1 + margin) × the fold's UAV Whole RMSE on
    the same POIs; ``None`` where no such bin exists (the ground view is never worse for good)."""
    out: dict[str, Any] = {}
    for split, part in scores.groupby("split"):
        per_fold: dict[int, float | None] = {}
        for fold, f in part.groupby("fold"):
            uav = f[f["experiment"] == "uav_whole"]
            reference = math.sqrt(float(np.mean((uav["prediction"] - uav["label"]) ** 2)))
            bins = distance_bins(f, bin_m).sort_values("bin")
            worse = (bins["rmse_mean"] > (1 + margin) * reference).to_numpy()
            # the start of the trailing run of worse bins
            tail = len(worse) - int(np.argmin(worse[::-1])) if not worse.all() else 0
            per_fold[int(fold)] = None if tail == len(worse) else float(bins["bin"].iloc[tail])
        found = [v for v in per_fold.values() if v is not None]
        out[str(split)] = {
            "per_fold_m": per_fold, "folds_crossing": len(found), "folds": len(per_fold),
            "mean_m": float(np.mean(found)) if found else None,
            "std_m": float(np.std(found, ddof=1)) if len(found) > 1 else None}
    return out

def monotonicity(scores: pd.DataFrame, by: str) -> dict[str, dict[str, Any]]:
    """Per split: Spearman's ρ of each fold's RMSE against ``by`` (a distance bin, a blur level),
    and how many folds' ρ are positive: whether the error grows, as measured."""
    from scipy import stats

    out = {}
    for split, part in scores.groupby("split"):
        per_fold = []
        for _, fold in part.groupby("fold"):
            rmse = (fold.assign(sq=(fold["prediction"] - fold["label"]) ** 2)
                    .groupby(by)["sq"].mean() ** 0.5)
            per_fold.append(float(stats.spearmanr(rmse.index, rmse.to_numpy()).statistic)
                            if len(rmse) > 2 else float("nan"))
        out[str(split)] = {"per_fold": per_fold, "mean": float(np.nanmean(per_fold)),
                           "positive_folds": int(np.sum(np.array(per_fold) > 0)),
                           "folds": len(per_fold)}
    return out
