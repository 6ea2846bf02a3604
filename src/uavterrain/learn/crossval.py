"""The cross-validation protocol behind Table I (paper Sec. III-D, IV-A), as read here.

- **Pairs.** Only POIs seen from both views are used (a UAV view, and a UGV view within
  ``ugv_max_distance_m`` of the camera), so every held-out POI is scored from both views.
- **Rows are experiments.** ``whole`` trains, normalises and scores on all paired POIs; each
  terrain row does the same within that terrain only (the paper's Whole row lies below every
  terrain row for M_z on UGV, which one pooled model cannot produce).
- **Folds.** ``k`` folds are drawn once over all paired POIs per split mode; a terrain row's fold
  ``i`` is the Whole fold ``i`` restricted to that terrain, so the rows share their partition
  (and a terrain model may start from the Whole model of its fold without ever having seen its
  held-out POIs: ``subset_init`` ``whole`` fine-tunes it, ``recalibrate`` refits its outputs'
  logit scale and shift to the row's label units, :func:`recalibrate_to_rows`). ``random``:
  the paper's split over POIs. ``spatial``: whole blocks of ground per session, POIs at block
  borders dropped, so no patch of one fold overlaps another's.
- **Validation.** Within each fold, ``validation_fraction`` of the training POIs is held back for
  checkpoint selection: at random (random mode) or as whole blocks (spatial mode). Label scaling
  is fitted on the fold's training POIs (validation included), never on the held-out fold.
- **Networks.** ``joint``: one network with the metrics as outputs per view; ``per_metric``:
  one network per (view, metric), as in the paper. The protocol never differs between views.
  The metrics are those ``data/labels.parquet`` holds
  (:func:`~uavterrain.learn.dataset.label_metrics`): without a battery table in every session
  there is no M_p to predict.
- **Scoring.** Each held-out POI is shown once, through one of its views drawn at random (the
  same draw rule as in training), and the prediction is compared with its label in the
  experiment's normalised units; the constant predictor is the mean normalised training label.
"""

from __future__ import annotations

import copy
import json
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import torch

from uavterrain.core.contracts import VIEWS
from uavterrain.learn.dataset import LabelScaler, PatchDataset, label_metrics, paired_poi_ids
from uavterrain.learn.errors import LearnError
from uavterrain.learn.folds import (
    random_folds,
    spatial_folds,
    spatial_validation_split,
    training_ids,
    validation_split,
)
from uavterrain.learn.model import TerrainPredictor
from uavterrain.learn.precision import REQUESTED_PRECISIONS, PrecisionError, choose_precision
from uavterrain.learn.scoring import score_folds
from uavterrain.learn.training import fit_logit_calibration, predict, save_checkpoint, train_model

WHOLE = "whole"
SPLITS = ("random", "spatial")
#: docs/design.md's columns, plus two reference predictors fitted on the same training POIs:
#: ``constant`` (their mean label) and ``terrain_mean`` (the mean label of the POI's terrain)
PREDICTION_COLUMNS = ("experiment", "split", "fold", "view", "metric", "poi_id", "terrain",
                      "label", "prediction", "constant", "terrain_mean")
#: the session column groups POIs into separate planes (each site has its own ENU origin)
GROUP_COLUMN = "session"


class CrossValError(LearnError, ValueError):
    """The cross-validation cannot be planned or run with these parameters or data."""


