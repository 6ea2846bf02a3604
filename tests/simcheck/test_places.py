"""sim_check's place measures: do two passes over the same ground agree, and is a label a field?"""

from __future__ import annotations

import json
from itertools import combinations

import numpy as np
import pandas as pd
import pytest

from uavterrain.simcheck.errors import SimCheckError
from uavterrain.simcheck.places import (
    PlacesError,
    cross_run_pairs,
    lag_autocorrelation,
    lag_pairs,
    place_agreement,
    places_summary,
)


def _site(session: str, terrain: str, n: int) -> pd.DataFrame:
    """Three runs, POIs every metre: two parallel along x 0.5 m apart, one crossing along y."""
    k = np.arange(n, dtype=float)
    runs = [(k, np.zeros(n)), (k, np.full(n, 0.5)), (np.full(n, 10.3), k - n / 2)]
    return pd.concat([pd.DataFrame({"poi_id": [f"{session}-{run}-{i}" for i in range(n)],
                                    "session": session, "terrain": terrain, "x": x, "y": y,
                                    "run": run, "s_m": k})
                      for run, (x, y) in enumerate(runs)], ignore_index=True)


def _field(pois: pd.DataFrame) -> pd.DataFrame:
    """A label that is the place: sinusoids of 8 m wavelength in x and y."""
    x, y = pois["x"].to_numpy(), pois["y"].to_numpy()
    return pd.DataFrame({"poi_id": pois["poi_id"],
                         "m_z": np.sin(2 * np.pi * x / 8) + 0.5 * np.cos(2 * np.pi * y / 8)})


def _brute_cross_pairs(pois: pd.DataFrame, r: float) -> dict[frozenset, float]:
    out = {}
    for a, b in combinations(pois.itertuples(index=False), 2):
        d = np.hypot(a.x - b.x, a.y - b.y)
        if a.session == b.session and a.run != b.run and d <= r:
            out[frozenset((a.poi_id, b.poi_id))] = d
    return out


def test_a_label_of_the_place_agrees_across_runs() -> None:
    pois = _site("s", "gravel", 100)
    row = place_agreement(pois, _field(pois)).iloc[0]
    assert row["terrain"] == "gravel" and row["enough_pairs"]
    assert row["pairs"] >= 100 and row["spearman"] > 0.9


def test_a_label_of_luck_does_not_agree_across_runs() -> None:
    pois = _site("s", "gravel", 200)
    labels = pd.DataFrame({"poi_id": pois["poi_id"],
                           "m_z": np.random.default_rng(3).normal(size=len(pois))})
    row = place_agreement(pois, labels).iloc[0]
    assert row["enough_pairs"] and abs(row["spearman"]) < 0.2


def test_spearman_is_that_of_the_brute_force_pairs() -> None:
    from scipy.stats import spearmanr

    pois = _site("s", "gravel", 60)
    labels = _field(pois)
    labels["m_z"] += np.random.default_rng(7).normal(0, 0.3, len(labels))
    value = labels.set_index("poi_id")["m_z"]
    order = {poi: i for i, poi in enumerate(pois["poi_id"])}
    a, b = zip(*[sorted(p, key=order.get) for p in _brute_cross_pairs(pois, 1.0)])
    got = place_agreement(pois, labels).iloc[0]
    assert got["pairs"] == len(a)
    assert got["spearman"] == pytest.approx(spearmanr(value.loc[list(a)], value.loc[list(b)])[0])


@pytest.mark.parametrize("lag", [1, 2, 3])
def test_lag_autocorrelation_of_an_ar1_sequence_is_phi_to_the_lag(lag: int) -> None:
    phi, runs, n = 0.8, 20, 200
    rng = np.random.default_rng(11)
    tables, values = [], []
    for run in range(runs):
        z = np.empty(n)
        z[0] = rng.normal() / np.sqrt(1 - phi**2)  # stationary start
        for i in range(1, n):
            z[i] = phi * z[i - 1] + rng.normal()
        tables.append(pd.DataFrame({"poi_id": [f"s-{run}-{i}" for i in range(n)], "session": "s",
                                    "terrain": "quarry", "run": run,
                                    "s_m": np.arange(n, dtype=float)}))
        values.append(z)
    pois = pd.concat(tables, ignore_index=True)
    labels = pd.DataFrame({"poi_id": pois["poi_id"], "m_z": np.concatenate(values)})
    row = lag_autocorrelation(pois, labels, lag_m=float(lag)).iloc[0]
    assert row["pairs"] == runs * (n - lag)
    assert abs(row["pearson"] - phi**lag) < 0.05


