"""The schema of ``results/cv/metrics.json``: the nesting of every block pinned on hand-made
tables, NaN spreads as JSON null, a JSON round trip, and the top-level check of the writer."""

from __future__ import annotations

import itertools
import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from uavterrain.core.contracts import METRICS, VIEWS
from uavterrain.learn.scoring import (
    bootstrap_terrain_rows,
    bootstrap_whole_row,
    score_folds,
    summarise_folds,
    view_improvement,
    whole_row_decomposition,
)
from uavterrain.report.errors import ReportError
from uavterrain.report.metrics import (
    TRAINING_METRICS_KEYS,
    fold_draw_metrics,
    rmse_cells,
    training_metrics,
    write_metrics,
)

SPLITS = ("random", "spatial")
EXPERIMENTS = ("whole", "mossy")
CELL_KEYS = {"rmse", "rmse_std", "constant", "terrain_mean", "folds"}
INTERVAL_KEYS = {"ci_low", "ci_high", "share_not_better"}
#: the one cell whose spread is undefined (a single fold's std is NaN)
NAN_CELL = ("spatial", "mossy", "uav", "m_p")


def hand_summary() -> pd.DataFrame:
    """A fold summary (the columns of ``summarise_folds``) with a distinct value in every cell."""
    rows = []
    for k, (split, experiment, view, metric) in enumerate(
            itertools.product(SPLITS, EXPERIMENTS, VIEWS, METRICS)):
        rmse = 0.05 + 0.001 * k
        std = np.nan if (split, experiment, view, metric) == NAN_CELL else 0.002 + 1e-4 * k
        rows.append({"experiment": experiment, "split": split, "view": view, "metric": metric,
                     "folds": 3 + (k % 2), "n": 60, "rmse_mean": rmse, "rmse_std": std,
                     "constant_mean": 0.1 + 0.001 * k, "constant_std": 0.01,
                     "ratio_to_constant": rmse / (0.1 + 0.001 * k),
                     "terrain_mean": 0.09 + 0.001 * k, "ratio_to_terrain_mean": 0.5})
    return pd.DataFrame(rows)


def hand_improvements() -> pd.DataFrame:
    """``view_improvement``'s columns, by hand."""
    rows = [{"experiment": e, "split": s, "metric": m, "ugv": 0.1, "uav": 0.08,
             "improvement": 0.1 * (i + 1) + 0.01 * j}
            for i, (s, e) in enumerate(itertools.product(SPLITS, EXPERIMENTS))
            for j, m in enumerate(METRICS)]
    return pd.DataFrame(rows)


def hand_intervals() -> tuple[pd.DataFrame, pd.DataFrame]:
    """``bootstrap_whole_row``'s two tables (improvement; skill), by hand."""
    extra = {"level": 0.95, "blocks": 7, "pois": 60, "n_boot": 100}
    improvement = pd.DataFrame([
        {"split": s, "metric": m, "rmse_ugv": 0.1, "rmse_uav": 0.08, "improvement": 0.2 + j,
         "ci_low": 0.1, "ci_high": 0.3, "share_not_better": 0.01, **extra}
        for s in SPLITS for j, m in enumerate(METRICS)])
    skill = pd.DataFrame([
        {"split": s, "view": v, "metric": m, "rmse_constant": 0.1, "rmse_network": 0.09,
         "skill": 0.1 + j, "ci_low": -0.1, "ci_high": 0.2, "share_not_better": 0.3, **extra}
        for s in SPLITS for v in VIEWS for j, m in enumerate(METRICS)])
    return improvement, skill


def hand_decomposition() -> pd.DataFrame:
    """``whole_row_decomposition``'s index and columns, with the terrain-mean rows."""
    keys = [(s, m, "ResNet18", v) for s in SPLITS for m in METRICS for v in VIEWS]
    keys += [(s, m, "terrain mean", "either") for s in SPLITS for m in METRICS]
    index = pd.MultiIndex.from_tuples(keys, names=["split", "metric", "predictor", "view"])
    k = np.arange(len(keys), dtype=float)
    return pd.DataFrame({"excess": 1e-3 * k, "bias2_excess": 1e-4 * k,
                         "var_prediction": 2e-3 * k, "two_cov": 3e-3 * k,
                         "correlation": 0.01 * k}, index=index)


def hand_draws() -> dict[str, Any]:
    """The ``fold_draws`` block from hand-made probe tables."""
    share = pd.Series({"statistics": 0.25, "terrain (true)": 0.5, "statistics -> terrain": 0.0})
    recognition = pd.DataFrame({"median": [0.6, 0.7], "min": [0.5, 0.6], "max": [0.8, 0.9]},
                               index=pd.Index(list(VIEWS), name="view"))
    summary = pd.DataFrame([
        {"input": i, "metric": m, "view": v, "draws": 4, "median": 0.9, "p10": 0.8,
         "p90": 1.1, "share_below_1": 0.75}
        for i in share.index for v in VIEWS for m in METRICS])
    beyond = pd.Series({(v, m): 0.1 * k for k, (v, m) in
                        enumerate((v, m) for v in VIEWS for m in METRICS)})
    return fold_draw_metrics(4, share, recognition, summary, beyond)


