"""The Whole row's bootstrap tables and error decomposition: a case whose improvement is known
exactly, an independent recomputation of the draw order, and the fold means by hand."""

from __future__ import annotations

import itertools

import numpy as np
import pandas as pd
import pytest

from uavterrain.core.contracts import METRICS, VIEWS
from uavterrain.learn.crossval import PREDICTION_COLUMNS
from uavterrain.learn.scoring import (
    block_bootstrap_improvement,
    bootstrap_terrain_rows,
    bootstrap_whole_row,
    constant_errors,
    paired_errors,
    whole_row_decomposition,
)

SPLITS = ("random", "spatial")
N_POIS = 36
SEED = 11


def poi_ids(n: int = N_POIS) -> list[str]:
    return [f"p{i:02d}" for i in range(n)]


def halved_predictions(rng: np.random.Generator) -> pd.DataFrame:
    """Whole-row predictions in which UAV's error is exactly half of UGV's on every POI, plus a
    terrain row whose UAV is worse (it must not enter the Whole tables).

    Labels are multiples of 1/16 and errors multiples of 1/64, so every difference, square and
    sum is exact in float64 and the halving survives rounding."""
    frames = []
    for split, metric in itertools.product(SPLITS, METRICS):
        ids = poi_ids() if split == "random" else poi_ids()[:30]  # spatial drops border POIs
        n = len(ids)
        label = rng.integers(0, 17, n) / 16.0
        error = rng.integers(1, 9, n) * rng.choice([-1.0, 1.0], n) / 64.0
        constant = rng.integers(4, 12, 3)[np.arange(n) % 3] / 16.0  # one per fold
        for experiment, view in itertools.product(("whole", "mossy"), VIEWS):
            scale = {"ugv": 1.0, "uav": 0.5}[view] if experiment == "whole" else \
                {"ugv": 0.5, "uav": 1.0}[view]
            frames.append(pd.DataFrame({
                "experiment": experiment, "split": split, "fold": np.arange(n) % 3,
                "view": view, "metric": metric, "poi_id": ids, "terrain": "mossy",
                "label": label, "prediction": label + scale * error, "constant": constant,
                "terrain_mean": 0.5}))
    return pd.concat(frames, ignore_index=True)[list(PREDICTION_COLUMNS)]


def blocks_of(ids: list[str], count: int = 6) -> pd.Series:
    return pd.Series([f"s/{i % count}/0" for i in range(len(ids))], index=ids, name="block")


def test_halved_errors_give_exactly_half() -> None:
    predictions = halved_predictions(np.random.default_rng(0))
    improvement, skill = bootstrap_whole_row(predictions, blocks_of(poi_ids()), SPLITS, 200,
                                             np.random.default_rng(SEED))
    assert list(zip(improvement["split"], improvement["metric"])) == \
        list(itertools.product(SPLITS, METRICS))
    assert (improvement["improvement"] == 0.5).all()
    # every resample holds the same halving: the interval collapses onto the estimate
    assert (improvement["ci_low"] == 0.5).all() and (improvement["ci_high"] == 0.5).all()
    assert (improvement["share_not_better"] == 0.0).all()
    assert (improvement["rmse_uav"] == improvement["rmse_ugv"] / 2).all()
    assert improvement.set_index("split")["pois"].to_dict() == {"random": N_POIS,
                                                                "spatial": 30}
    assert list(zip(skill["split"], skill["view"], skill["metric"])) == \
        list(itertools.product(SPLITS, VIEWS, METRICS))
    assert "skill" in skill.columns and "improvement" not in skill.columns


def test_equals_an_independent_recomputation_in_draw_order() -> None:
    predictions = halved_predictions(np.random.default_rng(1))
    blocks = blocks_of(poi_ids())
    improvement, skill = bootstrap_whole_row(predictions, blocks, SPLITS, 300,
                                             np.random.default_rng(SEED), level=0.9)
    rng = np.random.default_rng(SEED)
    expected_improvement = pd.DataFrame([
        {"split": s, "metric": m, **block_bootstrap_improvement(
            paired_errors(predictions, "whole", s, m), blocks, 300, rng, 0.9)}
        for s in SPLITS for m in METRICS])
    expected_skill = pd.DataFrame([
        {"split": s, "view": v, "metric": m, **block_bootstrap_improvement(
            constant_errors(predictions, "whole", s, m, v), blocks, 300, rng, 0.9,
            columns=("constant", "network"))}
        for s in SPLITS for v in VIEWS for m in METRICS]).rename(
        columns={"improvement": "skill"})
    pd.testing.assert_frame_equal(improvement, expected_improvement, check_exact=True)
    pd.testing.assert_frame_equal(skill, expected_skill, check_exact=True)
    # the skill intervals depend on the draws before them: not degenerate, so the order matters
    assert (skill["ci_high"] > skill["ci_low"]).any()


def test_skill_differs_when_the_rng_starts_elsewhere() -> None:
    """A check that the recomputation above could fail: another seed moves the skill intervals."""
    predictions = halved_predictions(np.random.default_rng(1))
    blocks = blocks_of(poi_ids())
    _, a = bootstrap_whole_row(predictions, blocks, SPLITS, 300, np.random.default_rng(SEED))
    _, b = bootstrap_whole_row(predictions, blocks, SPLITS, 300, np.random.default_rng(SEED + 1))
    assert not np.array_equal(a["ci_low"].to_numpy(), b["ci_low"].to_numpy())
    np.testing.assert_array_equal(a["skill"].to_numpy(), b["skill"].to_numpy())


