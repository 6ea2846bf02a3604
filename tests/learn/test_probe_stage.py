"""The probe as the train stage runs it: per-POI statistics from the patch index, the ridge probes
on the networks' folds, and the probes over fold draws for each view."""

from __future__ import annotations

import itertools

import numpy as np
import pandas as pd
import pytest

from uavterrain.core.contracts import METRICS, VIEWS
from uavterrain.learn.probe import (
    FEATURES,
    STATISTICS_AND_TERRAIN,
    ProbeError,
    patch_statistics,
    poi_statistics,
    probe_fold_draws_by_view,
    probe_on_folds,
    probe_over_fold_draws,
    share_beating,
)

PROBES = ("statistics", "statistics + terrain", "terrain only")
Draws = list[list[list[str]]]


def index_and_arrays(rng: np.random.Generator) -> tuple[pd.DataFrame, dict[str, np.ndarray]]:
    """POI ``a``: five UAV views (stored out of ``row`` order), UGV views at 3 m and 8 m; POI
    ``b``: one view each, its UGV view at 8 m only."""
    index = pd.DataFrame([
        {"poi_id": "a", "view": "uav", "row": 4, "distance_m": np.nan},
        {"poi_id": "a", "view": "uav", "row": 0, "distance_m": np.nan},
        {"poi_id": "a", "view": "uav", "row": 3, "distance_m": np.nan},
        {"poi_id": "a", "view": "uav", "row": 1, "distance_m": np.nan},
        {"poi_id": "a", "view": "uav", "row": 2, "distance_m": np.nan},
        {"poi_id": "b", "view": "uav", "row": 5, "distance_m": np.nan},
        {"poi_id": "a", "view": "ugv", "row": 1, "distance_m": 8.0},
        {"poi_id": "a", "view": "ugv", "row": 0, "distance_m": 3.0},
        {"poi_id": "b", "view": "ugv", "row": 2, "distance_m": 8.0},
    ])
    arrays = {"uav": rng.integers(0, 256, (6, 8, 8, 3), dtype=np.uint8),
              "ugv": rng.integers(0, 256, (3, 8, 8, 3), dtype=np.uint8)}
    return index, arrays


def test_poi_statistics_averages_the_first_views_within_range() -> None:
    index, arrays = index_and_arrays(np.random.default_rng(0))
    stats = poi_statistics(index, arrays, ugv_max_distance_m=5.0)
    assert set(stats) == {"uav", "ugv"}
    assert list(stats["uav"].columns) == list(FEATURES)
    # the first three UAV views by row (0, 1, 2), not the first three stored (4, 0, 3)
    expected = patch_statistics(arrays["uav"][[0, 1, 2]]).mean(axis=0)
    np.testing.assert_allclose(stats["uav"].loc["a"].to_numpy(), expected, rtol=1e-12)
    np.testing.assert_allclose(stats["uav"].loc["b"].to_numpy(),
                               patch_statistics(arrays["uav"][[5]])[0], rtol=1e-12)
    # UGV: the 3 m view alone; b, seen from 8 m only, has no UGV statistics
    np.testing.assert_allclose(stats["ugv"].loc["a"].to_numpy(),
                               patch_statistics(arrays["ugv"][[0]])[0], rtol=1e-12)
    assert list(stats["ugv"].index) == ["a"]
    assert sorted(stats["uav"].index) == ["a", "b"]


def test_poi_statistics_follows_the_distance_limit() -> None:
    index, arrays = index_and_arrays(np.random.default_rng(1))
    stats = poi_statistics(index, arrays, ugv_max_distance_m=10.0, views_per_poi=2)
    expected = patch_statistics(arrays["ugv"][[0, 1]]).mean(axis=0)
    np.testing.assert_allclose(stats["ugv"].loc["a"].to_numpy(), expected, rtol=1e-12)
    np.testing.assert_allclose(stats["uav"].loc["a"].to_numpy(),
                               patch_statistics(arrays["uav"][[0, 1]]).mean(axis=0), rtol=1e-12)
    assert sorted(stats["ugv"].index) == ["a", "b"]