@dataclass(frozen=True)
class CrossValConfig:
    """The ``train`` section of params.yaml (see there for each key's meaning)."""

    seed: int
    folds: int
    validation_fraction: float
    ugv_max_distance_m: float
    block_m: float
    splits: tuple[str, ...]
    spatial_rows: str
    networks: str
    subset_init: str
    head_init: str
    epochs: int
    subset_epochs: int
    batch_size: int
    lr: float
    subset_lr: float | None
    schedule: str
    precision: str
    augment: bool
    size_px: int | None
    weights_path: str | None
    save_models: str

    @classmethod
    def from_params(cls, section: Mapping[str, Any]) -> CrossValConfig:
        names = {f.name for f in fields(cls)}
        missing, extra = names - set(section), set(section) - names
        if missing or extra:
            raise CrossValError(f"train section: missing keys {sorted(missing)}, "
                                f"unknown keys {sorted(extra)}")
        values = dict(section)
        values["splits"] = tuple(values["splits"])
        config = cls(**values)
        config.check()
        return config

    def check(self) -> None:
        choices = {"spatial_rows": ("whole", "all"), "networks": ("joint", "per_metric"),
                   "subset_init": ("scratch", "whole", "recalibrate"),
                   "head_init": ("mean", "random"), "save_models": ("none", "whole", "all"),
                   "precision": REQUESTED_PRECISIONS}
        for key, options in choices.items():
            if getattr(self, key) not in options:
                raise CrossValError(f"train.{key} must be one of {options}, "
                                    f"got {getattr(self, key)!r}")
        if not self.splits or set(self.splits) - set(SPLITS):
            raise CrossValError(f"train.splits must be a non-empty subset of {SPLITS}, "
                                f"got {list(self.splits)}")
        for key in ("folds", "epochs", "subset_epochs", "batch_size"):
            value = getattr(self, key)
            # a recalibrated Whole network is a terrain row's model even without fine-tuning
            least = 0 if key == "subset_epochs" and self.subset_init == "recalibrate" else 1
            if isinstance(value, bool) or not isinstance(value, int) or value < least:
                raise CrossValError(f"train.{key} must be an integer >= {least}, got {value!r}")
        if self.folds < 2:
            raise CrossValError(f"train.folds must be ≥ 2, got {self.folds}")
        for key in ("lr", "subset_lr"):
            value = getattr(self, key)
            if value is None and key == "subset_lr":
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
                raise CrossValError(f"train.{key} must be a positive number, got {value!r}")

    @property
    def terrain_lr(self) -> float:
        """The (peak) rate of the terrain rows: ``subset_lr``, or ``lr`` when it is null."""
        return self.lr if self.subset_lr is None else float(self.subset_lr)

    def networks_metrics(self, metrics: Sequence[str]) -> list[tuple[str, ...]]:
        """The metric tuple each network of one (experiment, split, view, fold) regresses, of
        the ``metrics`` the labels hold."""
        metrics = tuple(metrics)
        return [metrics] if self.networks == "joint" else [(m,) for m in metrics]


@dataclass(frozen=True)
class Experiment:
    """One row of Table I in one split mode."""

    name: str  # "whole" or a terrain
    split: str

    @property
    def key(self) -> str:
        return f"{self.name}-{self.split}"


def plan_experiments(config: CrossValConfig, terrains: list[str]) -> list[Experiment]:
    """Whole rows first (terrain rows may start from their models), then each terrain row; the
    spatial mode covers the terrain rows only when ``spatial_rows`` is ``all``."""
    plan = [Experiment(WHOLE, split) for split in config.splits]
    for split in config.splits:
        if split == "spatial" and config.spatial_rows == "whole":
            continue
        plan += [Experiment(terrain, split) for terrain in terrains]
    return plan


def make_folds(pois: pd.DataFrame, split: str, config: CrossValConfig,
               patch_size_m: float) -> list[list[str]]:
    """Held-out POI ids of each fold over all paired ``pois`` (poi_id, session, x, y); a spatial
    fold keeps its patches (``patch_size_m`` wide) off every other fold's."""
    rng = np.random.default_rng((config.seed, SPLITS.index(split)))
    if split == "random":
        return random_folds(pois["poi_id"].tolist(), config.folds, rng)
    return spatial_folds(pois, config.folds, config.block_m, rng, patch_size_m,
                         group_column=GROUP_COLUMN)


def paired_pois(data: CrossValData, ugv_max_distance_m: float) -> pd.DataFrame:
    """The rows of ``data.pois`` that are labelled and seen from both views (a UGV view within
    ``ugv_max_distance_m``): every experiment's POIs."""
    paired = paired_poi_ids(data.index, ugv_max_distance_m)
    if not paired:
        raise CrossValError("no POI is seen from both views; nothing to cross-validate")
    labelled = set(data.labels["poi_id"])
    return data.pois.set_index("poi_id").loc[[p for p in paired if p in labelled]].reset_index()