def hand_predictions() -> pd.DataFrame:
    """Whole row, one split, one metric, two folds of four POIs; both views; a terrain row."""
    label = np.array([0.1, 0.4, 0.6, 0.9, 0.2, 0.3, 0.7, 0.8])
    fold = np.array([0, 0, 0, 0, 1, 1, 1, 1])
    constant = np.where(fold == 0, 0.45, 0.55)
    terrain = np.array(["a", "b", "a", "b", "a", "b", "a", "b"])
    terrain_mean = np.where(terrain == "a", 0.35, 0.65)
    network = {"ugv": np.array([0.3, 0.3, 0.5, 0.7, 0.4, 0.4, 0.5, 0.6]),
               "uav": np.array([0.2, 0.5, 0.5, 0.8, 0.1, 0.4, 0.6, 0.9])}
    frames = [pd.DataFrame({
        "experiment": experiment, "split": "spatial", "fold": fold, "view": view,
        "metric": "m_z", "poi_id": [f"p{i}" for i in range(8)], "terrain": terrain,
        "label": label, "prediction": network[view] + (0.3 if experiment == "a" else 0.0),
        "constant": constant, "terrain_mean": terrain_mean})
        for experiment in ("whole", "a") for view in VIEWS]
    return pd.concat(frames, ignore_index=True)[list(PREDICTION_COLUMNS)]


def fold_means(label: np.ndarray, prediction: np.ndarray, constant: np.ndarray,
               fold: np.ndarray) -> dict[str, float]:
    """Excess MSE over the constant and twice the population covariance, fold means, by hand."""
    excess, two_cov = [], []
    for f in np.unique(fold):
        y, p, c = label[fold == f], prediction[fold == f], constant[fold == f]
        excess.append(np.mean((p - y) ** 2) - np.mean((c - y) ** 2))
        two_cov.append(2.0 * np.mean((p - p.mean()) * (y - y.mean())))
    return {"excess": float(np.mean(excess)), "two_cov": float(np.mean(two_cov))}


def test_whole_row_decomposition_by_hand() -> None:
    predictions = hand_predictions()
    table = whole_row_decomposition(predictions)
    assert table.index.names == ["split", "metric", "predictor", "view"]
    assert list(table.index) == [("spatial", "m_z", "ResNet18", "uav"),
                                 ("spatial", "m_z", "ResNet18", "ugv"),
                                 ("spatial", "m_z", "terrain mean", "either")]
    whole = predictions[predictions["experiment"] == "whole"]
    for view in VIEWS:
        rows = whole[whole["view"] == view]
        expected = fold_means(rows["label"].to_numpy(), rows["prediction"].to_numpy(),
                              rows["constant"].to_numpy(), rows["fold"].to_numpy())
        got = table.loc[("spatial", "m_z", "ResNet18", view)]
        assert got["excess"] == pytest.approx(expected["excess"], abs=1e-15)
        assert got["two_cov"] == pytest.approx(expected["two_cov"], abs=1e-15)
    rows = whole[whole["view"] == "uav"]
    expected = fold_means(rows["label"].to_numpy(), rows["terrain_mean"].to_numpy(),
                          rows["constant"].to_numpy(), rows["fold"].to_numpy())
    got = table.loc[("spatial", "m_z", "terrain mean", "either")]
    assert got["excess"] == pytest.approx(expected["excess"], abs=1e-15)
    assert got["two_cov"] == pytest.approx(expected["two_cov"], abs=1e-15)


def test_decomposition_parts_and_their_identity() -> None:
    """``excess = bias2_excess + var_prediction − two_cov`` (var_label cancels), per row."""
    table = whole_row_decomposition(hand_predictions())
    assert list(table.columns) == ["excess", "bias2_excess", "var_prediction", "two_cov",
                                   "correlation"]
    np.testing.assert_allclose(table["excess"],
                               table["bias2_excess"] + table["var_prediction"] - table["two_cov"],
                               atol=1e-15)
    # the networks' excess differs between views here: they are not mixed up
    ugv = table.loc[("spatial", "m_z", "ResNet18", "ugv"), "excess"]
    uav = table.loc[("spatial", "m_z", "ResNet18", "uav"), "excess"]
    assert ugv != pytest.approx(uav)


def test_terrain_mean_rows_once_per_split_and_metric() -> None:
    predictions = halved_predictions(np.random.default_rng(2))
    predictions["terrain_mean"] = np.where(predictions["poi_id"] < "p18", 0.25, 0.75)
    table = whole_row_decomposition(predictions).reset_index()
    terrain = table[table["predictor"] == "terrain mean"]
    assert sorted(zip(terrain["split"], terrain["metric"])) == sorted(
        itertools.product(SPLITS, METRICS))
    assert set(terrain["view"]) == {"either"}
    network = table[table["predictor"] == "ResNet18"]
    assert len(network) == len(SPLITS) * len(METRICS) * len(VIEWS)
    assert set(network["view"]) == set(VIEWS)


def test_terrain_rows_get_their_own_paired_interval() -> None:
    """The mossy row's UAV error is exactly twice UGV's on every POI: (RMSE_ugv − RMSE_uav) /
    RMSE_ugv = −1 in every resample; the Whole row is not a terrain row."""
    predictions = halved_predictions(np.random.default_rng(0))
    rows = bootstrap_terrain_rows(predictions, blocks_of(poi_ids()), ["spatial"], 200,
                                  np.random.default_rng(SEED))
    assert list(zip(rows["experiment"], rows["metric"])) == [("mossy", m) for m in METRICS]
    assert (rows["improvement"] == -1.0).all()
    assert (rows["ci_low"] == -1.0).all() and (rows["ci_high"] == -1.0).all()
    assert (rows["share_not_better"] == 1.0).all() and (rows["pois"] == 30).all()