def linear_case(rng: np.random.Generator, n: int = 40,
                ) -> tuple[pd.DataFrame, dict[str, pd.DataFrame], pd.DataFrame]:
    """Labels exact linear functions of one UAV statistic each; the UGV table's statistics are
    unrelated to them; one terrain; a random split over all POIs and a spatial one over 30."""
    ids = [f"p{i:02d}" for i in range(n)]
    uav = pd.DataFrame(rng.uniform(0, 1, (n, len(FEATURES))), index=ids, columns=list(FEATURES))
    ugv = pd.DataFrame(rng.uniform(0, 1, (n, len(FEATURES))), index=ids, columns=list(FEATURES))
    labels = pd.DataFrame({"m_z": 2.0 * uav["r_mean"] + 1.0, "m_omega": -3.0 * uav["grad_mean"],
                           "m_p": 0.5 * uav["p50"] + 0.2}, index=pd.Index(ids, name="poi_id"))
    held_out = pd.concat([
        pd.DataFrame({"split": "random", "fold": np.arange(n) % 4, "poi_id": ids,
                      "terrain": "mossy"}),
        pd.DataFrame({"split": "spatial", "fold": np.arange(30) % 3, "poi_id": ids[5:35],
                      "terrain": "mossy"})], ignore_index=True)
    return held_out, {"uav": uav, "ugv": ugv}, labels


def test_probe_on_folds_finds_a_linear_label() -> None:
    held_out, stats, labels = linear_case(np.random.default_rng(2))
    table = probe_on_folds(held_out, stats, labels)
    keys = ["view", "split", "metric", "probe"]
    assert len(table) == len(VIEWS) * 2 * len(METRICS) * len(PROBES)
    assert not table.duplicated(keys).any()
    assert set(map(tuple, table[keys].to_numpy())) == set(
        itertools.product(VIEWS, ("random", "spatial"), METRICS, PROBES))
    ratio = table.set_index(keys)["ratio_to_constant"]
    for split, metric in itertools.product(("random", "spatial"), METRICS):
        assert ratio[("uav", split, metric, "statistics")] < 0.2
        assert ratio[("uav", split, metric, "statistics + terrain")] < 0.2
        # one terrain: its indicator is a constant column, the probe is the training mean
        assert ratio[("uav", split, metric, "terrain only")] == pytest.approx(1.0, abs=1e-9)
        # the UGV statistics say nothing of these labels: each view reads its own table
        assert ratio[("ugv", split, metric, "statistics")] > 0.5


def test_probe_on_folds_uses_the_split_s_own_pois() -> None:
    """The spatial split holds 30 of the 40 POIs: a label broken on the other ten changes the
    random split's scores and leaves the spatial split's alone."""
    held_out, stats, labels = linear_case(np.random.default_rng(3))
    before = probe_on_folds(held_out, stats, labels).set_index(
        ["view", "split", "metric", "probe"])["ratio_to_constant"]
    broken = labels.copy()
    outside = [p for p in labels.index if p not in set(held_out.loc[
        held_out["split"] == "spatial", "poi_id"])]
    broken.loc[outside, "m_z"] += 5.0
    after = probe_on_folds(held_out, stats, broken).set_index(
        ["view", "split", "metric", "probe"])["ratio_to_constant"]
    spatial = before.xs("spatial", level="split")
    pd.testing.assert_series_equal(spatial, after.xs("spatial", level="split"))
    assert after[("uav", "random", "m_z", "statistics")] > \
        before[("uav", "random", "m_z", "statistics")]


def draws_case(rng: np.random.Generator, n: int = 36,
               ) -> tuple[dict[str, pd.DataFrame], pd.DataFrame, pd.DataFrame, Draws]:
    """Two terrains; every UAV statistic separates them, no UGV statistic does."""
    ids = [f"p{i:02d}" for i in range(n)]
    terrain = np.where(np.arange(n) % 2 == 0, "gravel", "mossy")
    uav = pd.DataFrame(rng.normal(0, 1, (n, len(FEATURES))), index=ids, columns=list(FEATURES))
    uav = uav.add(np.where(terrain == "gravel", -3.0, 3.0), axis=0)
    ugv = pd.DataFrame(rng.normal(0, 1, (n, len(FEATURES))), index=ids, columns=list(FEATURES))
    labels = pd.DataFrame(rng.uniform(0, 1, (n, len(METRICS))), columns=list(METRICS),
                          index=pd.Index(ids, name="poi_id"))
    pois = pd.DataFrame({"poi_id": ids, "terrain": terrain})
    draws = [[ids[k::3] for k in range(3)], [ids[k:30:3] for k in range(3)]]
    return {"ugv": ugv, "uav": uav}, pois, labels, draws


