"""The linear probe: patch statistics against hand-computed values, ridge against exact cases."""

from __future__ import annotations

import itertools

import numpy as np
import pandas as pd
import pytest

from uavterrain.learn.probe import (
    FEATURES,
    ProbeError,
    one_hot,
    patch_statistics,
    probe_over_fold_draws,
    ratio_to_constant,
    recognise_terrain,
    ridge_rmse,
    share_all_below,
)


def test_statistics_of_flat_and_ramp_patches() -> None:
    flat = np.full((1, 8, 8, 3), 51, dtype=np.uint8)          # 0.2 everywhere
    ramp = np.zeros((1, 8, 8, 3), dtype=np.uint8)
    ramp[0] = (np.arange(8) * 10)[None, :, None]               # +10/255 per column
    stats = dict(zip(FEATURES, patch_statistics(np.concatenate([flat, ramp])).T))
    assert stats["r_mean"][0] == pytest.approx(0.2, rel=1e-6)
    assert stats["r_std"][0] == pytest.approx(0.0, abs=1e-6)
    assert stats["grad_mean"][0] == 0.0 and stats["laplace_mean"][0] == pytest.approx(0.0, abs=1e-6)
    # a linear ramp: constant gradient 10/255 per pixel, zero curvature
    assert stats["grad_mean"][1] == pytest.approx(10 / 255)
    assert stats["grad_std"][1] == pytest.approx(0.0, abs=1e-6)
    assert stats["laplace_mean"][1] == pytest.approx(0.0, abs=1e-6)
    assert stats["p50"][1] == pytest.approx(np.median(np.arange(8) * 10) / 255)


def test_laplacian_does_not_mix_neighbouring_patches() -> None:
    dark = np.zeros((1, 6, 6, 3), dtype=np.uint8)
    bright = np.full((1, 6, 6, 3), 255, dtype=np.uint8)
    stats = patch_statistics(np.concatenate([dark, bright, dark]))
    assert np.all(stats[:, FEATURES.index("laplace_mean")] == 0.0)


def test_ridge_recovers_a_linear_label_and_not_noise() -> None:
    rng = np.random.default_rng(0)
    x = rng.normal(size=(300, 3))
    folds = np.array_split(rng.permutation(300), 5)
    exact = ridge_rmse(x, 2.0 * x[:, 0] - x[:, 2], folds, alpha=1e-8)
    assert all(probe < 1e-6 < constant for probe, constant in exact)
    noise = ridge_rmse(x, rng.normal(size=300), folds)
    ratio = np.mean([p for p, _ in noise]) / np.mean([c for _, c in noise])
    assert 0.97 < ratio < 1.1  # nothing to learn: no better than the mean


def test_bad_shapes_refused() -> None:
    with pytest.raises(ProbeError, match="\\(N, P, P, 3\\)"):
        patch_statistics(np.zeros((4, 8, 8), dtype=np.uint8))
    with pytest.raises(ProbeError, match="3 feature rows for 2 labels"):
        ridge_rmse(np.zeros((3, 2)), np.zeros(2), [np.array([0])])
    assert one_hot(["a", "b", "a"]).tolist() == [[1, 0], [0, 1], [1, 0]]


def test_recogniser_of_separable_terrains_scores_as_the_terrain_mean() -> None:
    rng = np.random.default_rng(1)
    terrains = np.repeat(["gravel", "moss", "quarry"], 60)
    centre = {"gravel": (0.0, 0.0), "moss": (8.0, 0.0), "quarry": (0.0, 8.0)}
    x = np.array([centre[t] for t in terrains]) + rng.normal(scale=0.3, size=(180, 2))
    labels = rng.gamma(2.0, size=180) + (terrains == "moss")
    folds = np.array_split(rng.permutation(180), 4)
    scores = recognise_terrain(x, terrains, labels, folds, l2=1e-6)
    for (rmse, constant, accuracy), held in zip(scores, folds):
        train = np.setdiff1d(np.arange(180), held)
        y = (labels - labels[train].min()) / np.ptp(labels[train])
        # the terrain-mean predictor, computed apart: the training mean of each held-out terrain
        by_terrain = pd.Series(y[train]).groupby(terrains[train]).mean()
        expected = np.sqrt(np.mean((by_terrain[terrains[held]].to_numpy() - y[held]) ** 2))
        assert accuracy == 1.0
        assert rmse == pytest.approx(expected, rel=1e-3)
        assert constant == pytest.approx(np.sqrt(np.mean((y[train].mean() - y[held]) ** 2)))


