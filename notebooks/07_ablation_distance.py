# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#       jupytext_version: 1.19.8
#   kernelspec:
#     display_name: Python (uavterrain)
#     language: python
#     name: uavterrain
# ---

# %% [markdown]
# # 07 · Distance ablation: how far ahead does the ground camera still see terrain? (Fig. 3)
#
# Paper Sec. IV-B. The ground camera looks ahead at a grazing angle, so one of its pixels covers
# more ground the farther the patch: 2.34 mm at 1 m, 14.38 cm at 10 m in the paper, against the
# drone's constant 3.66 mm. The paper trains the $M_z$ predictor on ground views up to 10 m and
# plots its error against distance; beyond about 6 m the aerial view wins.
#
# **As this companion runs it** (`uavterrain.ablation.experiments`): each of Table I's folds keeps
# its held-out POIs and label units; the fold's UGV Whole network (trained on views within 5 m)
# is trained `ablation.epochs` more at `ablation.lr` on the other folds' POIs with views up to
# `ablation.max_distance_m`, one view drawn per POI and epoch. Every held-out view within 10 m is
# then scored alone (at most `ablation.eval_views_per_bin` per 1 m bin) and binned by its distance
# to the camera. The reference line is the same fold's UAV Whole network on the same held-out
# POIs. The useful range is where the ground view's error first exceeds the aerial one's.

# %% tags=["parameters"]
from uavterrain.core.params import load_section

recompute = False  # the runner passes True (see uavterrain.core.stage)
ablation = load_section("ablation")
train = load_section("train")

# %%
from uavterrain.core.stage import require_current_or_recompute

recompute = require_current_or_recompute("ablation_distance", recompute)

# %%
import json
import time

import numpy as np
import pandas as pd
from IPython.display import display

from uavterrain.ablation import experiments as ex
from uavterrain.ablation.figures import plot_distance
from uavterrain.core import paths
from uavterrain.core.footprint import (
    ifov_ground_footprint_m,
    nadir_gsd_m,
    pinhole_ground_footprint_m,
)
from uavterrain.core.plotting import save_figure, use_style
from uavterrain.learn import crossval
from uavterrain.learn.model import select_device

use_style()
config = ex.AblationConfig.from_params(ablation)
cv_config = crossval.CrossValConfig.from_params(train["crossval"])
data = crossval.read_crossval_data(paths.data_dir())
size_px = cv_config.size_px or int(data.arrays["ugv"].shape[1])
models = paths.results_dir() / "cv" / "models"
csv_path, json_path = (paths.results_dir() / f"ablation_distance.{e}" for e in ("csv", "json"))
print(f"splits {list(config.splits)}, folds {config.folds or 'all'}, {config.epochs} epoch(s) "
      f"at lr {config.lr:g}, views up to {config.max_distance_m:g} m, {size_px} px")

# %% [markdown]
# ## Fine-tune and score, fold by fold

# %%
started = time.perf_counter()
if recompute:
    scores = ex.run_distance(data, cv_config, config, models, size_px, select_device())
else:
    scores = None
print(f"{time.perf_counter() - started:.0f} s")

# %% [markdown]
# ## RMSE by distance
# `results/ablation_distance.csv`: per split and 1 m bin, the views scored, the RMSE's mean and
# standard deviation over folds, for the fine-tuned UGV network and for the constant predictor
# (the fold's training mean) on the same views. The UAV line is the fold's UAV Whole network on
# the same POIs.

# %%
if recompute:
    bins = pd.concat([ex.distance_bins(scores, config.bin_m, e) for e in ("ugv", "constant")],
                     ignore_index=True)
    reference = ex.rmse_by(scores[scores["experiment"] == "uav_whole"].assign(all=0), "all")
    table = pd.concat([bins.drop(columns="bin_centre_m").rename(columns={"bin": "bin_m"}),
                       reference.drop(columns="all").assign(bin_m=np.nan)], ignore_index=True)
    table.to_csv(csv_path, index=False)
else:
    table = pd.read_csv(csv_path)
    bins = table[table["experiment"].isin(["ugv", "constant"])].rename(columns={"bin_m": "bin"})
    bins["bin_centre_m"] = bins["bin"] + config.bin_m / 2
    reference = table[table["experiment"] == "uav_whole"]
display(table.round(4))

# %% [markdown]
# A bin's RMSE also depends on which ground lies at that distance from the camera (the constant
# predictor's RMSE moves with it), so the network's skill over the constant on the same views is
# the cleaner reading of what distance costs:

# %%
ugv_bins, const_bins = (bins[bins["experiment"] == e].set_index(["split", "bin"])
                        for e in ("ugv", "constant"))
