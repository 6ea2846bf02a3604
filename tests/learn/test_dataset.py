"""Label normalisation, the view sampler and the folds (no overlapping patches across folds)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
import torch

from uavterrain.learn import (
    DataError,
    LabelScaler,
    PatchDataset,
    overlap_distance_m,
    paired_poi_ids,
    prepare_patch,
    random_folds,
    spatial_folds,
    spatial_validation_split,
    training_ids,
    validation_split,
)

torch.set_num_threads(2)


def make_store(n_pois: int = 6, views_per_poi: int = 5, px: int = 16,
               seed: int = 0) -> tuple[pd.DataFrame, np.ndarray, pd.DataFrame]:
    """A tiny index + UGV array + labels: POI ``i``'s views lie 1, 3, 5, 7, 9 m from the camera."""
    rng = np.random.default_rng(seed)
    rows, row = [], 0
    for i in range(n_pois):
        for v in range(views_per_poi):
            rows.append({"view_id": f"ugv-{row}", "poi_id": f"p{i:02d}", "view": "ugv",
                         "distance_m": 1.0 + 2.0 * v, "row": row})
            row += 1
    index = pd.DataFrame(rows)
    array = rng.integers(0, 256, size=(row, px, px, 3), dtype=np.uint8)
    labels = pd.DataFrame({"poi_id": [f"p{i:02d}" for i in range(n_pois)],
                           "m_z": np.linspace(1.0, 2.0, n_pois),
                           "m_omega": np.linspace(0.1, 0.3, n_pois),
                           "m_p": np.linspace(200.0, 210.0, n_pois)})
    return index, array, labels


def test_scaler_uses_training_fold_statistics_only() -> None:
    labels = pd.DataFrame({"poi_id": ["a", "b", "c", "d"], "m_z": [1.0, 3.0, 2.0, 1e6],
                           "m_omega": [0.1, 0.2, 0.3, -1e6], "m_p": [5.0, 6.0, 7.0, 1e6]})
    train, held_out = ["a", "b", "c"], ["d"]  # the extreme labels are held out
    scaler = LabelScaler.fit(labels, train)
    assert scaler.high == (3.0, 0.3, 7.0)
    assert scaler.low == (1.0, 0.1, 5.0)
    # a leaky fit (over all POIs) would be caught by the assertions above
    assert LabelScaler.fit(labels, train + held_out).high[0] == 1e6
    values = labels.set_index("poi_id").loc[train, list(scaler.metrics)].to_numpy()
    scaled = scaler.transform(values)
    assert scaled.min() == 0.0 and scaled.max() == 1.0
    np.testing.assert_allclose(scaler.inverse(scaled), values)
    assert LabelScaler.from_dict(scaler.to_dict()) == scaler


def test_dataset_targets_use_the_given_training_scaler() -> None:
    index, array, labels = make_store()
    labels.loc[labels.poi_id == "p05", "m_z"] = 1e6  # p05 is held out
    train = ["p00", "p01", "p02", "p03", "p04"]
    scaler = LabelScaler.fit(labels, train)
    test_ds = PatchDataset(index, array, labels, ["p05"], "ugv", scaler, 8, rng_seed=0)
    train_ds = PatchDataset(index, array, labels, train, "ugv", scaler, 8, rng_seed=0)
    assert train_ds.targets.min() == 0.0 and train_ds.targets.max() == 1.0
    assert test_ds.targets[0, 0] > 1.0  # held-out values stay outside [0, 1], untouched


def test_constant_labels_refused() -> None:
    labels = pd.DataFrame({"poi_id": ["a", "b"], "m_z": [1.0, 1.0]})
    with pytest.raises(DataError, match="constant"):
        LabelScaler.fit(labels, ["a", "b"], metrics=("m_z",))


def test_view_sampler_draws_different_views_within_distance() -> None:
    index, array, labels = make_store()
    scaler = LabelScaler.fit(labels, labels.poi_id)
    ds = PatchDataset(index, array, labels, ["p00", "p03"], "ugv", scaler, 32, rng_seed=7,
                      max_distance_m=5.0)
    allowed = {0: {0, 1, 2}, 1: {15, 16, 17}}  # rows at 1, 3 and 5 m of p00 and p03
    seen: dict[int, set[int]] = {0: set(), 1: set()}
    for epoch in range(40):
        ds.set_epoch(epoch)
        for item in (0, 1):
            seen[item].add(ds.draw_row(item))
    assert seen == allowed  # every near view drawn, no far one
    ds.set_epoch(3)
    first = [ds.draw_row(i) for i in (0, 1)]
    again = PatchDataset(index, array, labels, ["p00", "p03"], "ugv", scaler, 32, rng_seed=7,
                         max_distance_m=5.0)
    again.set_epoch(3)
    assert [again.draw_row(i) for i in (0, 1)] == first  # reproducible from the seed
    image, target = ds[0]
    assert image.shape == (3, 32, 32) and image.dtype == torch.float32
    assert float(image.min()) == 0.0 and float(image.max()) == 1.0
    assert target.shape == (3,)