def hand_document() -> dict[str, Any]:
    improvement, skill = hand_intervals()
    run = {"seconds": 12.5, "images": 1000, "device": "cpu", "precision": "fp32",
           "precision_reason": "set explicitly"}
    return training_metrics(hand_summary(), hand_improvements(), improvement, skill,
                            hand_decomposition(), hand_draws(), run)


def test_top_level_is_the_pinned_keys() -> None:
    assert tuple(hand_document()) == TRAINING_METRICS_KEYS


def test_rmse_nesting_and_values() -> None:
    summary = hand_summary()
    rmse = hand_document()["rmse"]
    assert set(rmse) == set(SPLITS)
    for split in SPLITS:
        assert set(rmse[split]) == set(EXPERIMENTS)
        for experiment in EXPERIMENTS:
            assert set(rmse[split][experiment]) == set(VIEWS)
            for view in VIEWS:
                assert set(rmse[split][experiment][view]) == set(METRICS)
                for metric in METRICS:
                    assert set(rmse[split][experiment][view][metric]) == CELL_KEYS
    # every value lands in its own cell (each summary row has distinct numbers)
    for row in summary.itertuples():
        cell = rmse[row.split][row.experiment][row.view][row.metric]
        assert cell["rmse"] == row.rmse_mean
        assert cell["constant"] == row.constant_mean
        assert cell["terrain_mean"] == row.terrain_mean
        assert cell["folds"] == row.folds and isinstance(cell["folds"], int)


def test_nan_spread_becomes_null() -> None:
    split, experiment, view, metric = NAN_CELL
    cells = rmse_cells(hand_summary())
    assert cells[split][experiment][view][metric]["rmse_std"] is None
    others = [c["rmse_std"] for s in cells.values() for e in s.values() for v in e.values()
              for c in v.values()]
    assert sum(o is None for o in others) == 1
    text = json.dumps(hand_document(), allow_nan=False)
    assert json.loads(text)["rmse"][split][experiment][view][metric]["rmse_std"] is None


def test_improvement_blocks() -> None:
    document = hand_document()
    improvements = hand_improvements()
    assert set(document["improvement"]) == set(SPLITS)
    for split in SPLITS:
        assert set(document["improvement"][split]) == set(EXPERIMENTS)
        for experiment in EXPERIMENTS:
            assert set(document["improvement"][split][experiment]) == set(METRICS)
    by_cell = improvements.set_index(["split", "experiment", "metric"])["improvement"]
    assert document["improvement"]["spatial"]["mossy"]["m_p"] == by_cell[("spatial", "mossy",
                                                                           "m_p")]
    assert set(document["mean_improvement_whole"]) == set(SPLITS)
    for split in SPLITS:
        whole = improvements[(improvements["split"] == split)
                             & (improvements["experiment"] == "whole")]
        assert document["mean_improvement_whole"][split] == pytest.approx(
            whole["improvement"].mean())


def test_bootstrap_and_skill_keys() -> None:
    document = hand_document()
    assert set(document["bootstrap"]) == {f"{s}/{m}" for s in SPLITS for m in METRICS}
    for cell in document["bootstrap"].values():
        assert set(cell) == {"improvement"} | INTERVAL_KEYS
    assert document["bootstrap"]["spatial/m_omega"]["improvement"] == pytest.approx(1.2)
    assert set(document["skill_over_constant"]) == {
        f"{s}/{v}/{m}" for s in SPLITS for v in VIEWS for m in METRICS}
    for cell in document["skill_over_constant"].values():
        assert set(cell) == {"skill"} | INTERVAL_KEYS
    assert document["skill_over_constant"]["random/uav/m_p"]["skill"] == pytest.approx(2.1)


def test_error_decomposition_keys_are_split_view_metric() -> None:
    decomposition = hand_decomposition()
    block = hand_document()["error_decomposition"]
    # the networks' cells only: the terrain-mean rows ("either") are not in the file
    assert set(block) == {f"{s}/{v}/{m}" for s in SPLITS for v in VIEWS for m in METRICS}
    for cell in block.values():
        assert set(cell) == {"correlation", "excess", "var_prediction", "two_cov"}
    expected = decomposition.loc[("spatial", "m_omega", "ResNet18", "ugv")]
    got = block["spatial/ugv/m_omega"]
    assert got == {k: pytest.approx(expected[k]) for k in got}


