"""The linear probe: patch statistics against hand-computed values, ridge against exact cases."""

from __future__ import annotations

import numpy as np
import pytest

from uavterrain.probe import FEATURES, ProbeError, one_hot, patch_statistics, ridge_rmse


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
