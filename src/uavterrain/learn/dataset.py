"""What the predictor learns from: label normalisation and the patch dataset (paper Sec. III-D).

- :class:`LabelScaler`: min-max per metric, fitted on the training POIs of one fold only, so the
  held-out labels never shape the targets; saved with each model (:meth:`LabelScaler.to_dict`).
- :class:`PatchDataset`: one item per POI; each time a POI is drawn, one of its views is chosen at
  random (the paper's viewpoint invariance). The draw depends only on ``(rng_seed, epoch, item)``,
  so it is reproducible and does not depend on DataLoader workers.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
import torch
import torch.nn.functional as F

from uavterrain.core.contracts import METRICS, present_metrics
from uavterrain.learn.errors import LearnError


class DataError(LearnError, ValueError):
    """Training data cannot be assembled: bad arguments, missing labels or views."""


def ordered_metrics(names: Iterable[str]) -> tuple[str, ...]:
    """The distinct metric ``names`` in :data:`METRICS` order (any other name after, sorted).

    >>> ordered_metrics(["m_omega", "m_z", "m_omega"])
    ('m_z', 'm_omega')
    """
    names = set(names)
    return (*(m for m in METRICS if m in names), *sorted(names - set(METRICS)))


def label_metrics(labels: pd.DataFrame) -> tuple[str, ...]:
    """The metrics ``data/labels.parquet`` holds (see ``core.contracts.present_metrics``)."""
    return present_metrics(labels.columns, "labels", DataError)


@dataclass(frozen=True)
class LabelScaler:
    """Min-max normalisation per metric: ``(y - low) / (high - low)``."""

    metrics: tuple[str, ...]
    low: tuple[float, ...]
    high: tuple[float, ...]

    @classmethod
    def fit(cls, labels: pd.DataFrame, poi_ids: Sequence[str],
            metrics: Sequence[str] | None = None) -> LabelScaler:
        """Fit on the labels of ``poi_ids`` only (the training POIs of one fold); ``metrics``:
        by default those the labels hold (:func:`label_metrics`)."""
        metrics = label_metrics(labels) if metrics is None else tuple(metrics)
        values = select_labels(labels, poi_ids, metrics)
        low, high = values.min(axis=0), values.max(axis=0)
        flat = [m for m, lo, hi in zip(metrics, low, high) if not hi > lo]
        if flat:
            raise DataError(f"labels {flat} are constant over the {len(values)} training POIs; "
                            "min-max normalisation is undefined")
        return cls(tuple(metrics), tuple(map(float, low)), tuple(map(float, high)))

    def transform(self, values: np.ndarray) -> np.ndarray:
        """``(N, M)`` raw labels -> ``(N, M)`` normalised (held-out POIs may leave [0, 1])."""
        low, high = np.asarray(self.low), np.asarray(self.high)
        return (np.asarray(values, dtype=np.float64) - low) / (high - low)

    def inverse(self, values: np.ndarray) -> np.ndarray:
        """``(N, M)`` normalised -> ``(N, M)`` raw units."""
        low, high = np.asarray(self.low), np.asarray(self.high)
        return np.asarray(values, dtype=np.float64) * (high - low) + low

    def to_dict(self) -> dict[str, list[Any]]:
        return {"metrics": list(self.metrics), "low": list(self.low), "high": list(self.high)}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> LabelScaler:
        try:
            metrics, low, high = data["metrics"], data["low"], data["high"]
        except (KeyError, TypeError) as err:
            raise DataError(f"a label scaler needs metrics, low and high, got {data!r}") from err
        if not len(metrics) == len(low) == len(high):
            raise DataError(f"label scaler fields differ in length: {data!r}")
        return cls(tuple(map(str, metrics)), tuple(map(float, low)), tuple(map(float, high)))


def select_labels(labels: pd.DataFrame, poi_ids: Sequence[str],
                  metrics: Sequence[str]) -> np.ndarray:
    """``(N, M)`` float64 labels of ``poi_ids`` in that order."""
    missing_cols = [m for m in metrics if m not in labels.columns]
    if missing_cols:
        raise DataError(f"labels lack the metric columns {missing_cols}")
    table = labels.set_index("poi_id")
    ids = pd.Index(list(poi_ids))
    absent = ids.difference(table.index)
    if len(absent):
        raise DataError(f"{len(absent)} POIs have no labels, e.g. {list(absent[:3])}")
    if len(ids) == 0:
        raise DataError("no POIs given")
    values = table.loc[ids, list(metrics)].to_numpy(np.float64)
    if not np.isfinite(values).all():
        raise DataError("labels of the selected POIs contain NaN or infinite values")
    return values


def select_views(index: pd.DataFrame, view: str,
                 max_distance_m: float | None = None) -> pd.DataFrame:
    """Rows of the patch index of one view, optionally within ``max_distance_m`` of the camera."""
    rows = index[index["view"] == view]
    if max_distance_m is not None:
        rows = rows[rows["distance_m"] <= max_distance_m]
    return rows


def paired_poi_ids(index: pd.DataFrame, max_distance_m: float | None = None) -> list[str]:
    """POIs with at least one UAV view and one UGV view (within ``max_distance_m``), sorted: the
    set on which the two views are compared pairwise."""
    ugv = set(select_views(index, "ugv", max_distance_m)["poi_id"])
    uav = set(select_views(index, "uav")["poi_id"])
    return sorted(ugv & uav)


def prepare_patch(patch: np.ndarray, size_px: int) -> torch.Tensor:
    """``(P, P, 3)`` uint8 -> ``(3, size_px, size_px)`` float32 in [0, 1].

    Resized with antialiasing, then min-max normalised over the whole patch (all channels
    together, so the colour balance survives); a flat patch becomes zeros.
    """
    # a copy: the store is a read-only memory map, which torch will not wrap
    image = torch.from_numpy(np.array(patch, copy=True)).permute(2, 0, 1).float()
    if image.shape[-1] != size_px or image.shape[-2] != size_px:
        image = F.interpolate(image[None], size=(size_px, size_px), mode="bilinear",
                              align_corners=False, antialias=True)[0]
    low, high = image.min(), image.max()
    if high > low:
        return (image - low) / (high - low)
    return torch.zeros_like(image)


class PatchDataset(torch.utils.data.Dataset):
    """One item per POI: ``(image (3, S, S) float32, target (M,) float32)``.

    ``index``: the patch index (docs/design.md); ``array``: that view's ``(N, P, P, 3)`` uint8 store
    (rows: the index's ``row``); ``labels``: ``data/labels.parquet``; ``scaler``: fitted on the
    training POIs, it fixes the metrics and their order. The view drawn for item ``i`` is
    ``Generator((rng_seed, epoch, i))``'s choice among the POI's views; :meth:`set_epoch` moves to
    the next draw (the training loop calls it each epoch; a validation set left at epoch 0 always
    shows the same views, so its loss is comparable across epochs).
    """

    def __init__(self, index: pd.DataFrame, array: np.ndarray, labels: pd.DataFrame,
                 poi_ids: Sequence[str], view: str, scaler: LabelScaler, size_px: int,
                 rng_seed: int, max_distance_m: float | None = None,
                 augment: bool = False) -> None:
        if isinstance(size_px, bool) or not isinstance(size_px, int) or size_px < 1:
            raise DataError(f"size_px must be a positive integer, got {size_px!r}")
        self.poi_ids = list(poi_ids)
        if len(set(self.poi_ids)) != len(self.poi_ids):
            raise DataError("poi_ids contains duplicates")
        rows = select_views(index, view, max_distance_m)
        by_poi = rows.groupby("poi_id")["row"].apply(lambda r: np.sort(r.to_numpy(np.int64)))
        no_view = [p for p in self.poi_ids if p not in by_poi.index]
        if no_view:
            limit = "" if max_distance_m is None else f" within {max_distance_m} m"
            raise DataError(f"{len(no_view)} POIs have no {view} view{limit}, e.g. {no_view[:3]}")
        self.view_rows = [by_poi[p] for p in self.poi_ids]
        if max(int(r.max()) for r in self.view_rows) >= len(array):
            raise DataError(f"the patch index points past the {view} array's {len(array)} rows")
        self.array = array
        self.targets = scaler.transform(
            select_labels(labels, self.poi_ids, scaler.metrics)).astype(np.float32)
        self.size_px = size_px
        self.rng_seed = int(rng_seed)
        self.augment = bool(augment)
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return len(self.poi_ids)

    def draw(self, item: int) -> tuple[int, bool, bool]:
        """The array row shown for ``item`` at the current epoch, and whether it is mirrored
        left-right and front-back (only with ``augment``)."""
        rows = self.view_rows[item]
        rng = np.random.default_rng((self.rng_seed, self.epoch, item))
        row = int(rows[rng.integers(len(rows))])
        if not self.augment:
            return row, False, False
        flip_lr, flip_fb = rng.integers(2, size=2).astype(bool)
        return row, bool(flip_lr), bool(flip_fb)

    def draw_row(self, item: int) -> int:
        return self.draw(item)[0]

    def __getitem__(self, item: int) -> tuple[torch.Tensor, torch.Tensor]:
        row, flip_lr, flip_fb = self.draw(item)
        image = prepare_patch(self.array[row], self.size_px)
        # the Warthog is left-right symmetric and its labels do not depend on the direction a
        # patch is crossed, so both mirror images are the same ground for the labels
        if flip_lr:
            image = image.flip(-1)
        if flip_fb:
            image = image.flip(-2)
        return image, torch.from_numpy(self.targets[item])
