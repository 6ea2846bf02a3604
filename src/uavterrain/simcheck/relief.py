"""Does a rendered patch show the relief the wheels feel? (sim side: reads ``data/sim_truth``)

For every POI the camera-visible relief under its patch (``log_envelope_curv`` of
:func:`~uavterrain.simcheck.oracle.extract_patch_features` with ``visible_only``: the curvature of
the rendered surface along the wheel tracks, smoothed over a wheel's contact, the feature that
tracks M_z best) is regressed on the plain statistics of the patches the pipeline cut
(:func:`uavterrain.learn.probe.patch_statistics`, averaged over up to three of the POI's views), per
view, per UGV distance bin and per terrain, with the oracle's blocked folds and nested ridge. The
cross-validated share of its variance the images explain says whether the renderer lets the
relief through to the pixels at all; its correlation with M_z says how much that would matter.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from uavterrain.learn.probe import patch_statistics
from uavterrain.simcheck.oracle import RIDGE_ALPHAS, assign_block_folds, cross_validated_rmse

RELIEF_FEATURE = "log_envelope_curv"
#: UGV views binned by distance from the camera (m): Table I's cut and beyond
UGV_BINS_M = ((0.0, 5.0), (5.0, 10.0))
VIEWS_PER_POI = 3


def explained_share(x: np.ndarray, y: np.ndarray, fold: np.ndarray,
                    alphas: tuple[float, ...] = RIDGE_ALPHAS) -> float:
    """Out-of-fold R² of a nested ridge of ``y`` (N,) on ``x`` (N, F): 1 − (RMSE / RMSE of the
    training mean)²; 0 when ``x`` tells nothing, negative when it misleads.

    >>> rng = np.random.default_rng(0)
    >>> x = rng.normal(size=(200, 2)); fold = np.arange(200) % 4
    >>> round(explained_share(x, 3 * x[:, 0], fold), 2)
    1.0
    >>> explained_share(x, rng.normal(size=200), fold) < 0.05
    True
    """
    rmse, constant, _ = cross_validated_rmse(x, y, fold, alphas)
    return 1.0 - (rmse / constant) ** 2 if constant > 0 else float("nan")


def relief_visibility(patch_dir: Path, pois: pd.DataFrame, visible: pd.DataFrame,
                      labels: pd.DataFrame, folds: int = 5,
                      min_pois: int = 50) -> list[dict[str, Any]]:
    """Rows ``view, bin, terrain, pois, r2_relief_from_image, corr_relief_m_z``.

    ``patch_dir``: ``data/patches`` (index + arrays); ``pois``: session, terrain, t;
    ``visible``: visible-only patch features with ``poi_id``; ``labels``: ``m_z``.
    """
    index = pd.read_parquet(patch_dir / "index.parquet")
    table = (pois[["poi_id", "session", "terrain", "t"]]
             .merge(visible[["poi_id", RELIEF_FEATURE]], on="poi_id")
             .merge(labels[["poi_id", "m_z"]], on="poi_id"))
    selections = [("uav", "all", index[index["view"] == "uav"])]
    ugv = index[index["view"] == "ugv"]
    selections += [("ugv", f"{low:g}-{high:g} m",
                    ugv[(ugv["distance_m"] > low) & (ugv["distance_m"] <= high)])
                   for low, high in UGV_BINS_M]
    rows = []
    for view, label, views in selections:
        if views.empty:
            continue
        array = np.load(patch_dir / f"{view}.npy", mmap_mode="r")
        # up to three views per POI (they differ little), read in row order from the memory map
        order = views.sort_values("row").groupby("poi_id").head(VIEWS_PER_POI)
        stats = pd.DataFrame(patch_statistics(array[order["row"].to_numpy()]),
                             index=order["poi_id"].to_numpy()).groupby(level=0).mean()
        joined = table[table["poi_id"].isin(stats.index)]
        for terrain, subset in joined.groupby("terrain"):
            if len(subset) < min_pois:
                continue
            x = stats.loc[subset["poi_id"]].to_numpy()
            y = subset[RELIEF_FEATURE].to_numpy(np.float64)
            rows.append({"view": view, "bin": label, "terrain": terrain, "pois": len(subset),
                         "r2_relief_from_image": explained_share(
                             x, y, assign_block_folds(subset, folds)),
                         "corr_relief_m_z": float(np.corrcoef(y, subset["m_z"])[0, 1])})
    return rows
