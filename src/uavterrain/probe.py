"""Is it the network or the images? A linear probe on plain image statistics, cross-validated on
the same folds as the network.

:func:`patch_statistics` summarises each patch by a handful of numbers a texture-aware reader
would look at first (colour means and spreads, gradient energy, Laplacian energy, brightness
percentiles); :func:`ridge_rmse` fits a ridge regression on them, optionally with the terrain as
one-hot columns, per fold. If such a probe beats the network, the network is under-trained; if
neither beats the terrain-mean predictor on held-out ground, the images carry little transferable
information about that label.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

FEATURES = ("r_mean", "g_mean", "b_mean", "r_std", "g_std", "b_std", "grad_mean", "grad_std",
            "laplace_mean", "p10", "p50", "p90")


class ProbeError(ValueError):
    """The probe's inputs do not line up."""


def patch_statistics(patches: np.ndarray, chunk: int = 512) -> np.ndarray:
    """``(N, P, P, 3)`` uint8 patches -> ``(N, 12)`` float64 statistics (:data:`FEATURES`), on
    intensities in [0, 1]; gradients and the Laplacian of the grey image, per pixel. Works
    through ``chunk`` patches at a time (a memory map is read piecewise, never whole)."""
    if patches.ndim != 4 or patches.shape[-1] != 3:
        raise ProbeError(f"patches must be (N, P, P, 3), got {patches.shape}")
    if len(patches) > chunk:
        return np.concatenate([_statistics(np.asarray(patches[i:i + chunk]))
                               for i in range(0, len(patches), chunk)])
    return _statistics(np.asarray(patches))


def _statistics(patches: np.ndarray) -> np.ndarray:
    rgb = patches.astype(np.float32) / np.float32(255.0)  # float32: twice as fast, ample here
    grey = rgb.mean(axis=-1)
    gx, gy = np.diff(grey, axis=2)[:, :-1, :], np.diff(grey, axis=1)[:, :, :-1]
    gradient = np.hypot(gx, gy)
    # the 5-point Laplacian in the image plane only (ndimage.laplace on the stack would also
    # difference neighbouring patches)
    laplace = np.abs(grey[:, :-2, 1:-1] + grey[:, 2:, 1:-1] + grey[:, 1:-1, :-2]
                     + grey[:, 1:-1, 2:] - 4.0 * grey[:, 1:-1, 1:-1])
    percentiles = np.percentile(grey.reshape(len(grey), -1), [10, 50, 90], axis=1).T
    return np.column_stack([rgb.mean(axis=(1, 2)), rgb.std(axis=(1, 2)),
                            gradient.mean(axis=(1, 2)), gradient.std(axis=(1, 2)),
                            laplace.mean(axis=(1, 2)), percentiles]).astype(np.float64)


def ridge_rmse(features: np.ndarray, labels: np.ndarray, folds: Sequence[np.ndarray],
               alpha: float = 0.01) -> list[tuple[float, float]]:
    """``[(rmse_probe, rmse_constant), ...]`` per fold of a ridge regression on standardised
    ``features`` ``(N, F)`` for ``labels`` ``(N,)``; ``folds``: index arrays of the held-out rows.
    Labels are min-max normalised on each fold's training rows (as the network's are);
    ``alpha`` is the ridge strength per training sample."""
    features, labels = np.asarray(features, float), np.asarray(labels, float)
    if len(features) != len(labels):
        raise ProbeError(f"{len(features)} feature rows for {len(labels)} labels")
    out = []
    for held in folds:
        train = np.setdiff1d(np.arange(len(labels)), held)
        low, high = labels[train].min(), labels[train].max()
        y = (labels - low) / (high - low)
        mu, sd = features[train].mean(axis=0), features[train].std(axis=0)
        z = np.column_stack([(features - mu) / np.where(sd > 0, sd, 1.0), np.ones(len(y))])
        penalty = alpha * len(train) * np.eye(z.shape[1])
        penalty[-1, -1] = 0.0  # the intercept is not shrunk
        w = np.linalg.solve(z[train].T @ z[train] + penalty, z[train].T @ y[train])
        out.append((float(np.sqrt(np.mean((z[held] @ w - y[held]) ** 2))),
                    float(np.sqrt(np.mean((y[train].mean() - y[held]) ** 2)))))
    return out


def one_hot(values: Sequence[str]) -> np.ndarray:
    """``(N, K)`` indicator columns of the distinct ``values``."""
    return pd.get_dummies(pd.Series(list(values))).to_numpy(np.float64)
