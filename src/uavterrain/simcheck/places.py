"""Is a label a property of the place, or luck? (reads ``data/pois.parquet`` and labels only)

The image of a metre of ground is the same on every pass over it, so a label that changes between
two passes over that metre cannot be predicted from the image: whatever part of it differs is
noise to any learner. Two measures, per site (``terrain``), say how much of a label is the place:

* **place agreement**: pairs of POIs of one session, from *different* straight runs, at most
  ``max_distance_m`` apart horizontally; the Spearman rank correlation of the label between the
  two members of each pair. High means a second pass over the ground repeats the first.
* **lag autocorrelation**: pairs of POIs of one run whose distances along the path ``s_m`` differ
  by ``lag_m`` ± ``tolerance_m``; the Pearson correlation of the label between the pair members.
  Above zero means the label varies slowly enough along the ground to be a field at all.

Each unordered pair is counted once. The label tables drop POIs whose windows failed a check;
pass only the labelled POIs (``pois[pois["poi_id"].isin(labels["poi_id"])]``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd
from scipy.spatial import cKDTree
from scipy.stats import spearmanr

from uavterrain.core.contracts import require_columns
from uavterrain.simcheck.errors import SimCheckError

__all__ = ["PlacesError", "cross_run_pairs", "lag_autocorrelation", "lag_pairs",
           "place_agreement", "places_summary"]

_PAIR_COLUMNS = ["poi_a", "poi_b", "session", "terrain"]


class PlacesError(SimCheckError, ValueError):
    """POIs or labels lack columns, POIs lack labels, or a distance is not positive."""



def _positive(**distances: float) -> None:
    for name, value in distances.items():
        if not np.isfinite(value) or value <= 0:
            raise PlacesError(f"{name} must be a positive distance in metres, got {value!r}")


def cross_run_pairs(pois: pd.DataFrame, max_distance_m: float = 1.0) -> pd.DataFrame:
    """Pairs of POIs of one session from different runs at most ``max_distance_m`` (m) apart.

    ``pois``: ``poi_id, session, terrain, x, y, run`` (x, y ENU metres). Returns one row per
    unordered pair, columns ``poi_a, poi_b, session, terrain, distance_m`` (horizontal, m);
    ``poi_a`` is the earlier of the two in ``pois``' order.

    >>> pois = pd.DataFrame({"poi_id": ["a", "b", "c", "d"], "session": "s",
    ...                      "terrain": "gravel", "x": [0.0, 0.3, 0.0, 5.0],
    ...                      "y": [0.0, 0.4, 0.5, 0.0], "run": [0, 1, 0, 1]})
    >>> pairs = cross_run_pairs(pois)  # a–c share run 0, d is far from all
    >>> pairs[["poi_a", "poi_b", "distance_m"]].round(3).values.tolist()
    [['a', 'b', 0.5], ['b', 'c', 0.316]]
    """
    require_columns(pois, ["poi_id", "session", "terrain", "x", "y", "run"], "pois", PlacesError)
    _positive(max_distance_m=max_distance_m)
    parts = []
    for (session, terrain), group in pois.groupby(["session", "terrain"], sort=True):
        xy = group[["x", "y"]].to_numpy(np.float64)
        ij = cKDTree(xy).query_pairs(max_distance_m, output_type="ndarray")  # i < j, once each
        ij = ij[np.lexsort((ij[:, 1], ij[:, 0]))] if len(ij) else np.empty((0, 2), np.intp)
        run = group["run"].to_numpy()
        ij = ij[run[ij[:, 0]] != run[ij[:, 1]]]
        ids = group["poi_id"].to_numpy()
        parts.append(pd.DataFrame({
            "poi_a": ids[ij[:, 0]], "poi_b": ids[ij[:, 1]], "session": session,
            "terrain": terrain,
            "distance_m": np.hypot(*(xy[ij[:, 0]] - xy[ij[:, 1]]).T)}))
    if not parts:
        return pd.DataFrame(columns=[*_PAIR_COLUMNS, "distance_m"])
    return pd.concat(parts, ignore_index=True)


def lag_pairs(pois: pd.DataFrame, lag_m: float = 3.0, tolerance_m: float = 0.5) -> pd.DataFrame:
    """Pairs of POIs of one session and run whose ``s_m`` differ by ``lag_m`` ± ``tolerance_m``.

    ``pois``: ``poi_id, session, terrain, run, s_m`` (m along the path). The tolerance is closed
    at both ends and must be below ``lag_m`` (so no POI pairs with itself); with POIs every metre
    the default ±0.5 m takes the POI three steps on and, for jittered spacing, its neighbours
    within half a step. Every POI may pair with several later ones; each pair appears once, with
    ``poi_a`` the earlier along the path. Columns ``poi_a, poi_b, session, terrain, run, lag_m``
    (``lag_m``: the pair's actual separation, m).
    """
    require_columns(pois, ["poi_id", "session", "terrain", "run", "s_m"], "pois", PlacesError)
    _positive(lag_m=lag_m)
    if not np.isfinite(tolerance_m) or not 0 <= tolerance_m < lag_m:
        raise PlacesError(f"tolerance_m must be in [0, lag_m={lag_m!r}), got {tolerance_m!r}")
    parts = []
    for (session, terrain, run), group in pois.groupby(["session", "terrain", "run"], sort=True):
        group = group.sort_values("s_m", kind="stable")
        s = group["s_m"].to_numpy(np.float64)
        lo = np.searchsorted(s, s + (lag_m - tolerance_m), side="left")
        hi = np.searchsorted(s, s + (lag_m + tolerance_m), side="right")
        count = hi - lo
        i = np.repeat(np.arange(len(s)), count)
        j = np.repeat(lo, count) + (np.arange(count.sum()) - np.repeat(np.cumsum(count) - count,
                                                                         count))
        ids = group["poi_id"].to_numpy()
        parts.append(pd.DataFrame({"poi_a": ids[i], "poi_b": ids[j], "session": session,
                                   "terrain": terrain, "run": run, "lag_m": s[j] - s[i]}))
    if not parts:
        return pd.DataFrame(columns=[*_PAIR_COLUMNS, "run", "lag_m"])
    return pd.concat(parts, ignore_index=True)


def _pair_values(pairs: pd.DataFrame, pois: pd.DataFrame, labels: pd.DataFrame,
                 metric: str) -> tuple[np.ndarray, np.ndarray]:
    """Label ``metric`` of the members a (P,) and b (P,) of each pair; every POI needs one."""
    require_columns(labels, ["poi_id", metric], "labels", PlacesError)
    value = labels.drop_duplicates("poi_id").set_index("poi_id")[metric].astype(np.float64)
    value = value[np.isfinite(value.to_numpy())]
    unlabelled = pois.loc[~pois["poi_id"].isin(value.index), "poi_id"].tolist()
    if unlabelled:
        raise PlacesError(f"{len(unlabelled)} POIs have no finite {metric} label: "
                          f"{unlabelled[:10]}{' …' if len(unlabelled) > 10 else ''}")
    return (value.loc[pairs["poi_a"]].to_numpy(), value.loc[pairs["poi_b"]].to_numpy())


def _correlation(a: np.ndarray, b: np.ndarray, rank: bool) -> float:
    """Spearman (``rank``) or Pearson correlation; NaN below 3 pairs or for constant values."""
    if len(a) < 3 or np.ptp(a) == 0 or np.ptp(b) == 0:
        return float("nan")
    return float(spearmanr(a, b)[0]) if rank else float(np.corrcoef(a, b)[0, 1])


def _per_terrain(pois: pd.DataFrame, pairs: pd.DataFrame, a: np.ndarray, b: np.ndarray,
                 rank: bool, name: str) -> pd.DataFrame:
    rows = []
    for terrain in sorted(pois["terrain"].unique()):
        keep = (pairs["terrain"] == terrain).to_numpy()
        rows.append({"terrain": terrain, "pairs": int(keep.sum()),
                     name: _correlation(a[keep], b[keep], rank)})
    return pd.DataFrame(rows, columns=["terrain", "pairs", name])


def place_agreement(pois: pd.DataFrame, labels: pd.DataFrame, metric: str = "m_z",
                    max_distance_m: float = 1.0, min_pairs: int = 50) -> pd.DataFrame:
    """Per site, the Spearman correlation of ``metric`` over :func:`cross_run_pairs`.

    One row per terrain of ``pois``: ``terrain, pairs, spearman, enough_pairs``
    (``pairs >= min_pairs``); ``spearman`` is NaN below 3 pairs or for constant labels.
    """
    pairs = cross_run_pairs(pois, max_distance_m)
    a, b = _pair_values(pairs, pois, labels, metric)
    out = _per_terrain(pois, pairs, a, b, rank=True, name="spearman")
    out["enough_pairs"] = out["pairs"] >= min_pairs
    return out


def lag_autocorrelation(pois: pd.DataFrame, labels: pd.DataFrame, metric: str = "m_z",
                        lag_m: float = 3.0, tolerance_m: float = 0.5) -> pd.DataFrame:
    """Per site, the Pearson correlation of ``metric`` over :func:`lag_pairs`.

    One row per terrain of ``pois``: ``terrain, pairs, pearson`` (NaN below 3 pairs or for
    constant labels).
    """
    pairs = lag_pairs(pois, lag_m, tolerance_m)
    a, b = _pair_values(pairs, pois, labels, metric)
    return _per_terrain(pois, pairs, a, b, rank=False, name="pearson")


def _plain(value: float) -> float | None:
    return None if not np.isfinite(value) else round(float(value), 4)


def places_summary(pois: pd.DataFrame, labels: pd.DataFrame, *, metric: str = "m_z",
                   max_distance_m: float = 1.0, lag_m: float = 3.0, tolerance_m: float = 0.5,
                   min_pairs: int = 50, min_spearman: float = 0.3, min_sites: int = 4,
                   min_autocorrelation: float = 0.15) -> dict[str, Any]:
    """Both measures per site and the verdicts, as a JSON-serialisable dict.

    ``places_agree``: Spearman ≥ ``min_spearman`` with at least ``min_pairs`` pairs on at least
    ``min_sites`` sites; ``autocorrelated``: Pearson ≥ ``min_autocorrelation`` on every site (a
    site without a Pearson fails). Numbers rounded to 4 decimals, NaN written as None.
    """
    agreement = place_agreement(pois, labels, metric, max_distance_m, min_pairs)
    lag = lag_autocorrelation(pois, labels, metric, lag_m, tolerance_m)
    table = agreement.merge(lag, on="terrain", suffixes=("", "_lag"))
    agreeing = (table["enough_pairs"] & (table["spearman"] >= min_spearman)).to_numpy()
    sites = {str(row.terrain): {"pairs": int(row.pairs), "spearman": _plain(row.spearman),
                                "enough_pairs": bool(row.enough_pairs),
                                "agrees": bool(agree), "lag_pairs": int(row.pairs_lag),
                                "pearson": _plain(row.pearson)}
             for row, agree in zip(table.itertuples(index=False), agreeing)}
    return {"metric": metric, "max_distance_m": float(max_distance_m), "lag_m": float(lag_m),
            "tolerance_m": float(tolerance_m), "min_pairs": int(min_pairs),
            "min_spearman": float(min_spearman), "min_sites": int(min_sites),
            "min_autocorrelation": float(min_autocorrelation), "sites": sites,
            "sites_agreeing": int(agreeing.sum()),
            "places_agree": bool(agreeing.sum() >= min_sites),
            "autocorrelated": bool(len(table) > 0
                                   and (table["pearson"] >= min_autocorrelation).all())}