def spatial_fold_draws(pois: pd.DataFrame, config: CrossValConfig, draws: int,
                       patch_size_m: float) -> list[list[list[str]]]:
    """``draws`` spatial partitions of ``pois`` (:func:`make_folds` under the seeds
    ``config.seed``, ``config.seed + 1``, ...): draw 0 is the one the networks are trained on."""
    return [make_folds(pois, "spatial", replace(config, seed=config.seed + k), patch_size_m)
            for k in range(draws)]


def restrict_folds(folds: list[list[str]], keep: set[str], what: str) -> list[list[str]]:
    """Each fold restricted to ``keep``; an empty fold is an error naming the row."""
    restricted = [[p for p in part if p in keep] for part in folds]
    empty = [i for i, part in enumerate(restricted) if not part]
    if empty:
        raise CrossValError(f"{what}: folds {empty} hold no POI of this row; use fewer folds or "
                            "smaller spatial blocks")
    return restricted


@dataclass
class CrossValResult:
    predictions: pd.DataFrame  # PREDICTION_COLUMNS
    history: pd.DataFrame      # experiment, split, view, network, fold, epoch, train_loss, val_loss
    timings: pd.DataFrame      # experiment, split, view, seconds, images
    precision: str = "fp32"    # what every network ran in: train.crossval.precision resolved
    precision_reason: str = ""  # why: auto's rule, or "set explicitly"


@dataclass(frozen=True)
class CrossValData:
    """What the stage reads: the patch index, one array per view, labels and POIs."""

    index: pd.DataFrame
    arrays: Mapping[str, np.ndarray]
    labels: pd.DataFrame
    pois: pd.DataFrame
    patch_size_m: float     # the side of every patch on the ground, as the patches stage cut it

    @property
    def metrics(self) -> tuple[str, ...]:
        """The metrics the labels hold, in METRICS order: what every network regresses."""
        return label_metrics(self.labels)


def _fold_seed(config: CrossValConfig, experiment: Experiment, fold: int, salt: int) -> int:
    key = (config.seed, SPLITS.index(experiment.split), fold, salt,
           *experiment.name.encode("utf-8"))
    return int(np.random.default_rng(key).integers(2**31 - 1))


def _size_px(config: CrossValConfig, arrays: Mapping[str, np.ndarray]) -> int:
    stored = {int(a.shape[1]) for a in arrays.values()}
    if config.size_px is not None:
        return int(config.size_px)
    if len(stored) != 1:
        raise CrossValError(f"the view arrays hold different patch sizes {sorted(stored)}; set "
                            "train.size_px")
    return stored.pop()


