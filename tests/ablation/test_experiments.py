"""The ablations' machinery on a tiny campaign: Table I's fold models are what they start from,
their held-out POIs what they score, and the summaries follow from constructed scores."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from learn.test_crossval import CPU, config, make_campaign
from uavterrain.ablation import experiments as ex
from uavterrain.learn.crossval import run_crossval
from uavterrain.learn.training import load_checkpoint

ABLATION = {"splits": ["spatial"], "folds": None, "metric": "m_z", "max_distance_m": 10.0,
            "bin_m": 1.0, "epochs": 1, "lr": 1e-4, "train_pois": None,
            "eval_views_per_bin": 50, "blur_distances_m": [5.0], "useful_margin": 0.0,
            "seed": 0}


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory):
    data = make_campaign()
    models = tmp_path_factory.mktemp("models")
    crossval = config(splits=["spatial"], folds=2, save_models="whole", subset_epochs=0,
                      subset_init="recalibrate")
    run_crossval(data, crossval, CPU, models_dir=models, progress=False)
    return data, crossval, models


def test_the_distance_ablation_scores_table_is_held_out_views(trained) -> None:
    data, crossval, models = trained
    abl = ex.AblationConfig.from_params(ABLATION)
    scores = ex.run_distance(data, crossval, abl, models, 16, CPU)
    assert set(scores["fold"]) == {0, 1}
    for fold in (0, 1):
        held = set(load_checkpoint(models / f"whole-spatial-ugv-joint-fold{fold}.pt")
                   .meta["held_out"])
        mine = scores[scores["fold"] == fold]
        assert set(mine["poi_id"]) <= held
        # every held-out view within 10 m is scored (the campaign's 2 m and 7 m views)
        ugv = mine[mine["experiment"] == "ugv"]
        expected = data.index[(data.index["view"] == "ugv") & data.index["poi_id"].isin(held)]
        assert sorted(ugv["view_row"]) == sorted(expected["row"])
        assert set(ugv["distance_m"]) == set(expected["distance_m"]) <= {2.0, 6.0, 7.0, 8.0}
        # the constant is the fold's training mean in Table I's units, on the same views
        constant = mine[mine["experiment"] == "constant"]
        assert np.ptp(constant["prediction"]) == 0
        np.testing.assert_allclose(constant["label"], ugv["label"])
    bins = ex.distance_bins(scores, 1.0)
    assert set(bins["bin"]) == set(np.floor(scores.loc[scores["experiment"] == "ugv",
                                                       "distance_m"]))


def test_the_blur_ablation_level_zero_is_the_whole_network(trained) -> None:
    data, crossval, models = trained
    abl = ex.AblationConfig.from_params({**ABLATION, "epochs": 0})
    blurred = {0.0: data.arrays["uav"], 5.0: data.arrays["uav"][:, ::-1].copy()}
    scores = ex.run_blur(data, crossval, abl, models, 16, CPU, blurred)
    zero = scores[scores["level_m"] == 0]
    flipped = scores[scores["level_m"] == 5.0]
    # without fine-tuning, level 0 scores the Whole network on unchanged patches, level 5 on the
    # changed ones: same POIs and labels, other predictions
    assert list(zero["poi_id"]) == list(flipped["poi_id"])
    np.testing.assert_allclose(zero["label"], flipped["label"])
    assert not np.allclose(zero["prediction"], flipped["prediction"])


def _constructed(slope: float, uav_rmse: float) -> pd.DataFrame:
    """Scores whose UGV error is exactly ``slope × bin`` and UAV error ``uav_rmse``."""
    rows = []
    for fold in (0, 1, 2):
        for b in range(10):
            err = slope * (b + 0.5)
            for sign in (-1, 1):
                rows.append({"experiment": "ugv", "split": "spatial", "fold": fold,
                             "distance_m": b + 0.5, "label": 0.5, "prediction": 0.5 + sign * err})
        for sign in (-1, 1):
            rows.append({"experiment": "uav_whole", "split": "spatial", "fold": fold,
                         "distance_m": np.nan, "label": 0.5, "prediction": 0.5 + sign * uav_rmse})
    return pd.DataFrame(rows)


def test_the_useful_range_is_where_the_ground_view_stays_worse() -> None:
    # UGV RMSE 0.02 · (bin + 0.5) exceeds the UAV's 0.105 from the 5 m bin (0.11) on
    out = ex.useful_range_m(_constructed(0.02, 0.105), 1.0, 0.0)["spatial"]
    assert out["per_fold_m"] == {0: 5.0, 1: 5.0, 2: 5.0} and out["mean_m"] == 5.0
    # a 20 % margin moves it to where 0.02 (b + 0.5) > 0.126: the 6 m bin (0.13)
    assert ex.useful_range_m(_constructed(0.02, 0.105), 1.0, 0.2)["spatial"]["mean_m"] == 6.0
    # worse at 0-1 m but better at 2-3 m: not worse for good until the trailing run starts
    dip = _constructed(0.02, 0.105)
    near = (dip["experiment"] == "ugv") & (dip["distance_m"] < 1)
    dip.loc[near, "prediction"] = 0.5 + np.sign(dip.loc[near, "prediction"] - 0.5) * 0.3
    assert ex.useful_range_m(dip, 1.0, 0.0)["spatial"]["mean_m"] == 5.0
    # never worse: no range
    flat = ex.useful_range_m(_constructed(0.0, 0.11), 1.0, 0.0)["spatial"]
    assert flat["mean_m"] is None and flat["folds_crossing"] == 0


def test_monotonicity_is_measured_not_assumed() -> None:
    rising = _constructed(0.02, 0.1)
    rising = rising[rising["experiment"] == "ugv"].assign(bin=lambda s: np.floor(s["distance_m"]))
    np.testing.assert_allclose(ex.monotonicity(rising, "bin")["spatial"]["per_fold"], 1.0)
    falling = rising.assign(bin=-rising["bin"])
    assert ex.monotonicity(falling, "bin")["spatial"]["positive_folds"] == 0


def test_views_are_sampled_per_bin_and_reproducibly() -> None:
    views = pd.DataFrame({"distance_m": np.repeat(np.arange(5) + 0.5, [3, 40, 40, 10, 40]),
                          "row": np.arange(133)})
    a, b = (ex.sample_views(views, 1.0, 20, seed=7) for _ in range(2))
    pd.testing.assert_frame_equal(a, b)
    assert np.floor(a["distance_m"]).value_counts().sort_index().tolist() == [3, 20, 20, 10, 20]


def test_params_are_checked(tmp_path: Path) -> None:
    with pytest.raises(ex.AblationError, match="unknown keys"):
        ex.AblationConfig.from_params({**ABLATION, "foo": 1})
    with pytest.raises(ex.AblationError, match="blur_distances_m"):
        ex.AblationConfig.from_params({**ABLATION, "blur_distances_m": []})
    with pytest.raises(ex.AblationError, match="no Whole model of fold 0"):
        ex.checkpoint_path(tmp_path, "spatial", "ugv", 0, "m_z")