display((1 - ugv_bins["rmse_mean"] / const_bins["rmse_mean"]).rename("skill over constant")
        .to_frame().round(4))

# %% [markdown]
# ## Does the error grow with distance? And where does the ground view stop being useful?
# Measured, not assumed: Spearman's ρ of the bin RMSE with distance, per split and fold (the sign
# over folds tells monotonicity), and the useful range: per fold, the distance from which on
# every bin's UGV RMSE exceeds (1 + `useful_margin`) × the UAV Whole RMSE on the same POIs (none:
# the ground view is never worse for good within 10 m).

# %%
if recompute:
    ugv = scores[scores["experiment"] == "ugv"]
    rho = ex.monotonicity(ugv.assign(bin=np.floor(ugv["distance_m"] / config.bin_m)), "bin")
    summary = {"useful_range": ex.useful_range_m(scores, config.bin_m, config.useful_margin),
               "definition": f"lower edge of the {config.bin_m:g} m bin from which on every "
                             f"bin's UGV RMSE exceeds (1 + {config.useful_margin:g}) x the "
                             "fold's UAV Whole RMSE on the same POIs; null: no such bin",
               "spearman_rmse_distance": rho, "paper_useful_range_m": 6.0,
               "ran": {"splits": list(config.splits), "folds": int(scores["fold"].nunique()),
                       "epochs": config.epochs, "size_px": size_px}}
    json_path.write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
else:
    summary = json.loads(json_path.read_text(encoding="utf-8"))
print(json.dumps(summary, indent=1))

# %% [markdown]
# ## Fig. 3: error by distance, one ground pixel's footprint, and the ground seen farther away
# The right panel: the paper's constant-IFOV approximation (h = 0.80 m, IFOV 1.141 mrad, through
# its 2.34 mm and 14.38 cm), the pinhole footprint of this campaign's ground camera (its
# calibrated height and focal length, `data/calibration.yaml`), beside the median footprint the
# patches stage measured for the views of each bin, and the drone's ground sampling distance.

# %%
camera = ex.read_ground_camera(paths.data_dir() / "calibration.yaml")
d = np.linspace(0.5, config.max_distance_m, 60)
measured = data.index[data.index["view"] == "ugv"].assign(
    bin=lambda v: np.floor(v["distance_m"] / config.bin_m) * config.bin_m)
footprint = pd.DataFrame({
    "distance_m": d,
    "paper: IFOV 1.141 mrad, h 0.80 m": ifov_ground_footprint_m(d, 0.80, 1.141e-3),
    f"this camera: pinhole, f {camera.focal_px:.0f} px, h {camera.height_m:.2f} m, "
    f"pitched {camera.pitch_deg:.1f}°":
        pinhole_ground_footprint_m(d, camera.height_m, camera.focal_px, camera.pitch_rad),
    "drone GSD at 10 m, f 2732 px (paper)": np.full_like(d, nadir_gsd_m(10.0, 2732.0)),
    "this drone: median GSD of its patches' frames":
        np.full_like(d, data.index.loc[data.index["view"] == "uav", "gsd_m"].median()),
})
if "footprint_long_m" in measured:
    display(measured.groupby("bin")["footprint_long_m"].median().rename("measured median (m)")
            .to_frame().assign(pinhole_m=lambda t: pinhole_ground_footprint_m(
                t.index.to_numpy() + config.bin_m / 2, camera.height_m, camera.focal_px,
                camera.pitch_rad)))
# the strip under it: a POI seen from the drone and, farther and farther, from the ground
ugv_views = data.index[(data.index["view"] == "ugv") & (data.index["in_view"] >= 0.99)]
uav_views = data.index[data.index["view"] == "uav"]
spread = ugv_views[ugv_views["poi_id"].isin(set(uav_views["poi_id"]))].groupby("poi_id")[
    "distance_m"].agg(lambda v: v.max() - v.min())
poi = spread.idxmax()
views = ugv_views[ugv_views["poi_id"] == poi].sort_values("distance_m")
chosen = views.iloc[np.unique(np.linspace(0, len(views) - 1, 6).round().astype(int))]
strip = (data.arrays["uav"][int(uav_views.loc[uav_views["poi_id"] == poi, "row"].iloc[0])],
         {float(r.distance_m): data.arrays["ugv"][int(r.row)] for r in chosen.itertuples()})
title = (f"{', '.join(config.splits)} split, {int(bins['folds'].max())} folds, "
         f"{config.epochs} epoch(s) from the Whole nets, {size_px} px; strip: POI {poi}")
fig = plot_distance(bins, reference, footprint, title, strip)
save_figure(fig, "fig3_distance", write=recompute)