def run_crossval(data: CrossValData, config: CrossValConfig, device: torch.device,
                 models_dir: Path | None = None, progress: bool = True) -> CrossValResult:
    """Every planned experiment × fold × view (× metric network): train, select, score."""
    pois = paired_pois(data, config.ugv_max_distance_m)
    paired = pois["poi_id"].tolist()
    terrain_of = dict(zip(pois["poi_id"], pois["terrain"]))
    terrains = sorted(pois["terrain"].unique())
    plan = plan_experiments(config, terrains)
    size_px = _size_px(config, data.arrays)
    try:
        choice = choose_precision(config.precision, device, size_px=size_px)
    except PrecisionError as err:
        raise CrossValError(f"train.crossval.precision {err}") from err
    precision = choice.precision
    print(f"cross-validation on {device}: {choice.describe()}", flush=True)
    whole_folds = {split: make_folds(pois, split, config, data.patch_size_m)
                   for split in config.splits}
    whole_states: dict[tuple[str, str, int, tuple[str, ...]], dict[str, torch.Tensor]] = {}
    rows: list[pd.DataFrame] = []
    history: list[dict[str, Any]] = []
    timings: list[dict[str, Any]] = []
    networks = config.networks_metrics(data.metrics)
    units = len(plan) * config.folds * len(VIEWS) * len(networks)
    bar = None
    if progress:
        from tqdm.auto import tqdm
        bar = tqdm(total=units, desc="cross-validation", unit="net")
    for experiment in plan:
        members = set(paired) if experiment.name == WHOLE else {
            p for p in paired if terrain_of[p] == experiment.name}
        folds = restrict_folds(whole_folds[experiment.split], members, experiment.key)
        epochs = config.epochs if experiment.name == WHOLE else config.subset_epochs
        lr = config.lr if experiment.name == WHOLE else config.terrain_lr
        for fold in range(config.folds):
            train_val = training_ids(folds, fold)
            split_rng = np.random.default_rng(_fold_seed(config, experiment, fold, 0))
            if experiment.split == "random":
                train_ids, val_ids = validation_split(train_val, config.validation_fraction,
                                                      split_rng)
            else:
                train_ids, val_ids = spatial_validation_split(
                    pois, train_val, config.validation_fraction, config.block_m, split_rng,
                    data.patch_size_m, group_column=GROUP_COLUMN)
            for view in VIEWS:
                max_distance = config.ugv_max_distance_m if view == "ugv" else None
                started, images = time.perf_counter(), 0
                for metrics in networks:
                    scaler = LabelScaler.fit(data.labels, train_val, metrics)
                    seed = _fold_seed(config, experiment, fold, 1 + VIEWS.index(view))
                    train_ds, val_ds, test_ds = (
                        PatchDataset(data.index, data.arrays[view], data.labels, ids, view,
                                     scaler, size_px, seed + salt, max_distance,
                                     augment=config.augment and salt == 0)
                        for salt, ids in enumerate((train_ids, val_ids, folds[fold])))
                    torch.manual_seed(seed)  # the initial weights, whatever ran before
                    model = TerrainPredictor(outputs=len(metrics), weights_path=config.weights_path)
                    start_key = (experiment.split, view, fold, metrics)
                    constant = constant_prediction(scaler, data.labels, train_val)
                    fit_history: list[dict[str, Any]] = []
                    if experiment.name != WHOLE and config.subset_init != "scratch":
                        if start_key not in whole_states:
                            raise CrossValError(f"{experiment.key}: no whole model of fold {fold} "
                                                f"({view}) to start from")
                        model.load_state_dict(whole_states[start_key])
                        if config.subset_init == "recalibrate":
                            fit_history = recalibrate_to_rows(model, train_ds, val_ds, device,
                                                              precision)
                            images += len(train_ds) + len(val_ds)
                    elif config.head_init == "mean":
                        model.start_at_mean(constant)
                    network = "joint" if len(metrics) > 1 else metrics[0]
                    if epochs > 0:
                        model, trained = train_model(
                            model, train_ds, val_ds, epochs, config.batch_size, lr, seed,
                            device, progress=False, precision=precision,
                            schedule=config.schedule)
                        fit_history = fit_history + trained
                    images += epochs * (len(train_ds) + len(val_ds)) + len(test_ds)
                    if experiment.name == WHOLE:
                        whole_states[start_key] = {k: v.detach().cpu().clone()
                                                   for k, v in model.state_dict().items()}
                    predicted = predict(model, test_ds, device, precision=precision)
                    by_terrain = terrain_mean_prediction(scaler, data.labels, train_val,
                                                         terrain_of)
                    rows.append(_prediction_rows(experiment, fold, view, metrics, test_ds,
                                                 predicted, constant, by_terrain, terrain_of))
                    history += [{"experiment": experiment.name, "split": experiment.split,
                                 "view": view, "network": network, "fold": fold, **h}
                                for h in fit_history]
                    if models_dir is not None and _keeps_model(config, experiment):
                        save_checkpoint(
                            models_dir / f"{experiment.key}-{view}-{network}-fold{fold}.pt",
                            model.cpu(), scaler,
                            {"experiment": experiment.name, "split": experiment.split,
                             "view": view, "fold": fold, "size_px": size_px,
                             "ugv_max_distance_m": float(config.ugv_max_distance_m),
                             "held_out": list(folds[fold])})
                    if bar is not None:
                        best = min(h["val_loss"] for h in fit_history)
                        bar.set_postfix_str(f"{experiment.key} {view} {network} fold {fold}: "
                                            f"val {best:.4f}")
                        bar.update()
                timings.append({"experiment": experiment.name, "split": experiment.split,
                                "view": view, "fold": fold,
                                "seconds": time.perf_counter() - started, "images": images})
    if bar is not None:
        bar.close()
    predictions = pd.concat(rows, ignore_index=True)[list(PREDICTION_COLUMNS)]
    return CrossValResult(predictions, pd.DataFrame(history), pd.DataFrame(timings),
                          precision=precision, precision_reason=choice.reason)


