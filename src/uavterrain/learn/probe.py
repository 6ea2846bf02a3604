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

import itertools
from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd
from scipy import optimize, special

from uavterrain.learn.errors import LearnError

FEATURES = ("r_mean", "g_mean", "b_mean", "r_std", "g_std", "b_std", "grad_mean", "grad_std",
            "laplace_mean", "p10", "p50", "p90")
#: the fold-draw reader that sees the statistics and the true terrain: beats "terrain (true)"
#: only where the images carry something of the label beyond the terrain's name
STATISTICS_AND_TERRAIN = "statistics + terrain (true)"


class ProbeError(LearnError, ValueError):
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


def ratio_to_constant(features: np.ndarray, labels: np.ndarray, folds: Sequence[np.ndarray],
                      alpha: float = 0.01) -> float:
    """Mean over ``folds`` of the probe's RMSE over the mean of the constant's: the form in which
    Table I's cells are compared with the constant predictor (below 1: better than the mean)."""
    scores = np.array(ridge_rmse(features, labels, folds, alpha))
    return float(scores[:, 0].mean() / scores[:, 1].mean())


def recognise_terrain(features: np.ndarray, terrains: Sequence[str], labels: np.ndarray,
                      folds: Sequence[np.ndarray], l2: float = 1e-3,
                      ) -> list[tuple[float, float, float]]:
    """``[(rmse, rmse_constant, accuracy), ...]`` per fold of a terrain recogniser: a softmax
    regression on standardised ``features`` and their squares learns each POI's terrain on the
    training rows, and a held-out POI is predicted as its class probabilities times the training
    rows' mean (min-max normalised) label of each terrain. With every terrain recognised it
    scores exactly as the terrain-mean predictor; ``accuracy`` is the share of held-out rows whose
    most probable terrain is theirs. ``l2``: the penalty on the weights per training row.
    """
    rmse, constant, accuracy = _recognition_scores(features, terrains,
                                                   np.asarray(labels, float)[:, None], folds, l2)
    return [(float(r[0]), float(c[0]), float(a)) for r, c, a in zip(rmse, constant, accuracy)]


