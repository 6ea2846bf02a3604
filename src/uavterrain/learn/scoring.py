"""Scores of the cross-validated predictions (``results/cv/predictions.parquet``): RMSE per fold and
its spread, the constant predictor beside it, the improvement of one view over the other, how a
pooled RMSE relates to its subsets', and paired block-bootstrap intervals for UAV against UGV and
for each view's network against the constant predictor.

All RMSEs are in the normalised units of the experiment that produced the predictions.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from uavterrain.core.contracts import VIEWS, require_columns
from uavterrain.learn.dataset import ordered_metrics
from uavterrain.learn.errors import LearnError

CELL = ["experiment", "split", "view", "metric"]


class ScoringError(LearnError, ValueError):
    """Predictions are missing columns or cannot be paired."""



def rmse(error: np.ndarray) -> float:
    """Root mean square of ``error``.

    >>> rmse(np.array([3.0, -4.0]))
    3.5355...
    """
    error = np.asarray(error, dtype=np.float64)
    if error.size == 0:
        raise ScoringError("RMSE of nothing")
    return float(np.sqrt(np.mean(error**2)))


def score_folds(predictions: pd.DataFrame) -> pd.DataFrame:
    """One row per (experiment, split, view, metric, fold): ``n``, ``rmse`` of the predictor,
    ``rmse_constant`` of the training-mean predictor and (when the column is there)
    ``rmse_terrain`` of the terrain-mean predictor, on the same held-out POIs."""
    require_columns(predictions, CELL + ["fold", "label", "prediction", "constant"],
                    "predictions", ScoringError)
    label = predictions["label"]
    err = predictions.assign(se=(predictions["prediction"] - label) ** 2,
                             se_constant=(predictions["constant"] - label) ** 2)
    aggregations = {"n": ("se", "size"), "mse": ("se", "mean"),
                    "mse_constant": ("se_constant", "mean")}
    if "terrain_mean" in predictions.columns:
        err["se_terrain"] = (predictions["terrain_mean"] - label) ** 2
        aggregations["mse_terrain"] = ("se_terrain", "mean")
    table = err.groupby(CELL + ["fold"], sort=True).agg(**aggregations)
    for name in ("", "_constant", "_terrain"):
        if f"mse{name}" in table.columns:
            table[f"rmse{name}"] = np.sqrt(table.pop(f"mse{name}"))
    return table.reset_index()


def summarise_folds(fold_scores: pd.DataFrame) -> pd.DataFrame:
    """Mean and sample standard deviation (ddof = 1) over folds of both RMSEs, per cell."""
    require_columns(fold_scores, CELL + ["fold", "n", "rmse", "rmse_constant"],
                    "fold scores", ScoringError)
    grouped = fold_scores.groupby(CELL, sort=True)
    table = grouped.agg(folds=("fold", "nunique"), n=("n", "sum"),
                        rmse_mean=("rmse", "mean"), rmse_std=("rmse", "std"),
                        constant_mean=("rmse_constant", "mean"),
                        constant_std=("rmse_constant", "std"))
    table["ratio_to_constant"] = table["rmse_mean"] / table["constant_mean"]
    if "rmse_terrain" in fold_scores.columns:
        table["terrain_mean"] = grouped["rmse_terrain"].mean()
        table["ratio_to_terrain_mean"] = table["rmse_mean"] / table["terrain_mean"]
    return table.reset_index()


def error_decomposition(predictions: pd.DataFrame) -> pd.DataFrame:
    """Where each fold's squared error comes from, next to the constant predictor's.

    Per (experiment, split, view, metric, fold), over the held-out POIs, with population moments
    (ddof 0) so that the identities are exact::

        mse          = bias2 + var_prediction + var_label - 2 covariance
        mse_constant = bias2_constant + var_label

    ``bias2`` is (mean prediction − mean label)², ``bias2_constant`` the same for the training
    mean (one value per fold), ``covariance`` of prediction and label, ``correlation`` their
    correlation (NaN for a constant prediction). ``excess = mse − mse_constant``: the network beats
    the mean exactly when its covariance with the labels pays for its own variance and bias,
    ``2 covariance > var_prediction + bias2 − bias2_constant``. Predictions that vary from POI to
    POI without following the labels (``covariance`` ≈ 0) only add their variance.

    >>> rows = pd.DataFrame({"experiment": "whole", "split": "random", "view": "uav",
    ...                      "metric": "m_z", "fold": 0, "label": [0.0, 1.0, 2.0, 3.0],
    ...                      "prediction": [1.5, 1.5, 1.5, 1.5], "constant": 1.0})
    >>> row = error_decomposition(rows).iloc[0]
    >>> float(row.var_label), float(row.bias2_constant), float(row.mse_constant)
    (1.25, 0.25, 1.5)
    >>> float(row.var_prediction), float(row.covariance), float(row.excess)
    (0.0, 0.0, -0.25)
    """
    require_columns(predictions, CELL + ["fold", "label", "prediction", "constant"],
                    "predictions", ScoringError)
    keys = CELL + ["fold"]

    def moments(rows: pd.DataFrame) -> pd.Series:
        y = rows["label"].to_numpy(np.float64)
        p = rows["prediction"].to_numpy(np.float64)
        c = rows["constant"].to_numpy(np.float64)
        if np.ptp(c) > 0:
            raise ScoringError(f"{rows.name}: the constant predictor varies within one fold")
        dy, dp = y - y.mean(), p - p.mean()
        var_y, var_p, cov = float(np.mean(dy**2)), float(np.mean(dp**2)), float(np.mean(dp * dy))
        corr = cov / np.sqrt(var_p * var_y) if var_p > 0 and var_y > 0 else np.nan
        return pd.Series({
            "n": len(y), "mse": float(np.mean((p - y) ** 2)),
            "mse_constant": float(np.mean((c - y) ** 2)),
            "bias2": float((p.mean() - y.mean()) ** 2),
            "bias2_constant": float(np.mean((c - y.mean()) ** 2)),
            "var_prediction": var_p, "var_label": var_y, "covariance": cov, "correlation": corr})

    table = predictions.groupby(keys, sort=True)[["label", "prediction", "constant"]] \
        .apply(moments).reset_index()
    table["n"] = table["n"].astype(int)
    table["excess"] = table["mse"] - table["mse_constant"]
    return table


def view_improvement(summary: pd.DataFrame, column: str = "rmse_mean") -> pd.DataFrame:
    """``(UGV − UAV) / UGV`` of ``column`` per (experiment, split, metric): positive when the
    aerial view has the lower error (the paper's "% better")."""
    require_columns(summary, CELL + [column], "summary", ScoringError)
    wide = summary.pivot_table(index=["experiment", "split", "metric"], columns="view",
                               values=column)
    if not {"ugv", "uav"} <= set(wide.columns):
        raise ScoringError("both views are needed to compare them")
    wide["improvement"] = (wide["ugv"] - wide["uav"]) / wide["ugv"]
    return wide.reset_index().rename_axis(columns=None)


def subset_decomposition(predictions: pd.DataFrame, experiment: str = "whole") -> pd.DataFrame:
    """RMSE of one experiment's predictions within each terrain, with the terrain's share of the
    held-out POIs, and the pooled RMSE, per (split, view, metric).

    A pooled MSE is the share-weighted mean of its subsets' MSEs (same model, same
    normalisation), so the pooled RMSE always lies between the smallest and the largest subset
    RMSE; ``pooled_check`` recomputes it from the subsets.
    """
    require_columns(predictions, CELL + ["terrain", "label", "prediction"],
                    "predictions", ScoringError)
    rows = predictions[predictions["experiment"] == experiment]
    if rows.empty:
        raise ScoringError(f"no predictions of the experiment {experiment!r}")
    rows = rows.assign(se=(rows["prediction"] - rows["label"]) ** 2)
    keys = ["split", "view", "metric"]
    per_terrain = rows.groupby(keys + ["terrain"]).agg(n=("se", "size"), mse=("se", "mean"))
    per_terrain["share"] = per_terrain["n"] / per_terrain.groupby(level=keys)["n"].transform("sum")
    per_terrain["rmse"] = np.sqrt(per_terrain["mse"])
    pooled = rows.groupby(keys)["se"].mean().pipe(np.sqrt).rename("pooled_rmse")
    check = (per_terrain["share"] * per_terrain["mse"]).groupby(level=keys).sum().pipe(np.sqrt)
    out = per_terrain.reset_index().merge(pooled.reset_index(), on=keys)
    out = out.merge(check.rename("pooled_check").reset_index(), on=keys)
    return out.drop(columns="mse")


def spatial_blocks(pois: pd.DataFrame, block_m: float) -> pd.Series:
    """Block label per POI id: the session and the ``block_m`` grid cell of its position."""
    require_columns(pois, ["poi_id", "session", "x", "y"], "pois", ScoringError)
    if not block_m > 0:
        raise ScoringError(f"block_m must be > 0, got {block_m!r}")
    cx = np.floor(pois["x"].to_numpy() / block_m).astype(np.int64)
    cy = np.floor(pois["y"].to_numpy() / block_m).astype(np.int64)
    labels = [f"{s}/{i}/{j}" for s, i, j in zip(pois["session"], cx, cy)]
    return pd.Series(labels, index=pois["poi_id"].to_numpy(), name="block")


def paired_errors(predictions: pd.DataFrame, experiment: str, split: str,
                  metric: str) -> pd.DataFrame:
    """Squared errors of both views per held-out POI: columns ``ugv``, ``uav``, index poi_id."""
    rows = predictions[(predictions["experiment"] == experiment) & (predictions["split"] == split)
                       & (predictions["metric"] == metric)]
    rows = rows.assign(se=(rows["prediction"] - rows["label"]) ** 2)
    wide = rows.pivot_table(index="poi_id", columns="view", values="se", aggfunc="mean")
    if not {"ugv", "uav"} <= set(wide.columns):
        raise ScoringError(f"{experiment}/{split}/{metric}: both views are needed")
    unpaired = wide[["ugv", "uav"]].isna().any(axis=1)
    if unpaired.any():
        raise ScoringError(f"{experiment}/{split}/{metric}: {int(unpaired.sum())} POIs are "
                           "scored from one view only")
    return wide[["ugv", "uav"]]


def constant_errors(predictions: pd.DataFrame, experiment: str, split: str, metric: str,
                    view: str) -> pd.DataFrame:
    """Squared errors per held-out POI of the training-mean predictor and of the network of one
    view: columns ``constant``, ``network``, index poi_id (for :func:`block_bootstrap_improvement`
    with ``columns=("constant", "network")``: the network's skill over the mean)."""
    require_columns(predictions, ["constant"], "predictions", ScoringError)
    rows = predictions[(predictions["experiment"] == experiment) & (predictions["split"] == split)
                       & (predictions["metric"] == metric) & (predictions["view"] == view)]
    if rows.empty:
        raise ScoringError(f"{experiment}/{split}/{metric}/{view}: no predictions")
    errors = pd.DataFrame({"constant": (rows["constant"] - rows["label"]).to_numpy() ** 2,
                           "network": (rows["prediction"] - rows["label"]).to_numpy() ** 2},
                          index=rows["poi_id"].to_numpy())
    return errors.groupby(level=0).mean()


def block_bootstrap_improvement(errors: pd.DataFrame, blocks: pd.Series, n_boot: int,
                                rng: np.random.Generator, level: float = 0.95,
                                columns: tuple[str, str] = ("ugv", "uav")) -> dict[str, float]:
    """Paired block bootstrap of ``(RMSE_ref − RMSE_cand) / RMSE_ref``, POIs pooled over folds.

    ``errors``: squared errors per POI, one column per predictor (:func:`paired_errors`: UGV
    against UAV; :func:`constant_errors`: the mean against the network); ``columns``: (reference,
    candidate); ``blocks``: block label per POI (:func:`spatial_blocks`). Whole blocks are
    resampled with replacement, both predictors together, so the interval respects that
    neighbouring patches overlap and that the errors are paired. Returns ``rmse_<column>`` of
    both, the point estimate, the percentile interval and ``share_not_better``: the share of
    resamples in which the candidate is not better (a one-sided bootstrap p-value).
    """
    reference, candidate = columns
    require_columns(errors, list(columns), "errors", ScoringError)
    if n_boot < 100:
        raise ScoringError(f"n_boot must be ≥ 100, got {n_boot}")
    missing = errors.index.difference(blocks.index)
    if len(missing):
        raise ScoringError(f"{len(missing)} POIs have no block, e.g. {list(missing[:3])}")
    codes, uniques = pd.factorize(blocks.loc[errors.index].to_numpy())
    n_blocks = len(uniques)
    count = np.bincount(codes, minlength=n_blocks).astype(np.float64)
    sse = {v: np.bincount(codes, weights=errors[v].to_numpy(), minlength=n_blocks)
           for v in columns}
    draws = rng.integers(n_blocks, size=(n_boot, n_blocks))
    weights = np.stack([np.bincount(d, minlength=n_blocks) for d in draws]).astype(np.float64)
    n = weights @ count
    ref, cand = (np.sqrt(weights @ sse[v] / n) for v in columns)
    boot = (ref - cand) / ref
    r_ref, r_cand = (rmse_from_sse(sse[v], count) for v in columns)
    alpha = (1.0 - level) / 2.0
    low, high = np.quantile(boot, [alpha, 1.0 - alpha])
    return {f"rmse_{reference}": r_ref, f"rmse_{candidate}": r_cand,
            "improvement": (r_ref - r_cand) / r_ref,
            "ci_low": float(low), "ci_high": float(high), "level": level,
            "share_not_better": float(np.mean(boot <= 0.0)), "blocks": n_blocks,
            "pois": int(count.sum()), "n_boot": n_boot}


def rmse_from_sse(sse: np.ndarray, count: np.ndarray) -> float:
    return float(np.sqrt(np.sum(sse) / np.sum(count)))


def bootstrap_whole_row(predictions: pd.DataFrame, blocks: pd.Series, splits: Sequence[str],
                        n_boot: int, rng: np.random.Generator,
                        level: float = 0.95) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Both block-bootstrap tables of the Whole row, drawn from one ``rng`` in a fixed order.

    Returns ``(improvement, skill)``: per split and metric, UAV against UGV
    (:func:`paired_errors`); then per split, view and metric, the network against the training
    mean (:func:`constant_errors`), its ``improvement`` renamed ``skill``. The metrics are those
    the predictions hold.
    """
    metrics = ordered_metrics(predictions["metric"])
    improvement = pd.DataFrame([
        {"split": split, "metric": metric, **block_bootstrap_improvement(
            paired_errors(predictions, "whole", split, metric), blocks, n_boot, rng, level)}
        for split in splits for metric in metrics])
    skill = pd.DataFrame([
        {"split": split, "view": view, "metric": metric, **block_bootstrap_improvement(
            constant_errors(predictions, "whole", split, metric, view), blocks, n_boot, rng,
            level, columns=("constant", "network"))}
        for split in splits for view in VIEWS for metric in metrics])
    return improvement, skill.rename(columns={"improvement": "skill"})


def bootstrap_terrain_rows(predictions: pd.DataFrame, blocks: pd.Series, splits: Sequence[str],
                           n_boot: int, rng: np.random.Generator,
                           level: float = 0.95) -> pd.DataFrame:
    """UAV against UGV (:func:`paired_errors`) on every terrain row of ``predictions`` (each
    experiment other than ``whole``) and split of ``splits`` that has it, per metric: the paired
    block bootstrap of :func:`block_bootstrap_improvement`, drawn from ``rng`` in a fixed order
    (rows sorted by name). Columns ``split, experiment, metric`` and the bootstrap's numbers."""
    present = predictions[predictions["experiment"] != "whole"][["split", "experiment"]]
    metrics = ordered_metrics(predictions["metric"])
    rows = []
    for split in splits:
        for experiment in sorted(present.loc[present["split"] == split, "experiment"].unique()):
            for metric in metrics:
                errors = paired_errors(predictions, experiment, split, metric)
                rows.append({"split": split, "experiment": experiment, "metric": metric,
                             **block_bootstrap_improvement(errors, blocks, n_boot, rng, level)})
    return pd.DataFrame(rows)


def whole_row_decomposition(predictions: pd.DataFrame) -> pd.DataFrame:
    """Fold means of :func:`error_decomposition` for the Whole row's networks and, once (it is
    the same for both views), its terrain-mean predictor; ``bias2_excess`` and ``two_cov`` added.
    Index: split, metric, predictor (``ResNet18`` | ``terrain mean``), view (``either`` for the
    terrain mean)."""
    whole = predictions[predictions["experiment"] == "whole"]
    by_terrain = whole[whole["view"] == "uav"]
    table = pd.concat([
        error_decomposition(whole).assign(predictor="ResNet18"),
        error_decomposition(by_terrain.assign(prediction=by_terrain["terrain_mean"]))
        .assign(predictor="terrain mean", view="either")], ignore_index=True)
    table["bias2_excess"] = table["bias2"] - table["bias2_constant"]
    table["two_cov"] = 2.0 * table["covariance"]
    parts = ["excess", "bias2_excess", "var_prediction", "two_cov", "correlation"]
    return table.groupby(["split", "metric", "predictor", "view"])[parts].mean()
