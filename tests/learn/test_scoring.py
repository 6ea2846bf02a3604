"""Scores of held-out predictions: fold RMSEs and their spread against NumPy, the pooled-RMSE
bound that rules out one pooled model behind the paper's Whole row, and the paired block
bootstrap against cases whose answer is known."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from uavterrain.learn.scoring import (
    ScoringError,
    block_bootstrap_improvement,
    constant_errors,
    error_decomposition,
    paired_errors,
    score_folds,
    spatial_blocks,
    subset_decomposition,
    summarise_folds,
    view_improvement,
)


def make_predictions(rng: np.random.Generator, n: int = 60, folds: int = 3) -> pd.DataFrame:
    """Whole-row predictions of both views for ``n`` POIs on two terrains; UAV errors are half
    the UGV errors."""
    poi = [f"p{i:03d}" for i in range(n)]
    label = rng.uniform(0, 1, n)
    noise = rng.normal(0, 0.1, n)
    frames = []
    for view, scale in (("ugv", 1.0), ("uav", 0.5)):
        frames.append(pd.DataFrame({
            "experiment": "whole", "split": "random", "fold": np.arange(n) % folds,
            "view": view, "metric": "m_z", "poi_id": poi,
            "terrain": np.where(np.arange(n) < n // 3, "mossy", "trails"),
            "label": label, "prediction": label + scale * noise, "constant": 0.5}))
    return pd.concat(frames, ignore_index=True)


def test_fold_scores_and_spread_match_numpy() -> None:
    rng = np.random.default_rng(0)
    predictions = make_predictions(rng)
    folds = score_folds(predictions)
    ugv = predictions[predictions["view"] == "ugv"]
    expected = [np.sqrt(np.mean((g["prediction"] - g["label"]) ** 2))
                for _, g in ugv.groupby("fold")]
    got = folds[folds["view"] == "ugv"].sort_values("fold")["rmse"].to_numpy()
    np.testing.assert_allclose(got, expected)
    summary = summarise_folds(folds).set_index("view")
    assert summary.loc["ugv", "rmse_mean"] == pytest.approx(np.mean(expected))
    assert summary.loc["ugv", "rmse_std"] == pytest.approx(np.std(expected, ddof=1))
    constant = np.sqrt(np.mean((0.5 - ugv["label"]) ** 2))
    assert summary.loc["ugv", "n"] == 60
    assert folds["rmse_constant"].mean() == pytest.approx(constant, rel=0.1)
    # errors halved on every POI: UAV's RMSE is exactly half, a 50 % improvement
    improvement = view_improvement(summarise_folds(folds))
    assert improvement["improvement"].iloc[0] == pytest.approx(0.5)


def test_pooled_rmse_lies_between_its_subsets() -> None:
    rng = np.random.default_rng(1)
    predictions = make_predictions(rng)
    parts = subset_decomposition(predictions)
    for _, cell in parts.groupby(["split", "view", "metric"]):
        pooled = cell["pooled_rmse"].iloc[0]
        assert cell["rmse"].min() <= pooled <= cell["rmse"].max()
        assert cell["pooled_check"].iloc[0] == pytest.approx(pooled)
        assert cell["share"].sum() == pytest.approx(1.0)
    mossy = parts[(parts["terrain"] == "mossy") & (parts["view"] == "ugv")]
    assert mossy["share"].iloc[0] == pytest.approx(20 / 60)


def test_bootstrap_with_uniformly_halved_errors_is_certain() -> None:
    rng = np.random.default_rng(2)
    predictions = make_predictions(rng)
    pois = pd.DataFrame({"poi_id": predictions["poi_id"].unique(), "session": "s",
                         "x": np.arange(60) * 0.3, "y": 0.0})
    errors = paired_errors(predictions, "whole", "random", "m_z")
    out = block_bootstrap_improvement(errors, spatial_blocks(pois, 3.0), 500, rng)
    # every resample has UAV errors exactly half of UGV's: RMSE ratio 0.5, always
    assert out["improvement"] == pytest.approx(0.5)
    assert out["ci_low"] == pytest.approx(0.5) and out["ci_high"] == pytest.approx(0.5)
    assert out["share_not_better"] == 0.0
    assert out["blocks"] == 6 and out["pois"] == 60


def test_bootstrap_of_exchangeable_views_covers_zero_and_widens_with_blocks() -> None:
    """Both views equally good, errors correlated within 3 m stretches of ground: the interval
    must contain 0, and resampling blocks must give a wider interval than resampling POIs."""
    rng = np.random.default_rng(3)
    n = 600
    stretch = np.arange(n) // 10
    shared = {v: rng.normal(0, 1, n // 10)[stretch] + 0.3 * rng.normal(0, 1, n)
              for v in ("ugv", "uav")}
    errors = pd.DataFrame({v: e**2 for v, e in shared.items()},
                          index=[f"p{i:04d}" for i in range(n)])
    pois = pd.DataFrame({"poi_id": errors.index, "session": "s", "x": np.arange(n) * 0.3,
                         "y": 0.0})
    blocked = block_bootstrap_improvement(errors, spatial_blocks(pois, 3.0), 2000,
                                          np.random.default_rng(4))
    per_poi = block_bootstrap_improvement(errors, spatial_blocks(pois, 0.3), 2000,
                                          np.random.default_rng(4))
    assert blocked["ci_low"] < 0.0 < blocked["ci_high"]
    assert 0.05 < blocked["share_not_better"] < 0.95
    assert (blocked["ci_high"] - blocked["ci_low"]) > 1.5 * (per_poi["ci_high"]
                                                             - per_poi["ci_low"])


def test_skill_over_the_constant_is_exact_when_the_network_shrinks_every_error() -> None:
    """A network whose error at every POI is 0.8 of the constant's: skill 1 − 0.8, certain; the
    constant against itself: no skill, never better."""
    rng = np.random.default_rng(6)
    predictions = make_predictions(rng)
    uav = predictions["view"] == "uav"
    predictions.loc[uav, "prediction"] = (predictions["label"] + 0.8 * (predictions["constant"]
                                                                        - predictions["label"]))
    pois = pd.DataFrame({"poi_id": predictions["poi_id"].unique(), "session": "s",
                         "x": np.arange(60) * 0.3, "y": 0.0})
    blocks = spatial_blocks(pois, 3.0)
    errors = constant_errors(predictions, "whole", "random", "m_z", "uav")
    assert list(errors.columns) == ["constant", "network"] and len(errors) == 60
    # the squared errors, recomputed by hand for one POI
    first = predictions[uav].iloc[0]
    assert errors.loc[first["poi_id"], "constant"] == pytest.approx(
        (first["constant"] - first["label"]) ** 2)
    out = block_bootstrap_improvement(errors, blocks, 500, rng, columns=("constant", "network"))
    assert out["improvement"] == pytest.approx(0.2)
    assert out["ci_low"] == pytest.approx(0.2) and out["ci_high"] == pytest.approx(0.2)
    assert out["rmse_network"] == pytest.approx(0.8 * out["rmse_constant"])
    same = errors.assign(network=errors["constant"])
    flat = block_bootstrap_improvement(same, blocks, 500, rng, columns=("constant", "network"))
    assert flat["improvement"] == 0.0 and flat["share_not_better"] == 1.0
    with pytest.raises(ScoringError, match="no predictions"):
        constant_errors(predictions, "whole", "spatial", "m_z", "uav")


def test_error_decomposition_adds_up_to_each_folds_mse() -> None:
    rng = np.random.default_rng(5)
    rows = make_predictions(rng, n=90)
    rows = rows.assign(prediction=rows["prediction"] + rng.normal(0.05, 0.1, len(rows)))
    table = error_decomposition(rows)
    assert len(table) == 2 * 3  # two views x three folds
    for _, cell in table.iterrows():
        held = rows[(rows["view"] == cell["view"]) & (rows["fold"] == cell["fold"])]
        y, p = held["label"].to_numpy(), held["prediction"].to_numpy()
        assert cell["mse"] == pytest.approx(np.mean((p - y) ** 2), rel=1e-12)
        assert cell["covariance"] == pytest.approx(np.cov(p, y, ddof=0)[0, 1], rel=1e-12)
        assert cell["correlation"] == pytest.approx(np.corrcoef(p, y)[0, 1], rel=1e-12)
        assert cell["var_prediction"] + cell["bias2"] + cell["var_label"] \
            - 2 * cell["covariance"] == pytest.approx(cell["mse"], rel=1e-12)
        assert cell["bias2_constant"] + cell["var_label"] == pytest.approx(
            np.mean((0.5 - y) ** 2), rel=1e-12)


def test_error_decomposition_tells_shrunk_signal_from_uncorrelated_variance() -> None:
    # p = m + k (y - m) about the label mean m: bias 0, variance k² var, covariance k var,
    # mse (1 - k)² var; predictions that ignore the labels add exactly their own variance
    label = np.linspace(0.0, 1.0, 41)
    var = float(np.var(label))
    mean = float(label.mean())
    noise = np.tile([0.1, -0.1], 21)[:41]
    noise -= noise.mean()
    noise -= label * (noise @ (label - mean)) / ((label - mean) @ (label - mean))  # ⟂ labels
    rows = pd.DataFrame({"experiment": "whole", "split": "spatial", "view": "uav",
                         "metric": "m_z", "fold": 0, "label": label, "constant": mean})
    shrunk = error_decomposition(rows.assign(prediction=mean + 0.5 * (label - mean))).iloc[0]
    assert shrunk["bias2"] == pytest.approx(0.0, abs=1e-15)
    assert shrunk["var_prediction"] == pytest.approx(0.25 * var)
    assert shrunk["covariance"] == pytest.approx(0.5 * var)
    assert shrunk["excess"] == pytest.approx(0.25 * var - var)
    blind = error_decomposition(rows.assign(prediction=mean + noise)).iloc[0]
    assert abs(blind["covariance"]) < 1e-12
    assert blind["excess"] == pytest.approx(float(np.mean(noise**2)))
    assert blind["var_prediction"] + blind["bias2"] == pytest.approx(float(np.mean(noise**2)))
    drifting = rows.assign(prediction=mean, constant=label)
    with pytest.raises(ScoringError, match="varies within one fold"):
        error_decomposition(drifting)


def test_unpaired_predictions_are_refused() -> None:
    rng = np.random.default_rng(5)
    predictions = make_predictions(rng)
    predictions = predictions.drop(index=predictions.index[(predictions["view"] == "uav")][:2])
    with pytest.raises(ScoringError, match="2 POIs are scored from one view only"):
        paired_errors(predictions, "whole", "random", "m_z")
    with pytest.raises(ScoringError, match="lacks columns"):
        score_folds(predictions.drop(columns="constant"))