def recalibrate_to_rows(model: TerrainPredictor, train_ds: PatchDataset, val_ds: PatchDataset,
                        device: torch.device, precision: str) -> list[dict[str, Any]]:
    """Recalibrate a Whole network's outputs to a terrain row's label units, in place.

    A terrain row normalises its labels within the terrain, so the Whole network's outputs are
    in other units (and, a short run's predictions being squeezed towards the Whole mean, off
    that terrain's mean too). Per metric, two numbers map its logit ``z`` to ``scale·z + shift``,
    fitted by least squares on the row's training POIs (:func:`fit_logit_calibration`; the
    views are the training draw's, unmirrored). Returns one history row (epoch 0): the MSE on
    those POIs and on the validation POIs after the fit.
    """
    plain = copy.copy(train_ds)
    plain.augment = False
    logits = predict(model, plain, device, precision=precision, logits=True)
    scale, shift = fit_logit_calibration(logits, train_ds.targets)
    model.rescale_logits(scale, shift)
    fitted = 1.0 / (1.0 + np.exp(-(scale * logits + shift)))
    val_error = predict(model, val_ds, device, precision=precision) - val_ds.targets
    return [{"epoch": 0, "train_loss": float(np.mean((fitted - train_ds.targets) ** 2)),
             "val_loss": float(np.mean(val_error**2))}]


def constant_prediction(scaler: LabelScaler, labels: pd.DataFrame, ids: list[str]) -> np.ndarray:
    """``(M,)`` the constant predictor: the mean normalised label of the training POIs."""
    values = labels.set_index("poi_id").loc[ids, list(scaler.metrics)].to_numpy(np.float64)
    return scaler.transform(values).mean(axis=0)


def terrain_mean_prediction(scaler: LabelScaler, labels: pd.DataFrame, ids: list[str],
                            terrain_of: Mapping[str, str]) -> pd.DataFrame:
    """The terrain-mean predictor: ``(terrains, M)`` mean normalised label of the training POIs
    of each terrain (what recognising the terrain alone would predict)."""
    values = labels.set_index("poi_id").loc[ids, list(scaler.metrics)].to_numpy(np.float64)
    table = pd.DataFrame(scaler.transform(values), columns=list(scaler.metrics))
    return table.groupby(np.array([terrain_of[p] for p in ids])).mean()


def _keeps_model(config: CrossValConfig, experiment: Experiment) -> bool:
    return config.save_models == "all" or (config.save_models == "whole"
                                           and experiment.name == WHOLE)


def _prediction_rows(experiment: Experiment, fold: int, view: str, metrics: tuple[str, ...],
                     test_ds: PatchDataset, predicted: np.ndarray, constant: np.ndarray,
                     by_terrain: pd.DataFrame, terrain_of: Mapping[str, str]) -> pd.DataFrame:
    if predicted.shape != test_ds.targets.shape:
        raise CrossValError(f"{experiment.key} fold {fold} {view}: predictions of shape "
                            f"{predicted.shape} for targets {test_ds.targets.shape}")
    n = len(test_ds)
    terrains = [terrain_of[p] for p in test_ds.poi_ids]
    unseen = sorted(set(terrains) - set(by_terrain.index))
    if unseen:
        raise CrossValError(f"{experiment.key} fold {fold}: terrains {unseen} have no training "
                            "POI")
    frames = []
    for j, metric in enumerate(metrics):
        frames.append(pd.DataFrame({
            "experiment": experiment.name, "split": experiment.split, "fold": fold,
            "view": view, "metric": metric, "poi_id": test_ds.poi_ids, "terrain": terrains,
            # float64 again from the float32 targets: the label in the experiment's units
            "label": test_ds.targets[:, j].astype(np.float64),
            "prediction": predicted[:, j], "constant": np.full(n, constant[j]),
            "terrain_mean": by_terrain.loc[terrains, metric].to_numpy()}))
    return pd.concat(frames, ignore_index=True)