def test_cross_run_pairs_match_brute_force() -> None:
    rng = np.random.default_rng(5)
    n = 150
    pois = pd.DataFrame({"poi_id": [f"p{i}" for i in range(n)],
                         "session": rng.choice(["a", "b"], n), "terrain": "trails",
                         "x": rng.uniform(0, 6, n), "y": rng.uniform(0, 6, n),
                         "run": rng.integers(0, 3, n)})
    pairs = cross_run_pairs(pois, 0.8)
    truth = _brute_cross_pairs(pois, 0.8)
    keys = [frozenset(p) for p in zip(pairs["poi_a"], pairs["poi_b"])]
    assert len(keys) == len(set(keys)) == len(truth)  # each unordered pair once
    assert set(keys) == set(truth)
    np.testing.assert_allclose(pairs["distance_m"], [truth[k] for k in keys], rtol=1e-12)
    by_id = pois.set_index("poi_id")
    assert (by_id.loc[pairs["poi_a"], "session"].to_numpy() == pairs["session"]).all()
    assert (by_id.loc[pairs["poi_b"], "session"].to_numpy() == pairs["session"]).all()
    assert (by_id.loc[pairs["poi_a"], "run"].to_numpy()
            != by_id.loc[pairs["poi_b"], "run"].to_numpy()).all()


def test_cross_run_pairs_hand_made() -> None:
    pois = pd.DataFrame({"poi_id": ["a", "b", "c", "d", "e"],
                         "session": ["s", "s", "s", "s", "t"], "terrain": "mossy",
                         "x": [0.0, 0.3, 0.1, 0.0, 0.0], "y": [0.0, 0.7, 0.2, 2.0, 0.0],
                         "run": [0, 1, 0, 1, 1]})
    pairs = cross_run_pairs(pois)
    # a–c: same run; a–e: other session; d: 2 m away from all
    assert pairs[["poi_a", "poi_b"]].values.tolist() == [["a", "b"], ["b", "c"]]
    assert pairs["distance_m"].tolist() == [np.hypot(0.3, 0.7), np.hypot(0.2, 0.5)]
    assert list(pairs.columns) == ["poi_a", "poi_b", "session", "terrain", "distance_m"]
    assert cross_run_pairs(pois, 0.5)[["poi_a", "poi_b"]].values.tolist() == []


def test_lag_pairs_respect_the_tolerance() -> None:
    s = [0.0, 1.0, 2.4, 2.6, 3.5, 3.6, 7.0]
    ids = ["p0", "p1", "p2.4", "p2.6", "p3.5", "p3.6", "p7"]
    pois = pd.DataFrame({"poi_id": ids, "session": "s", "terrain": "vegetation", "run": 0,
                         "s_m": s})
    other = pd.DataFrame({"poi_id": ["q", "r"], "session": ["s", "u"], "terrain": "vegetation",
                          "run": [1, 0], "s_m": [3.0, 3.0]})  # 3 m from p0, other run / session
    table = pd.concat([pois, other], ignore_index=True).sample(frac=1.0, random_state=1)
    pairs = lag_pairs(table, lag_m=3.0, tolerance_m=0.5)
    got = set(zip(pairs["poi_a"], pairs["poi_b"]))
    # [2.5, 3.5] closed at both ends
    assert got == {("p0", "p2.6"), ("p0", "p3.5"), ("p1", "p3.5"), ("p1", "p3.6"),
                   ("p3.5", "p7"), ("p3.6", "p7")}
    assert len(pairs) == len(got)
    assert pairs["lag_m"].between(2.5, 3.5).all() and (pairs["run"] == 0).all()
    narrow = lag_pairs(table, lag_m=3.0, tolerance_m=0.05)
    assert set(zip(narrow["poi_a"], narrow["poi_b"])) == set()
    exact = lag_pairs(table, lag_m=2.6, tolerance_m=0.0)
    assert set(zip(exact["poi_a"], exact["poi_b"])) == {("p0", "p2.6"), ("p1", "p3.6")}


