"""The train stage's tables written and read back, the validation curves for ``dvc plots``, and
the patch size read from the patches stage's summary."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from uavterrain.core.contracts import METRICS, VIEWS
from uavterrain.learn.crossval import (
    PREDICTION_COLUMNS,
    CrossValError,
    CrossValResult,
    read_crossval_data,
    read_crossval_result,
    write_crossval_tables,
)

FOLDS = 3
EPOCHS = 4


def small_result(rng: np.random.Generator) -> CrossValResult:
    """Whole rows in both splits and one terrain row; three folds of four POIs."""
    predictions, history, timings = [], [], []
    for experiment, split, view in itertools.product(("whole", "mossy"), ("random", "spatial"),
                                                     VIEWS):
        for fold, metric in itertools.product(range(FOLDS), METRICS):
            ids = [f"p{fold}{i}" for i in range(4)]
            label = rng.uniform(0, 1, 4)
            predictions.append(pd.DataFrame({
                "experiment": experiment, "split": split, "fold": fold, "view": view,
                "metric": metric, "poi_id": ids, "terrain": "mossy", "label": label,
                "prediction": label + rng.normal(0, 0.1, 4), "constant": 0.5,
                "terrain_mean": 0.45}))
        epochs = range(EPOCHS) if experiment == "whole" else range(1)
        history += [{"experiment": experiment, "split": split, "view": view, "network": "joint",
                     "fold": fold, "epoch": epoch, "train_loss": float(rng.uniform()),
                     "val_loss": float(rng.uniform())}
                    for fold in range(FOLDS) for epoch in epochs]
        timings += [{"experiment": experiment, "split": split, "view": view, "fold": fold,
                     "seconds": float(rng.uniform(1, 5)), "images": int(rng.integers(100, 200))}
                    for fold in range(FOLDS)]
    table = pd.concat(predictions, ignore_index=True)[list(PREDICTION_COLUMNS)]
    return CrossValResult(table, pd.DataFrame(history), pd.DataFrame(timings),
                          precision="fp32", precision_reason="x")


def written(tmp_path: Path) -> tuple[CrossValResult, Path]:
    result = small_result(np.random.default_rng(0))
    folder = tmp_path / "cv"
    folder.mkdir()
    write_crossval_tables(result, folder)
    run = {"precision": "fp32", "precision_reason": "x"}
    (folder / "metrics.json").write_text(json.dumps({"run": run}), encoding="utf-8")
    return result, folder


def test_tables_round_trip(tmp_path: Path) -> None:
    result, folder = written(tmp_path)
    back = read_crossval_result(folder)
    pd.testing.assert_frame_equal(back.predictions, result.predictions)
    pd.testing.assert_frame_equal(back.history, result.history)
    pd.testing.assert_frame_equal(back.timings, result.timings)
    assert back.precision == "fp32"
    assert back.precision_reason == "x"
    assert (folder / "fold_scores.csv").is_file()


def test_precision_comes_from_the_metrics_file(tmp_path: Path) -> None:
    _, folder = written(tmp_path)
    run = {"precision": "bf16", "precision_reason": "native bf16"}
    (folder / "metrics.json").write_text(json.dumps({"rmse": {}, "run": run}), encoding="utf-8")
    back = read_crossval_result(folder)
    assert (back.precision, back.precision_reason) == ("bf16", "native bf16")


def test_validation_curves_of_the_whole_rows(tmp_path: Path) -> None:
    result, folder = written(tmp_path)
    plots = {p.name for p in (folder / "plots").iterdir()}
    assert plots == {f"whole_{s}_{v}.csv" for s in ("random", "spatial") for v in VIEWS}
    curve = pd.read_csv(folder / "plots" / "whole_spatial_uav.csv")
    assert list(curve.columns) == ["epoch"] + [f"val_loss_fold{f}" for f in range(FOLDS)]
    assert curve["epoch"].tolist() == list(range(EPOCHS))
    history = result.history
    expected = history[(history["experiment"] == "whole") & (history["split"] == "spatial")
                       & (history["view"] == "uav") & (history["fold"] == 1)]
    np.testing.assert_allclose(curve["val_loss_fold1"], expected.sort_values("epoch")["val_loss"])


def test_reading_an_empty_folder_says_how_to_make_it(tmp_path: Path) -> None:
    with pytest.raises(CrossValError, match="dvc repro train"):
        read_crossval_result(tmp_path)


def data_dir(root: Path, summary: object | None) -> Path:
    """The smallest training data the stage reads: two POIs, one view each per camera."""
    patches = root / "patches"
    patches.mkdir(parents=True)
    pd.DataFrame({"poi_id": ["a", "b", "a", "b"], "view": ["ugv", "ugv", "uav", "uav"],
                  "row": [0, 1, 0, 1], "distance_m": [2.0, 3.0, np.nan, np.nan]}) \
        .to_parquet(patches / "index.parquet", index=False)
    for view in VIEWS:
        np.save(patches / f"{view}.npy", np.zeros((2, 4, 4, 3), dtype=np.uint8))
    pd.DataFrame({"poi_id": ["a", "b"], **{m: [0.1, 0.2] for m in METRICS}}) \
        .to_parquet(root / "labels.parquet", index=False)
    pd.DataFrame({"poi_id": ["a", "b"], "session": "s1", "terrain": "mossy", "x": [0.0, 1.0],
                  "y": [0.0, 0.0]}).to_parquet(root / "pois.parquet", index=False)
    if summary is not None:
        (patches / "summary.json").write_text(json.dumps(summary), encoding="utf-8")
    return root


def test_patch_size_read_from_the_summary(tmp_path: Path) -> None:
    data = read_crossval_data(data_dir(tmp_path / "data", {"patch": {"size_m": 2.0,
                                                                     "size_px": 64}}))
    assert data.patch_size_m == 2.0
    assert data.arrays["uav"].shape == (2, 4, 4, 3)
    assert list(data.pois["poi_id"]) == ["a", "b"]


@pytest.mark.parametrize("summary", [None, {}, {"patch": {"size_px": 64}},
                                     {"patch": {"size_m": "wide"}}, {"patch": None}])
def test_a_summary_without_the_patch_size_is_refused(tmp_path: Path,
                                                     summary: object | None) -> None:
    with pytest.raises(CrossValError, match=r"patch\.size_m"):
        read_crossval_data(data_dir(tmp_path / "data", summary))