def read_crossval_data(data_dir: Path) -> CrossValData:
    """The patch index and arrays (memory-mapped), labels and POIs under ``data_dir``."""
    try:
        index = pd.read_parquet(data_dir / "patches" / "index.parquet")
        arrays = {view: np.load(data_dir / "patches" / f"{view}.npy", mmap_mode="r")
                  for view in VIEWS}
        labels = pd.read_parquet(data_dir / "labels.parquet")
        pois = pd.read_parquet(data_dir / "pois.parquet")
    except (OSError, ValueError) as err:
        raise CrossValError(f"cannot read the training data under {data_dir}: {err}") from err
    try:
        metrics = label_metrics(labels)
    except LearnError as err:
        raise CrossValError(f"{data_dir / 'labels.parquet'}: {err}") from err
    for name, table, columns in (("pois.parquet", pois, ("poi_id", "session", "terrain", "x", "y")),
                                 ("labels.parquet", labels, ("poi_id", *metrics)),
                                 ("patches/index.parquet", index,
                                  ("poi_id", "view", "row", "distance_m"))):
        lacking = [c for c in columns if c not in table.columns]
        if lacking:
            raise CrossValError(f"{data_dir / name} lacks the columns {lacking}")
    try:
        summary = json.loads((data_dir / "patches" / "summary.json").read_text(encoding="utf-8"))
        patch_size_m = float(summary["patch"]["size_m"])
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise CrossValError(f"{data_dir / 'patches' / 'summary.json'} does not state the patch "
                            f"size (patch.size_m): {err}") from err
    return CrossValData(index, arrays, labels, pois, patch_size_m)


__all__ = [
    "PREDICTION_COLUMNS",
    "SPLITS",
    "VIEWS",
    "WHOLE",
    "CrossValConfig",
    "CrossValData",
    "CrossValError",
    "CrossValResult",
    "Experiment",
    "constant_prediction",
    "make_folds",
    "paired_pois",
    "plan_experiments",
    "read_crossval_data",
    "read_crossval_result",
    "recalibrate_to_rows",
    "restrict_folds",
    "run_crossval",
    "spatial_fold_draws",
    "terrain_mean_prediction",
    "write_crossval_tables",
]


def write_crossval_tables(result: CrossValResult, folder: Path) -> None:
    """The stage's tables in ``folder`` (``results/cv``): predictions, history, timings, the fold
    scores, and one small CSV per Whole-row validation curve under ``plots/`` for ``dvc plots``."""
    result.predictions.to_parquet(folder / "predictions.parquet", index=False)
    result.history.to_csv(folder / "history.csv", index=False)
    result.timings.to_csv(folder / "timings.csv", index=False)
    score_folds(result.predictions).to_csv(folder / "fold_scores.csv", index=False)
    (folder / "plots").mkdir(exist_ok=True)
    whole = result.history[result.history["experiment"] == WHOLE]
    for (split, view), curve in whole.groupby(["split", "view"]):
        wide = curve.pivot_table(index="epoch", columns="fold", values="val_loss")
        wide.columns = [f"val_loss_fold{f}" for f in wide.columns]
        wide.reset_index().to_csv(folder / "plots" / f"whole_{split}_{view}.csv", index=False)


def read_crossval_result(folder: Path) -> CrossValResult:
    """What :func:`write_crossval_tables` and the stage's ``metrics.json`` hold, read back."""
    try:
        run = json.loads((folder / "metrics.json").read_text(encoding="utf-8")).get("run", {})
        return CrossValResult(pd.read_parquet(folder / "predictions.parquet"),
                              pd.read_csv(folder / "history.csv"),
                              pd.read_csv(folder / "timings.csv"),
                              precision=run.get("precision", "unknown"),
                              precision_reason=run.get("precision_reason", ""))
    except (OSError, ValueError) as err:
        raise CrossValError(f"cannot read the cross-validation results in {folder}: {err}; "
                            "run dvc repro train") from err
