"""The honesty control: can the paint alone predict what the wheels feel?

A control run (``sim.world.relief: false``) films each site's world without any relief — no ISO
8608 roughness, no rocks, roots, logs, holes, ruts, hidden stones or pebbles, no ruggedness — and
keeps its topography, materials, vegetation and painted albedo, filmed from the robot driving it
along the same path; the proprioception is the full world's, so the labels are the full run's.
If the simulator leaked the ruggedness into the paint, the patch statistics of the control images
would predict the full world's labels within a terrain better than the patch's material
fractions do. They must not: per view, terrain and
metric, the RMSE ratio of a ridge on the 12 statistics (:data:`~uavterrain.learn.probe.FEATURES`)
over a ridge on the material fractions stays at or above ``min_ratio`` (0.98), on the spatial
folds of the ``train`` stage.

``scripts/honesty_control.py`` builds the control run and prints :func:`control_comparison`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd

from uavterrain.core.contracts import require_columns
from uavterrain.learn.probe import ridge_rmse
from uavterrain.simcheck.errors import SimCheckError

__all__ = ["CONTROL_COLUMNS", "ControlError", "control_comparison", "control_verdict"]

CONTROL_COLUMNS = ["view", "terrain", "metric", "pois", "rmse_statistics", "rmse_materials",
                   "ratio"]


class ControlError(SimCheckError, ValueError):
    """Inputs of the honesty control lack POIs, columns or folds."""


def _held_positions(ids: np.ndarray, folds: Sequence[Sequence[str]]) -> list[np.ndarray]:
    position = pd.Series(np.arange(len(ids)), index=ids)
    held = [position[position.index.isin(list(part))].to_numpy() for part in folds]
    return [h for h in held if len(h) and len(h) < len(ids)]


def control_comparison(stats: Mapping[str, pd.DataFrame], materials: pd.DataFrame,
                       labels: pd.DataFrame, pois: pd.DataFrame,
                       folds: Sequence[Sequence[str]], metrics: Sequence[str] = ("m_z", "m_omega"),
                       alpha: float = 0.01) -> pd.DataFrame:
    """Per view, terrain and metric: ridge RMSE on the statistics, on the material fractions, ratio.

    ``stats``: view → (POIs, 12) statistics indexed by ``poi_id``; ``materials``: material
    fractions indexed by ``poi_id``; ``labels`` indexed by ``poi_id``; ``pois``: ``poi_id,
    terrain`` of the POIs to use; ``folds``: held-out ``poi_id`` lists (the spatial split), each
    restricted to a terrain's POIs. RMSEs are on labels min-max normalised per training fold
    (:func:`~uavterrain.learn.probe.ridge_rmse`), averaged over folds.

    >>> rng = np.random.default_rng(0)
    >>> ids = [f"p{i}" for i in range(300)]
    >>> pois = pd.DataFrame({"poi_id": ids, "terrain": "gravel"})
    >>> m = pd.DataFrame({"frac_a": rng.random(300)}, index=ids)
    >>> y = pd.DataFrame({"m_z": 2 * m["frac_a"] + 0.1 * rng.standard_normal(300)}, index=ids)
    >>> noise = {"uav": pd.DataFrame(rng.standard_normal((300, 12)), index=ids)}
    >>> folds = [ids[:100], ids[100:200], ids[200:]]
    >>> out = control_comparison(noise, m, y, pois, folds, metrics=["m_z"])
    >>> bool(out["ratio"].iloc[0] > 3)   # noise predicts nothing that materials do
    True
    """
    require_columns(pois, ("poi_id", "terrain"), "honesty control: pois", ControlError)
    missing = [m for m in metrics if m not in labels.columns]
    if missing:
        raise ControlError(f"honesty control: labels lack {missing}")
    rows = []
    for terrain, group in pois.groupby("terrain", sort=True):
        ids = group["poi_id"].to_numpy()
        held = _held_positions(ids, folds)
        if len(held) < 2:
            raise ControlError(f"honesty control: terrain {terrain!r} has POIs in fewer than two "
                               f"folds; it cannot be cross-validated")
        for name, table in (("materials", materials), *(("stats", s) for s in stats.values())):
            lacking = np.setdiff1d(ids, table.index.to_numpy())
            if len(lacking):
                raise ControlError(f"honesty control: {len(lacking)} POIs of {terrain!r} lack "
                                   f"{name} (first {lacking[0]!r})")
        x_materials = materials.loc[ids].to_numpy(np.float64)
        for view, table in stats.items():
            x_stats = table.loc[ids].to_numpy(np.float64)
            for metric in metrics:
                y = labels.loc[ids, metric].to_numpy(np.float64)
                rmse_s = float(np.mean([r for r, _ in ridge_rmse(x_stats, y, held, alpha)]))
                rmse_m = float(np.mean([r for r, _ in ridge_rmse(x_materials, y, held, alpha)]))
                rows.append({"view": view, "terrain": terrain, "metric": metric,
                             "pois": len(ids), "rmse_statistics": rmse_s,
                             "rmse_materials": rmse_m, "ratio": rmse_s / rmse_m})
    return pd.DataFrame(rows, columns=CONTROL_COLUMNS)


def control_verdict(table: pd.DataFrame, min_ratio: float = 0.98) -> dict[str, object]:
    """Whether every cell's ratio is at least ``min_ratio``, and the cells that are not."""
    failing = table[table["ratio"] < min_ratio]
    return {"min_ratio": min_ratio, "cells": len(table), "passed": bool(failing.empty),
            "lowest_ratio": float(table["ratio"].min()),
            "failing": failing[["view", "terrain", "metric", "ratio"]].round(4).to_dict("records")}