def test_fold_draws_block() -> None:
    block = hand_document()["fold_draws"]
    assert set(block) == {"draws", "share_all_six_below_constant",
                          "recognition_accuracy_median", "cells", "share_beyond_terrain"}
    assert block["share_beyond_terrain"]["ugv/m_z"] == 0.0
    assert block["share_beyond_terrain"][f"{VIEWS[-1]}/{METRICS[-1]}"] == pytest.approx(0.5)
    assert block["draws"] == 4
    assert block["share_all_six_below_constant"] == {
        "statistics": 0.25, "terrain (true)": 0.5, "statistics -> terrain": 0.0}
    assert block["recognition_accuracy_median"] == {"ugv": 0.6, "uav": 0.7}
    inputs = block["share_all_six_below_constant"]
    assert set(block["cells"]) == {f"{i}/{v}/{m}" for i in inputs for v in VIEWS
                                   for m in METRICS}
    for cell in block["cells"].values():
        assert cell == {"median": 0.9, "p10": 0.8, "p90": 1.1, "share_below_1": 0.75}


def test_document_round_trips_through_json() -> None:
    document = hand_document()
    assert json.loads(json.dumps(document, allow_nan=False)) == document


def predictions_for_pipeline(rng: np.random.Generator, n: int = 48) -> pd.DataFrame:
    """Whole and one terrain row, both splits and views, three metrics, three folds."""
    poi = [f"p{i:02d}" for i in range(n)]
    terrain = np.where(np.arange(n) % 2 == 0, "mossy", "gravel")
    frames = []
    for experiment, split, view, metric in itertools.product(EXPERIMENTS, SPLITS, VIEWS, METRICS):
        keep = terrain == "mossy" if experiment == "mossy" else np.ones(n, bool)
        label = rng.uniform(0, 1, n)
        frames.append(pd.DataFrame({
            "experiment": experiment, "split": split, "fold": np.arange(n) % 3, "view": view,
            "metric": metric, "poi_id": poi, "terrain": terrain, "label": label,
            "prediction": label + rng.normal(0, 0.1, n), "constant": 0.5,
            "terrain_mean": np.where(terrain == "mossy", 0.4, 0.6)})[keep])
    return pd.concat(frames, ignore_index=True)


def test_document_from_the_producers_tables(tmp_path: Path) -> None:
    """The real producers' tables (scoring, not hand-made) give the same schema."""
    predictions = predictions_for_pipeline(np.random.default_rng(3))
    summary = summarise_folds(score_folds(predictions))
    blocks = pd.Series([f"b{i % 6}" for i in range(48)], index=[f"p{i:02d}" for i in range(48)])
    intervals, skill = bootstrap_whole_row(predictions, blocks, SPLITS, 200,
                                           np.random.default_rng(0))
    rows = bootstrap_terrain_rows(predictions, blocks, SPLITS, 200, np.random.default_rng(1))
    document = training_metrics(summary, view_improvement(summary), intervals, skill,
                                whole_row_decomposition(predictions), hand_draws(),
                                {"precision": "fp32"}, rows)
    assert tuple(document) == TRAINING_METRICS_KEYS
    terrains = sorted(set(predictions["experiment"]) - {"whole"})
    assert set(document["bootstrap_rows"]) == {
        f"{s}/{t}/{m}" for s in SPLITS for t in terrains for m in METRICS
        if ((predictions["split"] == s) & (predictions["experiment"] == t)).any()}
    for cell in document["bootstrap_rows"].values():
        assert set(cell) == {"improvement"} | INTERVAL_KEYS
    assert set(document["rmse"]["spatial"]["mossy"]["uav"]["m_z"]) == CELL_KEYS
    assert set(document["bootstrap"]) == {f"{s}/{m}" for s in SPLITS for m in METRICS}
    assert set(document["error_decomposition"]) == {
        f"{s}/{v}/{m}" for s in SPLITS for v in VIEWS for m in METRICS}
    path = write_metrics(document, tmp_path / "cv" / "metrics.json")
    assert json.loads(path.read_text(encoding="utf-8")) == json.loads(json.dumps(document))


def test_write_metrics_writes_indented_json(tmp_path: Path) -> None:
    document = hand_document()
    path = tmp_path / "results" / "cv" / "metrics.json"
    assert write_metrics(document, path) == path
    text = path.read_text(encoding="utf-8")
    assert json.loads(text) == document
    assert text.startswith('{\n  "rmse": {')


@pytest.mark.parametrize("missing", TRAINING_METRICS_KEYS)
def test_write_metrics_refuses_a_document_lacking_a_key(tmp_path: Path, missing: str) -> None:
    document = {k: v for k, v in hand_document().items() if k != missing}
    path = tmp_path / "results" / "cv" / "metrics.json"
    with pytest.raises(ReportError, match=missing):
        write_metrics(document, path)
    assert not path.exists()
    assert not path.parent.exists()