def test_probe_fold_draws_by_view_rows_and_recognition() -> None:
    stats, pois, labels, draws = draws_case(np.random.default_rng(4))
    table = probe_fold_draws_by_view(stats, pois, labels, draws)
    inputs = {"statistics", "terrain (true)", "statistics -> terrain", STATISTICS_AND_TERRAIN}
    assert set(table["view"]) == set(VIEWS)
    assert set(table["input"]) == inputs
    assert len(table) == len(VIEWS) * len(draws) * len(inputs) * len(METRICS)
    assert not table.duplicated(["view", "draw", "input", "metric"]).any()
    accuracy = table.dropna(subset=["accuracy"]).groupby("view")["accuracy"].min()
    assert set(table.dropna(subset=["accuracy"])["input"]) == {"statistics -> terrain"}
    assert accuracy["uav"] == 1.0      # the statistics tell the terrains apart
    assert accuracy["ugv"] < 0.9       # noise does not


def test_probe_fold_draws_by_view_aligns_statistics_to_the_pois() -> None:
    """Statistics stored in another POI order give the same rows as a direct call per view."""
    stats, pois, labels, draws = draws_case(np.random.default_rng(5))
    shuffled = {v: t.sample(frac=1.0, random_state=0) for v, t in stats.items()}
    table = probe_fold_draws_by_view(shuffled, pois, labels.sample(frac=1.0, random_state=1),
                                     draws)
    for view in VIEWS:
        features = stats[view].to_numpy()
        terrain = pd.get_dummies(pois["terrain"]).to_numpy(np.float64)
        direct = probe_over_fold_draws(
            {"statistics": features, "terrain (true)": terrain,
             STATISTICS_AND_TERRAIN: np.column_stack([features, terrain])},
            labels, draws, recognise={"statistics": features},
            terrains=pois["terrain"].to_numpy())
        got = table[table["view"] == view].drop(columns="view").reset_index(drop=True)
        pd.testing.assert_frame_equal(got, direct, check_exact=False, rtol=1e-9)


def test_statistics_beside_the_terrain_beat_it_only_when_they_carry_the_label() -> None:
    """Labels = terrain offset + 0.5 x one UGV statistic + noise: beside the true terrain, the
    UGV statistics beat the terrain alone in every draw; the UAV ones (terrain + noise only)
    carry nothing beyond the terrain, and a ridge on 12 noise columns loses to it in most draws
    (120 POIs, 4 folds, 20 draws)."""
    rng = np.random.default_rng(8)
    n = 120
    ids = [f"p{i:03d}" for i in range(n)]
    terrain = np.where(np.arange(n) % 2 == 0, "gravel", "mossy")
    stats = {view: pd.DataFrame(rng.normal(0, 1, (n, len(FEATURES))), index=ids,
                                columns=list(FEATURES)) for view in VIEWS}
    offset = np.where(terrain == "gravel", 0.3, 0.7)
    labels = pd.DataFrame({m: offset + 0.5 * stats["ugv"]["grad_mean"].to_numpy()
                           + 0.1 * rng.normal(0, 1, n) for m in METRICS},
                          index=pd.Index(ids, name="poi_id"))
    pois = pd.DataFrame({"poi_id": ids, "terrain": terrain})
    draws = [[list(rng.permutation(ids)[k::4]) for k in range(4)] for _ in range(20)]
    table = probe_fold_draws_by_view(stats, pois, labels, draws)
    share = share_beating(table, STATISTICS_AND_TERRAIN, "terrain (true)")
    assert (share.xs("ugv", level="view") == 1.0).all()
    # noise columns win a draw now and then (30-40 % here), far from the 18-of-20 criterion
    assert (share.xs("uav", level="view") <= 0.5).all()
    with pytest.raises(ProbeError, match="no probe rows"):
        share_beating(table, "pixels", "terrain (true)")
