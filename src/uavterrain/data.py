"""What the predictor learns from: label normalisation, the patch dataset and the folds
(paper Sec. III-D, IV-A).

- :class:`LabelScaler`: min-max per metric, fitted on the training POIs of one fold only, so the
  held-out labels never shape the targets; saved with each model (:meth:`LabelScaler.to_dict`).
- :class:`PatchDataset`: one item per POI; each time a POI is drawn, one of its views is chosen at
  random (the paper's viewpoint invariance). The draw depends only on ``(rng_seed, epoch, item)``,
  so it is reproducible and does not depend on DataLoader workers.
- :func:`random_folds` (the paper's split, over POIs), :func:`spatial_folds` (blocks of ground,
  with POIs at block borders dropped so that no two folds share overlapping patches) and
  :func:`validation_split` (a share of one fold's training POIs held back for checkpoint selection).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
import torch
import torch.nn.functional as F
from scipy.spatial import cKDTree

METRICS = ("m_z", "m_omega", "m_p")
#: side of a patch on the ground (patches.patch.size_m); the default overlap distance uses it
PATCH_SIZE_M = 1.5


class DataError(ValueError):
    """Training data cannot be assembled: bad arguments, missing labels or views."""


@dataclass(frozen=True)
class LabelScaler:
    """Min-max normalisation per metric: ``(y - low) / (high - low)``."""

    metrics: tuple[str, ...]
    low: tuple[float, ...]
    high: tuple[float, ...]

    @classmethod
    def fit(cls, labels: pd.DataFrame, poi_ids: Sequence[str],
            metrics: Sequence[str] = METRICS) -> LabelScaler:
        """Fit on the labels of ``poi_ids`` only (the training POIs of one fold)."""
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

    ``index``: the patch index (DESIGN.md); ``array``: that view's ``(N, P, P, 3)`` uint8 store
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


def _check_k(k: int, n: int) -> None:
    if isinstance(k, bool) or not isinstance(k, int) or k < 2:
        raise DataError(f"k must be an integer ≥ 2, got {k!r}")
    if n < k:
        raise DataError(f"cannot split {n} POIs into {k} folds")


def random_folds(poi_ids: Sequence[str], k: int, rng: np.random.Generator) -> list[list[str]]:
    """The paper's split: POIs shuffled and dealt into ``k`` held-out folds of near-equal size."""
    ids = list(poi_ids)
    _check_k(k, len(ids))
    order = rng.permutation(len(ids))
    return [sorted(ids[i] for i in part) for part in np.array_split(order, k)]


def overlap_distance_m(size_m: float = PATCH_SIZE_M) -> float:
    """Two squares of side ``size_m`` can intersect only if their centres are closer than their
    circumradii summed, ``size_m·√2``, whatever their headings: beyond it they cannot share
    ground."""
    return size_m * math.sqrt(2.0)


def block_cells(pois: pd.DataFrame, block_m: float, group_column: str | None,
                sort: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray, pd.MultiIndex]:
    """The ``block_m`` square cell of each POI, per ``group_column`` value (one plane when
    ``None``): ``xy (N, 2)`` m, ``group (N,)``, ``codes (N,)`` into the distinct cells
    ``uniques`` (group, column, row), in order of appearance or sorted."""
    xy = pois[["x", "y"]].to_numpy(np.float64)
    cell = np.floor(xy / block_m).astype(np.int64)
    group = (pois[group_column].astype(str).to_numpy() if group_column
             else np.zeros(len(pois), dtype=str))
    codes, uniques = pd.factorize(pd.MultiIndex.from_arrays([group, cell[:, 0], cell[:, 1]]),
                                  sort=sort)
    return xy, group, codes, uniques