def _recognition_scores(features: np.ndarray, terrains: Sequence[str], labels: np.ndarray,
                        folds: Sequence[np.ndarray], l2: float = 1e-3,
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`recognise_terrain` for ``(N, M)`` labels, one fit per fold: ``(folds, M)`` RMSEs of
    the recogniser and of the constant, ``(folds,)`` accuracies."""
    features, labels = np.asarray(features, float), np.asarray(labels, float)
    codes, names = pd.factorize(pd.Series(list(terrains)), sort=True)
    if not len(features) == len(labels) == len(codes):
        raise ProbeError(f"{len(features)} feature rows, {len(labels)} labels and "
                         f"{len(codes)} terrains")
    rmse, constant, accuracy = [], [], []
    for held in folds:
        train = np.setdiff1d(np.arange(len(labels)), held)
        low, high = labels[train].min(axis=0), labels[train].max(axis=0)
        y = (labels - low) / (high - low)
        mu, sd = features[train].mean(axis=0), features[train].std(axis=0)
        z = (features - mu) / np.where(sd > 0, sd, 1.0)
        z = np.column_stack([z, z**2, np.ones(len(z))])
        weights = _softmax_fit(z[train], codes[train], len(names), l2)
        probability = special.softmax(z[held] @ weights, axis=1)
        means = np.array([y[train][codes[train] == k].mean(axis=0) if np.any(codes[train] == k)
                          else y[train].mean(axis=0) for k in range(len(names))])
        rmse.append(np.sqrt(np.mean((probability @ means - y[held]) ** 2, axis=0)))
        constant.append(np.sqrt(np.mean((y[train].mean(axis=0) - y[held]) ** 2, axis=0)))
        accuracy.append(np.mean(probability.argmax(axis=1) == codes[held]))
    return np.array(rmse), np.array(constant), np.array(accuracy)


def _softmax_fit(z: np.ndarray, codes: np.ndarray, classes: int, l2: float) -> np.ndarray:
    """``(F, classes)`` weights of a multinomial logistic regression fitted by L-BFGS (last column
    of ``z``: the unpenalised bias); class probabilities are ``special.softmax(z @ w, axis=1)``."""
    onehot = np.eye(classes)[codes]
    mask = np.ones((z.shape[1], classes))
    mask[-1] = 0.0

    def loss(flat: np.ndarray) -> tuple[float, np.ndarray]:
        w = flat.reshape(z.shape[1], classes)
        p = special.softmax(z @ w, axis=1)
        value = -np.mean(np.sum(onehot * np.log(p + 1e-300), axis=1)) + l2 * np.sum((w * mask)**2)
        grad = z.T @ (p - onehot) / len(z) + 2.0 * l2 * w * mask
        return float(value), grad.ravel()

    return optimize.minimize(loss, np.zeros(z.shape[1] * classes), jac=True, method="L-BFGS-B",
                             options={"maxiter": 500}).x.reshape(z.shape[1], classes)


def probe_over_fold_draws(inputs: Mapping[str, np.ndarray], labels: pd.DataFrame,
                          draws: Sequence[Sequence[Sequence[str]]], alpha: float = 0.01,
                          recognise: Mapping[str, np.ndarray] | None = None,
                          terrains: Sequence[str] | None = None) -> pd.DataFrame:
    """The probes re-run on other partitions of the same POIs: how much the draw decides.

    ``labels``: one row per POI, indexed by ``poi_id``, one column per metric; ``inputs``: name
    -> ``(N, F)`` features in the row order of ``labels``, each scored by the ridge probe;
    ``recognise``: name -> features from which :func:`recognise_terrain` learns the POI's
    ``terrains`` (rows named ``"<name> -> terrain"``, with its ``accuracy``). ``draws``:
    partitions, each a list of folds of held-out POI ids (e.g.
    :func:`uavterrain.learn.crossval.make_folds` under other seeds). A POI in no fold of a draw (a
    spatial split drops POIs at block borders) is neither trained on nor scored in that draw.
    Returns one row per (draw, input, metric): ``ratio_to_constant`` (:func:`ratio_to_constant`)
    and ``accuracy`` (NaN for the ridge probes).
    """
    recognise = dict(recognise or {})
    if recognise and (terrains is None or len(terrains) != len(labels)):
        raise ProbeError("recognising the terrain needs one terrain per POI of labels")
    position = pd.Series(np.arange(len(labels)), index=labels.index)
    for name, features in {**inputs, **recognise}.items():
        if len(features) != len(labels):
            raise ProbeError(f"input {name!r} has {len(features)} rows for {len(labels)} POIs")
    rows = []
    for number, folds in enumerate(draws):
        unknown = sorted({p for fold in folds for p in fold} - set(position.index))
        if unknown:
            raise ProbeError(f"draw {number} holds POIs without labels, e.g. {unknown[:3]}")
        kept = position[[p for fold in folds for p in fold]].to_numpy()
        bounds = np.cumsum([0] + [len(fold) for fold in folds])
        held = [np.arange(a, b) for a, b in itertools.pairwise(bounds)]
        for name, features in inputs.items():
            for metric in labels.columns:
                rows.append({"draw": number, "input": name, "metric": metric,
                             "ratio_to_constant": ratio_to_constant(
                                 np.asarray(features)[kept], labels[metric].to_numpy()[kept],
                                 held, alpha),
                             "accuracy": np.nan})
        for name, features in recognise.items():
            rmse, constant, accuracy = _recognition_scores(
                np.asarray(features)[kept], np.asarray(terrains)[kept],
                labels.to_numpy(np.float64)[kept], held)
            for j, metric in enumerate(labels.columns):
                rows.append({"draw": number, "input": f"{name} -> terrain", "metric": metric,
                             "ratio_to_constant": rmse[:, j].mean() / constant[:, j].mean(),
                             "accuracy": accuracy.mean()})
    return pd.DataFrame(rows)


def summarise_fold_draws(table: pd.DataFrame, by: Sequence[str] = ("input", "metric"),
                         ) -> pd.DataFrame:
    """Per ``by`` cell of :func:`probe_over_fold_draws` rows: the median ratio, its 10th and 90th
    percentiles and the share of draws in which it is below 1.

    >>> rows = pd.DataFrame({"input": "x", "metric": "m_z",
    ...                      "ratio_to_constant": [0.9, 1.1, 0.95, 1.2]})
    >>> row = summarise_fold_draws(rows).iloc[0]
    >>> float(row["median"]), float(row["share_below_1"])
    (1.025, 0.5)
    """
    grouped = table.groupby(list(by), sort=True)["ratio_to_constant"]
    return pd.DataFrame({
        "draws": grouped.size(), "median": grouped.median(),
        "p10": grouped.quantile(0.10), "p90": grouped.quantile(0.90),
        "share_below_1": grouped.apply(lambda r: float((r < 1.0).mean()))}).reset_index()


def share_all_below(table: pd.DataFrame, group: Sequence[str] = ("input",)) -> pd.Series:
    """Per ``group``: the share of draws in which *every* row of the draw (each metric, and each
    view when the table has several) is below the constant: the strictest form of the spatial
    criterion.

    >>> rows = pd.DataFrame({"input": "x", "draw": [0, 0, 1, 1], "metric": ["a", "b"] * 2,
    ...                      "ratio_to_constant": [0.9, 0.99, 0.9, 1.01]})
    >>> float(share_all_below(rows)["x"])
    0.5
    """
    worst = table.groupby([*group, "draw"])["ratio_to_constant"].max()
    return (worst < 1.0).groupby(level=list(range(len(group)))).mean()


def share_beating(table: pd.DataFrame, reader: str, baseline: str,
                  by: Sequence[str] = ("view", "metric")) -> pd.Series:
    """Per ``by`` cell of :func:`probe_over_fold_draws` rows: the share of draws in which
    ``reader``'s ratio to the constant is below ``baseline``'s (both scored on the same folds,
    against the same constant, so the ratios compare as the RMSEs do).

    >>> rows = pd.DataFrame({"view": "uav", "metric": "m_z", "draw": [0, 0, 1, 1],
    ...                      "input": ["a", "b"] * 2, "ratio_to_constant": [0.9, 0.95, 0.9, 0.8]})
    >>> float(share_beating(rows, "a", "b").iloc[0])
    0.5
    """
    wide = table.pivot_table(index=[*by, "draw"], columns="input", values="ratio_to_constant")
    missing = [name for name in (reader, baseline) if name not in wide.columns]
    if missing:
        raise ProbeError(f"no probe rows for {missing}; inputs: {list(wide.columns)}")
    return (wide[reader] < wide[baseline]).groupby(level=list(range(len(by)))).mean()


def poi_statistics(index: pd.DataFrame, arrays: Mapping[str, np.ndarray],
                   ugv_max_distance_m: float, views_per_poi: int = 3) -> dict[str, pd.DataFrame]:
    """Per view, the :data:`FEATURES` of each POI: the mean over its first ``views_per_poi``
    stored views (the views of a POI differ little), UGV views within ``ugv_max_distance_m``
    only, as the networks see them. Index: ``poi_id``."""
    stats = {}
    for view, patches in arrays.items():
        rows = index[index["view"] == view]
        if view == "ugv":
            rows = rows[rows["distance_m"] <= ugv_max_distance_m]
        rows = rows.sort_values("row").groupby("poi_id").head(views_per_poi)
        stats[view] = pd.DataFrame(patch_statistics(patches[rows["row"].to_numpy()]),
                                   index=rows["poi_id"].to_numpy(),
                                   columns=list(FEATURES)).groupby(level=0).mean()
    return stats


def probe_on_folds(held_out: pd.DataFrame, stats: Mapping[str, pd.DataFrame],
                   labels: pd.DataFrame) -> pd.DataFrame:
    """The ridge probes on the networks' own folds, beside them.

    ``held_out``: one row per held-out POI of one network cell (columns ``split``, ``fold``,
    ``poi_id``, ``terrain``: e.g. the Whole row's UAV M_z predictions); ``stats``:
    :func:`poi_statistics`; ``labels`` indexed by ``poi_id``. Per view, split, metric and input
    (``statistics``, ``statistics + terrain``, ``terrain only``): ``ratio_to_constant``.
    """
    rows = []
    for view, table in stats.items():
        for split, split_rows in held_out.groupby("split"):
            ids = split_rows["poi_id"].to_numpy()
            position = pd.Series(np.arange(len(ids)), index=ids)
            held = [position[g["poi_id"]].to_numpy() for _, g in split_rows.groupby("fold")]
            terrain = one_hot(split_rows["terrain"])
            features = table.loc[ids].to_numpy()
            inputs = {"statistics": features,
                      "statistics + terrain": np.column_stack([features, terrain]),
                      "terrain only": terrain}
            for metric in labels.columns:
                y = labels.loc[ids, metric].to_numpy()
                for name, x in inputs.items():
                    rows.append({"view": view, "split": split, "metric": metric, "probe": name,
                                 "ratio_to_constant": ratio_to_constant(x, y, held)})
    return pd.DataFrame(rows)


def probe_fold_draws_by_view(stats: Mapping[str, pd.DataFrame], pois: pd.DataFrame,
                             labels: pd.DataFrame,
                             draws: Sequence[Sequence[Sequence[str]]]) -> pd.DataFrame:
    """:func:`probe_over_fold_draws` for each view's :func:`poi_statistics` on the paired
    ``pois`` (``poi_id``, ``terrain``): the ridge probe on the statistics, the terrain recognised
    from them, the true terrain, and the statistics beside the true terrain (what the images
    carry beyond the terrain's name); column ``view`` added."""
    paired = pois["poi_id"].tolist()
    true_terrain = one_hot(pois["terrain"])
    return pd.concat([
        probe_over_fold_draws({"statistics": stats[view].loc[paired].to_numpy(),
                               "terrain (true)": true_terrain,
                               STATISTICS_AND_TERRAIN: np.column_stack(
                                   [stats[view].loc[paired].to_numpy(), true_terrain])},
                              labels.loc[paired], draws,
                              recognise={"statistics": stats[view].loc[paired].to_numpy()},
                              terrains=pois["terrain"].to_numpy()).assign(view=view)
        for view in stats], ignore_index=True)
