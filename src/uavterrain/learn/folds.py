"""Held-out folds (paper Sec. IV-A): :func:`random_folds` (the paper's split, over POIs),
:func:`spatial_folds` (blocks of ground, with POIs at block borders dropped so that no two folds
share overlapping patches) and :func:`validation_split` (a share of one fold's training POIs
held back for checkpoint selection).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pandas as pd
from scipy.spatial import cKDTree

from uavterrain.learn.dataset import DataError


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


def overlap_distance_m(size_m: float) -> float:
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
                  size_m: float,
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
        raise DataError(f"block_m must exceed the overlap distance "
                        f"{overlap_distance_m(size_m):.2f} m, got {block_m!r}")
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
                             size_m: float,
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
