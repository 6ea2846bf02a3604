"""The train stage's metric file, ``results/cv/metrics.json``: its schema in one place.

``sim_check`` and the paper check read it; :data:`TRAINING_METRICS_KEYS` pins its top level and a
test pins the nesting, so a reader never meets a renamed key.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pandas as pd

from uavterrain.report.errors import ReportError

TRAINING_METRICS_KEYS = ("rmse", "improvement", "mean_improvement_whole", "bootstrap",
                         "bootstrap_rows", "skill_over_constant", "error_decomposition",
                         "fold_draws", "run")


def _number(value: Any) -> float | None:
    value = float(value)
    return None if math.isnan(value) else value


def rmse_cells(summary: pd.DataFrame) -> dict[str, Any]:
    """split -> experiment -> view -> metric -> ``rmse``, ``rmse_std``, ``constant``,
    ``terrain_mean``, ``folds`` (from :func:`uavterrain.learn.scoring.summarise_folds`)."""
    out: dict[str, Any] = {}
    for row in summary.itertuples():
        cell = out.setdefault(row.split, {}).setdefault(row.experiment, {}) \
            .setdefault(row.view, {})
        cell[row.metric] = {"rmse": float(row.rmse_mean), "rmse_std": _number(row.rmse_std),
                            "constant": float(row.constant_mean),
                            "terrain_mean": float(row.terrain_mean), "folds": int(row.folds)}
    return out


def training_metrics(summary: pd.DataFrame, improvements: pd.DataFrame,
                     intervals: pd.DataFrame, skill: pd.DataFrame,
                     decomposition: pd.DataFrame, draws: Mapping[str, Any],
                     run: Mapping[str, Any],
                     row_intervals: pd.DataFrame | None = None) -> dict[str, Any]:
    """The document of ``results/cv/metrics.json``.

    ``summary``: fold summary; ``improvements``: :func:`~uavterrain.learn.scoring.view_improvement`;
    ``intervals``, ``skill``: :func:`~uavterrain.learn.scoring.bootstrap_whole_row`;
    ``decomposition``: :func:`~uavterrain.learn.scoring.whole_row_decomposition`; ``draws``: the
    probes over fold draws (already plain numbers); ``run``: how the stage ran (seconds, images,
    device, precision); ``row_intervals``: :func:`~uavterrain.learn.scoring.bootstrap_terrain_rows`
    (UAV against UGV on each terrain row), under ``bootstrap_rows``.
    """
    interval_keys = ("ci_low", "ci_high", "share_not_better")
    resnet = decomposition.xs("ResNet18", level="predictor")
    return {
        "rmse": rmse_cells(summary),
        "improvement": {s: {e: {m: float(v) for m, v in g.set_index("metric")["improvement"]
                                .items()} for e, g in group.groupby("experiment")}
                        for s, group in improvements.groupby("split")},
        "mean_improvement_whole": {s: float(g[g["experiment"] == "whole"]["improvement"].mean())
                                   for s, g in improvements.groupby("split")},
        "bootstrap": {f"{r.split}/{r.metric}": {"improvement": float(r.improvement),
                                                **{k: float(getattr(r, k)) for k in interval_keys}}
                      for r in intervals.itertuples()},
        "bootstrap_rows": {} if row_intervals is None else {
            f"{r.split}/{r.experiment}/{r.metric}": {
                "improvement": float(r.improvement),
                **{k: float(getattr(r, k)) for k in interval_keys}}
            for r in row_intervals.itertuples()},
        "skill_over_constant": {f"{r.split}/{r.view}/{r.metric}": {
            "skill": float(r.skill), **{k: float(getattr(r, k)) for k in interval_keys}}
            for r in skill.itertuples()},
        "error_decomposition": {f"{split}/{view}/{metric}": {
            k: float(r[k]) for k in ("correlation", "excess", "var_prediction", "two_cov")}
            for (split, metric, view), r in resnet.iterrows()},
        "fold_draws": dict(draws),
        "run": dict(run),
    }


def fold_draw_metrics(draws: int, criterion_share: pd.Series, recognition: pd.DataFrame,
                      draw_summary: pd.DataFrame, beyond_terrain: pd.Series | None = None,
                      ) -> dict[str, Any]:
    """The ``fold_draws`` block: the probes over ``draws`` spatial partitions.

    ``beyond_terrain``: per (view, metric), the share of draws in which the statistics beside the
    true terrain beat the true terrain alone (:func:`uavterrain.learn.probe.share_beating`);
    written as ``share_beyond_terrain`` when given.
    """
    extra = {} if beyond_terrain is None else {"share_beyond_terrain": {
        f"{view}/{metric}": float(v) for (view, metric), v in beyond_terrain.items()}}
    return {**extra,
        "draws": int(draws),
        "share_all_six_below_constant": {name: float(v) for name, v in criterion_share.items()},
        "recognition_accuracy_median": {view: float(r["median"])
                                        for view, r in recognition.iterrows()},
        "cells": {f"{r.input}/{r.view}/{r.metric}": {
            "median": float(r.median), "p10": float(r.p10), "p90": float(r.p90),
            "share_below_1": float(r.share_below_1)} for r in draw_summary.itertuples()}}


def write_metrics(document: Mapping[str, Any], path: Path) -> Path:
    """``document`` as indented JSON (a DVC metric file), its top level checked."""
    missing = [k for k in TRAINING_METRICS_KEYS if k not in document]
    if missing:
        raise ReportError(f"metrics for {path} lack {missing}")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(document, indent=2), encoding="utf-8")
    return path
