"""Figures 3 and 4 of the paper, from the ablations' tables (``uavterrain.core.plotting`` style)."""

from __future__ import annotations

from collections.abc import Mapping

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from uavterrain.core.plotting import VIEW_COLORS

SPLIT_STYLES = {"spatial": "-", "random": "--"}


def plot_distance(bins: pd.DataFrame, reference: pd.DataFrame, footprint: pd.DataFrame,
                  title: str, strip: tuple[np.ndarray, Mapping[float, np.ndarray]] | None = None
                  ) -> plt.Figure:
    """Left: held-out UGV RMSE per distance bin (mean ± fold std), the UAV Whole reference, and
    the number of views per bin; right: one ground pixel's footprint against distance; below,
    with ``strip`` (the UAV patch, distance -> UGV patch), one POI seen from both.

    ``bins``: :func:`~uavterrain.ablation.experiments.distance_bins` of the ``ugv`` and (drawn
    grey) ``constant`` experiments; ``reference``: per split the UAV ``rmse_mean``/``rmse_std``;
    ``footprint``: ``distance_m`` and one column per curve (m).
    """
    constant = bins[bins["experiment"] == "constant"]
    bins = bins[bins["experiment"] == "ugv"]
    fig = plt.figure(figsize=(7.2, 4.4 if strip is not None else 3.0))
    top, bottom = (fig.subfigures(2, 1, height_ratios=[3, 1.3]) if strip is not None
                   else (fig.subfigures(1, 1), None))
    ax, ax_fp = top.subplots(1, 2, gridspec_kw={"width_ratios": [3, 2]})
    for split, part in bins.groupby("split"):
        style = SPLIT_STYLES.get(str(split), "-")
        ax.errorbar(part["bin_centre_m"], part["rmse_mean"], yerr=part["rmse_std"].fillna(0),
                    color=VIEW_COLORS["ugv"], ls=style, marker="o", ms=3, capsize=2,
                    label=f"UGV, {split}")
        const = constant[constant["split"] == split]
        if len(const):
            ax.plot(const["bin_centre_m"], const["rmse_mean"], color="0.55", ls=style, lw=1,
                    label=f"constant, {split}")
        ref = reference[reference["split"] == split].iloc[0]
        ax.axhline(ref["rmse_mean"], color=VIEW_COLORS["uav"], ls=style, lw=1.2,
                   label=f"UAV Whole, {split}")
        ax.axhspan(ref["rmse_mean"] - ref["rmse_std"], ref["rmse_mean"] + ref["rmse_std"],
                   color=VIEW_COLORS["uav"], alpha=0.12, lw=0)
    first = bins[bins["split"] == bins["split"].iloc[0]]
    for centre, n in zip(first["bin_centre_m"], first["n"]):
        ax.annotate(f"{int(n)}", (centre, 0.02), xycoords=("data", "axes fraction"),
                    ha="center", fontsize=6, color="0.4")
    ax.set_xlabel("distance from the ground camera (m); views per bin at the bottom")
    ax.set_ylabel("RMSE of $M_z$ (normalised)")
    ax.set_title(title, fontsize="small")
    ax.legend(fontsize="x-small")
    for column in footprint.columns.drop("distance_m"):
        ax_fp.plot(footprint["distance_m"], 1000 * footprint[column], label=column)
    ax_fp.set_yscale("log")
    ax_fp.set_xlabel("distance (m)")
    ax_fp.set_ylabel("ground pixel footprint (mm)")
    ax_fp.legend(fontsize="x-small")
    if bottom is not None and strip is not None:
        uav, ugv = strip
        items = [("UAV", uav)] + [(f"UGV {d:.1f} m", image) for d, image in sorted(ugv.items())]
        for axis, (label, image) in zip(np.atleast_1d(bottom.subplots(1, len(items))), items):
            axis.imshow(image)
            axis.set_title(label, fontsize=6)
            axis.set_axis_off()
    return fig


def plot_blur(levels: pd.DataFrame, bins: pd.DataFrame | None, title: str) -> plt.Figure:
    """UAV RMSE against the simulated distance of its blur (mean ± fold std), with the distance
    ablation's UGV curve over it when given."""
    fig, ax = plt.subplots(figsize=(4.6, 3.0))
    for split, part in levels.groupby("split"):
        style = SPLIT_STYLES.get(str(split), "-")
        ax.errorbar(part["level_m"], part["rmse_mean"], yerr=part["rmse_std"].fillna(0),
                    color=VIEW_COLORS["uav"], ls=style, marker="s", ms=3, capsize=2,
                    label=f"UAV blurred, {split}")
    if bins is not None:
        for split, part in bins.groupby("split"):
            ax.plot(part["bin_centre_m"], part["rmse_mean"], color=VIEW_COLORS["ugv"],
                    ls=SPLIT_STYLES.get(str(split), "-"), marker="o", ms=3, alpha=0.7,
                    label=f"UGV at that distance, {split}")
    ax.set_xlabel("simulated distance d (m): blur of the ground camera's footprint at d")
    ax.set_ylabel("RMSE of $M_z$ (normalised)")
    ax.set_title(title, fontsize="small")
    ax.legend(fontsize="x-small")
    fig.tight_layout()
    return fig