def test_recogniser_of_noise_is_at_chance() -> None:
    rng = np.random.default_rng(2)
    terrains = rng.choice(["a", "b", "c", "d"], size=400)
    folds = np.array_split(rng.permutation(400), 5)
    scores = recognise_terrain(rng.normal(size=(400, 3)), terrains, rng.normal(size=400), folds)
    assert 0.15 < np.mean([a for _, _, a in scores]) < 0.40


def _draw_case(rng: np.random.Generator, n: int = 150) -> tuple[pd.DataFrame, np.ndarray]:
    ids = [f"p{i:03d}" for i in range(n)]
    x = rng.normal(size=(n, 2))
    labels = pd.DataFrame({"m_z": x[:, 0] + 0.5 * rng.normal(size=n),
                           "m_p": rng.normal(size=n)}, index=pd.Index(ids, name="poi_id"))
    return labels, x


def test_fold_draws_score_each_draw_as_ridge_does_and_skip_unfolded_pois() -> None:
    rng = np.random.default_rng(3)
    labels, x = _draw_case(rng)
    ids = labels.index.to_numpy()
    order = rng.permutation(len(ids))[:-1]  # the last POI of the shuffle is in no fold
    left_out = ids[np.setdiff1d(np.arange(len(ids)), order)]
    draw = [list(ids[part]) for part in np.array_split(order, 5)]
    table = probe_over_fold_draws({"x": x}, labels, [draw])
    # the same folds given to the probe directly, on the kept rows only
    kept = np.concatenate(np.array_split(order, 5))
    bounds = np.cumsum([0] + [len(p) for p in draw])
    held = [np.arange(a, b) for a, b in itertools.pairwise(bounds)]
    direct = ratio_to_constant(x[kept], labels["m_z"].to_numpy()[kept], held)
    assert table.set_index("metric").loc["m_z", "ratio_to_constant"] == pytest.approx(direct)
    assert table.set_index("metric").loc["m_z", "ratio_to_constant"] < 0.6  # m_z follows x
    assert table.set_index("metric").loc["m_p", "ratio_to_constant"] > 0.97  # m_p is noise
    # a POI in no fold is neither trained on nor scored: an absurd label there changes nothing
    wild = labels.copy()
    wild.loc[left_out, :] = 1e6
    again = probe_over_fold_draws({"x": x}, wild, [draw])
    assert np.allclose(again["ratio_to_constant"], table["ratio_to_constant"])


def test_fold_draws_refuse_unknown_pois_and_missing_terrains() -> None:
    labels, x = _draw_case(np.random.default_rng(4), n=20)
    with pytest.raises(ProbeError, match="draw 1 holds POIs without labels"):
        ids = list(labels.index)
        probe_over_fold_draws({"x": x}, labels, [[ids[:10], ids[10:]], [["nowhere"]]])
    with pytest.raises(ProbeError, match="one terrain per POI"):
        probe_over_fold_draws({}, labels, [[list(labels.index)]], recognise={"x": x})
    with pytest.raises(ProbeError, match="has 3 rows for 20 POIs"):
        probe_over_fold_draws({"x": x[:3]}, labels, [])


def test_criterion_share_needs_every_cell_of_a_draw_below_one() -> None:
    rows = pd.DataFrame({"input": "probe", "draw": np.repeat([0, 1, 2], 4),
                         "view": ["uav", "uav", "ugv", "ugv"] * 3,
                         "metric": ["m_z", "m_p"] * 6,
                         "ratio_to_constant": [0.9, 0.8, 0.99, 0.7,     # all below
                                               0.9, 0.8, 1.00, 0.7,     # one cell at 1
                                               0.5, 0.5, 0.5, 0.5]})
    assert float(share_all_below(rows)["probe"]) == pytest.approx(2 / 3)
