"""Figures of the train stage, drawn from its tables (the notebooks only call and show them)."""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from uavterrain.core.contracts import VIEWS
from uavterrain.core.plotting import VIEW_COLORS
from uavterrain.learn.dataset import ordered_metrics
from uavterrain.learn.probe import STATISTICS_AND_TERRAIN

METRIC_LABELS = {"m_z": "$M_z$", "m_omega": "$M_\\omega$", "m_p": "$M_p$"}


def plot_fold_draws(over_draws: pd.DataFrame, network: pd.DataFrame) -> plt.Figure:
    """Per metric, each reader's RMSE / constant over the spatial fold draws, both views, with
    the networks (draw 0 only) beside them. ``network``: the spatial Whole cells (``view``,
    ``metric``, ``ratio_to_constant``). One panel per metric the draws hold."""
    metrics = ordered_metrics(over_draws["metric"])
    fig, axes = plt.subplots(1, len(metrics), figsize=(2.4 * len(metrics), 2.6), squeeze=False)
    axes = axes[0]
    readers = ["statistics", "statistics -> terrain", "terrain (true)", STATISTICS_AND_TERRAIN]
    for ax, metric in zip(axes, metrics):
        for i, reader in enumerate(readers):
            for j, view in enumerate(VIEWS):
                ratios = over_draws[(over_draws["input"] == reader)
                                    & (over_draws["metric"] == metric)
                                    & (over_draws["view"] == view)]["ratio_to_constant"]
                ax.plot(np.full(len(ratios), i + (j - 0.5) * 0.3), ratios, "o", ms=2.5,
                        alpha=0.6, color=VIEW_COLORS[view],
                        label=view.upper() if (i, metric) == (0, metrics[0]) else None)
        for j, view in enumerate(VIEWS):
            cell = network[(network["metric"] == metric) & (network["view"] == view)]
            ax.plot(len(readers) + (j - 0.5) * 0.3, float(cell["ratio_to_constant"].iloc[0]), "*",
                    ms=7, color=VIEW_COLORS[view])
        ax.axhline(1.0, color="0.3", lw=0.8, ls="--")
        ax.set_xticks(range(len(readers) + 1), ["probe", "recognised\nterrain", "true\nterrain",
                                                "probe +\ntrue terrain", "ResNet18\n(draw 0)"],
                      fontsize=6)
        ax.set_title(METRIC_LABELS.get(metric, metric), fontsize=9)
    axes[0].set_ylabel("RMSE / constant's (spatial, Whole)")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    return fig


def plot_validation_curves(history: pd.DataFrame, splits: Sequence[str]) -> plt.Figure:
    """Validation MSE per epoch and fold of the Whole rows, the kept epoch marked."""
    curves = history[history["experiment"] == "whole"]
    fig, axes = plt.subplots(1, len(splits), figsize=(3.6 * len(splits), 2.8), squeeze=False,
                             sharey=True)
    for ax, split in zip(axes[0], splits):
        for (view, fold), curve in curves[curves["split"] == split].groupby(["view", "fold"]):
            ax.plot(curve["epoch"], curve["val_loss"], "-", color=VIEW_COLORS[view], lw=0.9,
                    alpha=0.8, label=view.upper() if fold == 0 else None)
            best = curve.loc[curve["val_loss"].idxmin()]
            ax.plot(best["epoch"], best["val_loss"], "o", color=VIEW_COLORS[view], ms=3)
        ax.set_title(f"Whole, {split} split", fontsize=9)
        ax.set_xlabel("epoch")
    axes[0, 0].set_ylabel("validation MSE")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    return fig