def test_augmentation_mirrors_the_drawn_view_and_nothing_else() -> None:
    index, array, labels = make_store()
    scaler = LabelScaler.fit(labels, labels.poi_id)
    plain = PatchDataset(index, array, labels, ["p02"], "ugv", scaler, 16, rng_seed=3)
    mirrored = PatchDataset(index, array, labels, ["p02"], "ugv", scaler, 16, rng_seed=3,
                            augment=True)
    kinds = set()
    for epoch in range(24):
        plain.set_epoch(epoch)
        mirrored.set_epoch(epoch)
        row, flip_lr, flip_fb = mirrored.draw(0)
        assert row == plain.draw_row(0)  # the same view is drawn with or without mirroring
        image, target = mirrored[0]
        expected = prepare_patch(array[row], 16)
        if flip_lr:
            expected = expected.flip(-1)  # columns: the patch's left-right axis
        if flip_fb:
            expected = expected.flip(-2)  # rows: the travel direction
        assert torch.equal(image, expected)
        assert torch.equal(target, plain[0][1])
        kinds.add((flip_lr, flip_fb))
    assert kinds == {(False, False), (True, False), (False, True), (True, True)}
    assert plain.draw(0)[1:] == (False, False)


def test_poi_without_near_view_refused() -> None:
    index, array, labels = make_store()
    scaler = LabelScaler.fit(labels, labels.poi_id)
    with pytest.raises(DataError, match="no ugv view within 0.5"):
        PatchDataset(index, array, labels, ["p00"], "ugv", scaler, 8, 0, max_distance_m=0.5)


def test_prepare_patch_flat_patch_is_zero() -> None:
    out = prepare_patch(np.full((16, 16, 3), 7, np.uint8), 8)
    assert out.shape == (3, 8, 8) and not out.any()


def test_paired_poi_ids() -> None:
    index = pd.DataFrame({"poi_id": ["a", "a", "b", "c"], "view": ["ugv", "uav", "ugv", "uav"],
                          "distance_m": [4.0, 30.0, 8.0, 30.0], "row": [0, 0, 1, 1]})
    assert paired_poi_ids(index) == ["a"]
    assert paired_poi_ids(index, max_distance_m=3.0) == []


def test_random_folds_partition_all_pois() -> None:
    ids = [f"p{i:02d}" for i in range(23)]
    folds = random_folds(ids, 5, np.random.default_rng(0))
    assert sorted(p for f in folds for p in f) == ids
    assert {len(f) for f in folds} <= {4, 5}
    assert folds == random_folds(ids, 5, np.random.default_rng(0))
    assert training_ids(folds, 0) == sorted(set(ids) - set(folds[0]))


def test_validation_split_is_a_disjoint_tenth() -> None:
    ids = [f"p{i:02d}" for i in range(50)]
    train, val = validation_split(ids, 0.1, rng=np.random.default_rng(1))
    assert len(val) == 5 and not set(train) & set(val) and sorted(train + val) == ids


def criss_cross_pois(spacing_m: float = 0.30) -> pd.DataFrame:
    """A lawnmower path over 20 m × 20 m plus two diagonals across it: POIs every 0.30 m, paths
    crossing each other at many angles (headings follow the path)."""
    legs = [((0.0, y), (20.0, y)) if k % 2 == 0 else ((20.0, y), (0.0, y))
            for k, y in enumerate(np.arange(0.0, 20.1, 2.5))]
    legs += [((0.0, 0.0), (20.0, 20.0)), ((20.0, 0.0), (0.0, 20.0)), ((3.0, 0.0), (3.7, 20.0))]
    rows = []
    for a, b in legs:
        a, b = np.asarray(a), np.asarray(b)
        length = float(np.linalg.norm(b - a))
        heading = math.atan2(*(b - a)[::-1])
        for s in np.arange(0.0, length, spacing_m):
            x, y = a + (b - a) * s / length
            rows.append({"x": x, "y": y, "heading": heading})
    pois = pd.DataFrame(rows)
    pois.insert(0, "poi_id", [f"q{i:05d}" for i in range(len(pois))])
    return pois


def square_corners(x: float, y: float, heading: float, side: float) -> np.ndarray:
    """(4, 2) corners of a heading-aligned square patch."""
    c, s = math.cos(heading), math.sin(heading)
    fwd, left = np.array([c, s]), np.array([-s, c])
    h = side / 2
    return np.array([[x, y] + h * (i * fwd + j * left) for i, j in ((1, 1), (1, -1), (-1, -1),
                                                                     (-1, 1))])