def spatial_folds(pois: pd.DataFrame, k: int, block_m: float, rng: np.random.Generator,
                  size_m: float = PATCH_SIZE_M,
                  group_column: str | None = None) -> list[list[str]]:
    """Held-out folds made of whole blocks of ground, with no overlapping patches across folds.

    Rule: the plane is cut into square cells of ``block_m`` (per ``group_column`` value when given,
    e.g. a site: places that are physically apart; ``None`` treats all POIs as one plane, which is
    never leaky but drops more). Cells are shuffled by ``rng`` and each goes to the fold holding
    the fewest POIs of its group so far (ties: the fewest overall), so every group — a site, a
    terrain — is spread over the folds and a fold restricted to one terrain is rarely empty.
    Then every pair of POIs in different folds whose centres are within
    :func:`overlap_distance_m` (``size_m``·√2) is resolved by dropping the POI whose cell came
    later in the shuffle (a random order of cells, so the losses spread over all folds instead of
    piling onto one); dropped POIs are in no fold (neither trained nor scored). Every such pair
    loses a member, so no patch of one fold overlaps a patch of another.
    """
    for column in ("poi_id", "x", "y") + ((group_column,) if group_column else ()):
        if column not in pois.columns:
            raise DataError(f"pois lack the column {column!r}")
    if not block_m > overlap_distance_m(size_m):
        raise DataError(f"block_m must exceed the overlap distance {overlap_distance_m(size_m):.2f} m"
                        f", got {block_m!r}")
    _check_k(k, len(pois))
    ids = pois["poi_id"].to_numpy()
    xy, group, codes, uniques = block_cells(pois, block_m, group_column, sort=True)
    counts = np.bincount(codes, minlength=len(uniques))
    group_of_cell = pd.factorize(uniques.get_level_values(0))[0]
    fold_of_cell = np.empty(len(uniques), dtype=np.int64)
    rank_of_cell = np.empty(len(uniques), dtype=np.int64)
    sizes = np.zeros(k, dtype=np.int64)
    group_sizes = np.zeros((group_of_cell.max() + 1, k), dtype=np.int64)
    for rank, c in enumerate(rng.permutation(len(uniques))):
        g = group_of_cell[c]
        f = int(np.lexsort((sizes, group_sizes[g]))[0])
        fold_of_cell[c], rank_of_cell[c] = f, rank
        sizes[f] += counts[c]
        group_sizes[g, f] += counts[c]
    fold, rank = fold_of_cell[codes], rank_of_cell[codes]
    keep = np.ones(len(pois), dtype=bool)
    for gname in np.unique(group):
        members = np.flatnonzero(group == gname)
        pairs = cKDTree(xy[members]).query_pairs(overlap_distance_m(size_m), output_type="ndarray")
        a, b = members[pairs[:, 0]], members[pairs[:, 1]]
        cross = fold[a] != fold[b]
        keep[np.where(rank[a] > rank[b], a, b)[cross]] = False
    folds = [sorted(ids[(fold == f) & keep].tolist()) for f in range(k)]
    empty = [f for f, part in enumerate(folds) if not part]
    if empty:
        raise DataError(f"spatial folds {empty} are empty: too few blocks of {block_m} m for k={k}")
    return folds


def training_ids(folds: Sequence[Sequence[str]], held_out: int) -> list[str]:
    """All POIs of the folds other than ``held_out``, sorted."""
    return sorted(p for f, part in enumerate(folds) if f != held_out for p in part)


def validation_split(train_ids: Sequence[str], fraction: float = 0.1,
                     rng: np.random.Generator | None = None) -> tuple[list[str], list[str]]:
    """``(train, validation)``: a random ``fraction`` of a fold's training POIs held back for
    checkpoint selection (the paper's 90 % / 10 %, applied inside each fold)."""
    if rng is None:
        raise DataError("validation_split needs an explicit rng")
    if not 0.0 < fraction < 1.0:
        raise DataError(f"fraction must lie in (0, 1), got {fraction!r}")
    ids = sorted(train_ids)
    n_val = round(fraction * len(ids))
    if n_val < 1 or n_val >= len(ids):
        raise DataError(f"a {fraction} validation share of {len(ids)} POIs is empty or everything")
    order = rng.permutation(len(ids))
    val = sorted(ids[i] for i in order[:n_val])
    train = sorted(ids[i] for i in order[n_val:])
    return train, val


def spatial_validation_split(pois: pd.DataFrame, train_ids: Sequence[str], fraction: float,
                             block_m: float, rng: np.random.Generator,
                             size_m: float = PATCH_SIZE_M,
                             group_column: str | None = None) -> tuple[list[str], list[str]]:
    """``(train, validation)`` for the spatial split mode: the validation share is made of whole
    blocks too, so the checkpoint is chosen on ground the model has not seen, as it will be
    scored.

    The ``block_m`` cells of the training POIs (per ``group_column`` value) are drawn in random
    order until they hold ``fraction`` of the POIs (at least one cell, never all); training POIs
    whose patches could overlap a validation patch (centres closer than
    :func:`overlap_distance_m`) are dropped from the training part.
    """
    if not 0.0 < fraction < 1.0:
        raise DataError(f"fraction must lie in (0, 1), got {fraction!r}")
    wanted = set(train_ids)
    subset = pois[pois["poi_id"].isin(wanted)]
    if len(subset) != len(wanted):
        raise DataError("some training POIs are missing from the POI table")
    xy, group, codes, uniques = block_cells(subset, block_m, group_column)
    if len(uniques) < 2:
        raise DataError(f"the {len(subset)} training POIs lie in one {block_m} m block: no "
                        "spatial validation share is possible")
    counts = np.bincount(codes, minlength=len(uniques))
    chosen: list[int] = []
    for c in rng.permutation(len(uniques))[:-1]:  # never every block
        if counts[chosen].sum() >= fraction * len(subset):
            break
        chosen.append(int(c))
    is_val = np.isin(codes, chosen)
    keep = ~is_val
    for gname in np.unique(group[is_val]):
        members = group == gname
        tree = cKDTree(xy[members & is_val])
        distance, _ = tree.query(xy[members], distance_upper_bound=overlap_distance_m(size_m))
        near = np.isfinite(distance)
        keep[np.flatnonzero(members)[near]] = False
    ids = subset["poi_id"].to_numpy()
    train = sorted(ids[keep].tolist())
    if not train:
        raise DataError("the spatial validation share leaves no training POI")
    return train, sorted(ids[is_val].tolist())