def test_lag_pairs_match_brute_force() -> None:
    rng = np.random.default_rng(2)
    s = np.sort(rng.uniform(0, 40, 60))
    pois = pd.DataFrame({"poi_id": [f"p{i}" for i in range(60)], "session": "s",
                         "terrain": "gravel", "run": 0, "s_m": s})
    pairs = lag_pairs(pois, lag_m=2.0, tolerance_m=0.3)
    truth = {(f"p{i}", f"p{j}") for i, j in combinations(range(60), 2)
             if 1.7 <= s[j] - s[i] <= 2.3}
    assert set(zip(pairs["poi_a"], pairs["poi_b"])) == truth and len(pairs) == len(truth)


def _campaign() -> tuple[pd.DataFrame, pd.DataFrame]:
    """Four sites of 100 POIs a run, and a fifth whose runs are too short for 50 pairs."""
    sites = [_site(f"s{i}", terrain, 100)
             for i, terrain in enumerate(["gravel", "quarry", "trails", "vegetation"])]
    pois = pd.concat([*sites, _site("s9", "mossy", 12)], ignore_index=True)
    return pois, _field(pois)


def test_summary_verdicts_follow_the_thresholds() -> None:
    pois, labels = _campaign()
    summary = places_summary(pois, labels)
    json.dumps(summary, allow_nan=False)
    mossy = summary["sites"]["mossy"]
    assert mossy["pairs"] < 50 and not mossy["enough_pairs"] and not mossy["agrees"]
    assert mossy["spearman"] > 0.5  # it would agree, had it the pairs
    assert summary["sites_agreeing"] == 4 and summary["places_agree"]
    assert not places_summary(pois, labels, min_sites=5)["places_agree"]
    few = mossy["pairs"]
    assert places_summary(pois, labels, min_sites=5, min_pairs=few)["places_agree"]
    assert not places_summary(pois, labels, min_spearman=0.999)["places_agree"]
    pearson = [site["pearson"] for site in summary["sites"].values()]
    # 3 m is 135° of the 8 m sinusoids: the field is anticorrelated at that lag
    assert max(pearson) < 0 and not summary["autocorrelated"]
    # the summary rounds to 4 decimals: step past the rounding
    assert places_summary(pois, labels,
                          min_autocorrelation=min(pearson) - 1e-3)["autocorrelated"]
    assert not places_summary(pois, labels,
                              min_autocorrelation=min(pearson) + 1e-3)["autocorrelated"]
    assert summary["min_sites"] == 4 and summary["min_pairs"] == 50 and summary["lag_m"] == 3.0


def test_summary_writes_nan_as_none() -> None:
    pois = _site("s", "gravel", 100)
    labels = _field(pois).assign(m_z=1.0)
    site = places_summary(pois, labels)["sites"]["gravel"]
    assert site["spearman"] is None and site["pearson"] is None
    assert not places_summary(pois, labels)["autocorrelated"]


def test_bad_input_is_named() -> None:
    pois = _site("s", "gravel", 20)
    labels = _field(pois)
    with pytest.raises(PlacesError, match="run"):
        cross_run_pairs(pois.drop(columns="run"))
    with pytest.raises(PlacesError, match="s_m"):
        lag_autocorrelation(pois.drop(columns="s_m"), labels)
    with pytest.raises(PlacesError, match="m_omega"):
        place_agreement(pois, labels, metric="m_omega")
    with pytest.raises(PlacesError, match="s-1-7"):
        place_agreement(pois, labels[labels["poi_id"] != "s-1-7"])
    with pytest.raises(PlacesError, match="s-0-3"):
        lag_autocorrelation(pois, labels.assign(m_z=np.where(labels["poi_id"] == "s-0-3",
                                                             np.nan, labels["m_z"])))
    with pytest.raises(PlacesError, match="max_distance_m"):
        cross_run_pairs(pois, 0.0)
    with pytest.raises(PlacesError, match="lag_m"):
        lag_pairs(pois, lag_m=-1.0)
    with pytest.raises(PlacesError, match="tolerance_m"):
        lag_pairs(pois, lag_m=1.0, tolerance_m=1.0)
    with pytest.raises(PlacesError) as caught:
        cross_run_pairs(pois, float("nan"))
    assert isinstance(caught.value, SimCheckError) and isinstance(caught.value, ValueError)