def squares_intersect(p: np.ndarray, q: np.ndarray) -> bool:
    """Separating-axis test for two convex quadrilaterals (positive-area overlap)."""
    for poly in (p, q):
        for k in range(4):
            edge = poly[(k + 1) % 4] - poly[k]
            axis = np.array([-edge[1], edge[0]])
            pa, qa = p @ axis, q @ axis
            if pa.max() <= qa.min() + 1e-9 or qa.max() <= pa.min() + 1e-9:
                return False
    return True


def test_spatial_folds_share_no_overlapping_patch() -> None:
    pois = criss_cross_pois()
    folds = spatial_folds(pois, 5, block_m=5.0, rng=np.random.default_rng(3), size_m=1.5)
    fold_of = {p: f for f, part in enumerate(folds) for p in part}
    assert len(fold_of) == sum(len(f) for f in folds)  # disjoint
    assert len(fold_of) > 0.5 * len(pois)  # dense crossings, small blocks: still most kept
    assert all(len(f) > 0.1 * len(fold_of) for f in folds)
    kept = pois[pois.poi_id.isin(list(fold_of))].reset_index(drop=True)
    squares = [square_corners(r.x, r.y, r.heading, 1.5) for r in kept.itertuples()]
    xy = kept[["x", "y"]].to_numpy()
    folds_arr = kept.poi_id.map(fold_of).to_numpy()
    cross_pairs = 0
    for i in range(len(kept)):
        near = np.flatnonzero(np.hypot(*(xy - xy[i]).T) < 3.0)
        for j in near[near > i]:
            if folds_arr[i] != folds_arr[j]:
                cross_pairs += 1
                assert not squares_intersect(squares[i], squares[j]), (kept.poi_id[i],
                                                                       kept.poi_id[j])
                assert math.dist(xy[i], xy[j]) > overlap_distance_m(1.5)
    assert cross_pairs > 0  # the test looked at neighbours across folds, not only far pairs
    # the check is sensitive: the paper's random split puts overlapping neighbours in two folds
    rfold = {p: f for f, part in
             enumerate(random_folds(list(pois.poi_id), 5, np.random.default_rng(3))) for p in part}
    leaks = [i for i in range(30) if rfold[pois.poi_id[i]] != rfold[pois.poi_id[i + 1]]
             and squares_intersect(square_corners(*pois.loc[i, ["x", "y", "heading"]], 1.5),
                                   square_corners(*pois.loc[i + 1, ["x", "y", "heading"]], 1.5))]
    assert leaks


def test_spatial_folds_by_group_keep_distinct_sites_apart() -> None:
    one = criss_cross_pois(0.6)
    two = one.assign(poi_id=one.poi_id + "b")
    pois = pd.concat([one.assign(site="s1"), two.assign(site="s2")], ignore_index=True)
    plane = spatial_folds(pois, 5, 5.0, np.random.default_rng(0), 1.5)
    by_site = spatial_folds(pois, 5, 5.0, np.random.default_rng(0), 1.5, group_column="site")
    # same coordinates on two sites: one plane must drop coincident POIs, sites need not
    assert sum(map(len, by_site)) > sum(map(len, plane))


def test_spatial_folds_reject_tiny_blocks() -> None:
    with pytest.raises(DataError, match="block_m"):
        spatial_folds(criss_cross_pois(), 5, block_m=1.0, rng=np.random.default_rng(0),
                      size_m=1.5)


def test_spatial_validation_share_is_whole_blocks_away_from_training() -> None:
    rng = np.random.default_rng(11)
    # two sites with the same local coordinates: POIs every 0.3 m on parallel lines
    pois = pd.DataFrame([{"poi_id": f"{site}-{line}-{i:03d}", "session": site,
                          "x": 0.3 * i, "y": 3.0 * line}
                         for site in ("a", "b") for line in range(6) for i in range(100)])
    train_ids = pois["poi_id"].tolist()[::2] + pois["poi_id"].tolist()[1::2]
    train, val = spatial_validation_split(pois, train_ids, 0.1, 6.0, rng, 1.5,
                                          group_column="session")
    assert set(train).isdisjoint(val) and set(train) | set(val) <= set(train_ids)
    assert 0.1 <= len(val) / len(pois) < 0.2  # whole 6 m blocks: at least the share, not much more
    xy = pois.set_index("poi_id")[["x", "y"]]
    site = pois.set_index("poi_id")["session"]
    for s in ("a", "b"):
        v = xy.loc[[p for p in val if site[p] == s]].to_numpy()
        t = xy.loc[[p for p in train if site[p] == s]].to_numpy()
        if len(v) and len(t):
            assert np.linalg.norm(v[:, None] - t[None], axis=-1).min() >= overlap_distance_m(1.5)
    again = spatial_validation_split(pois, train_ids, 0.1, 6.0, np.random.default_rng(11), 1.5,
                                     group_column="session")
    assert again == (train, val)
    with pytest.raises(DataError, match="one 100.0 m block"):
        spatial_validation_split(pois, train_ids[:10], 0.1, 100.0, rng, 1.5,
                                 group_column="session")
