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
# # 04 · Points of interest and terrain patches, from the ground and from the drone
#
# Paper Sec. III-B and stage `patches` of `docs/design.md`.
#
# **Points of interest.** Every 0.30 m of travelled distance along the RTK path (fixes joined by
# straight lines), kept only where wheel odometry says the robot drives straight: speed and yaw
# rate thresholds, with a guard time around every turn and supervisor correction
# (`patches.pois`). The heading of a POI is its straight stretch's course: the line through the
# stretch's fixes (one 0.3 m step between noisy fixes would be ±4°); between stretches the
# robot's heading is the gyro's, bridged onto the courses on both sides (`uavterrain.dataset.pois`).
#
# **Ground patches.** Each ZED X frame is projected onto the level plane through base_link with
# the calibrated extrinsics and that instant's Madgwick roll and pitch (the paper's flat-ground
# assumption); every POI ahead within `ugv.max_distance_m` with at least `ugv.min_in_view` of its
# 1.5 m × 1.5 m square in view is cut, aligned with its heading (travel direction up), and kept
# with its distance from the camera (`uavterrain.dataset.ugv`).
#
# **Drone patches.** In each synchronised drone frame the roof marker gives the scale (its
# perimeter in pixels over 1.4 m) and the robot's heading; the POIs' patches are cut relative to
# the robot's position, only where wholly in frame and off the robot's body. The marker is
# 0.83 m above the ground: the paper takes its scale for the ground's; here the ground scale and
# the robot's ground point are corrected with the range the marker's size implies
# (`uav.scale_method` chooses which patches are cut; both are in the index). The marker's corners
# are refined beyond ArUco's (whose corners sit 2–4 % inside the square at 4 px per cell, a scale
# error as large as the height effect) by its outer edges and by aligning its known pattern
# (`uavterrain.dataset.uav`).
#
# Every patch is a 1.5 m square resampled the same way for both views (warped at an integer
# multiple of its size, then area-averaged), so a patch pixel is the mean of its ground square.
#
# Run by the pipeline (`dvc repro patches`) the notebook gets `recompute=True` and writes all this.
# Opened in JupyterLab it keeps `recompute = False`: once DVC says the stage is current it reads
# `data/pois.parquet` and `data/patches/` and writes nothing (`uavterrain.core.stage`).

# %% tags=["parameters"]
from uavterrain.core.params import load_section

recompute = False  # the runner passes True (see uavterrain.core.stage)
patches = load_section("patches")
sync = load_section("sync")
robot = load_section("robot")

# %%
from uavterrain.core.stage import require_current_or_recompute

recompute = require_current_or_recompute("patches", recompute)

# %%
import json

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from IPython.display import display

from uavterrain.core import paths
from uavterrain.core.plotting import VIEW_COLORS, save_figure, use_style
from uavterrain.dataset.extract import extract_patches
from uavterrain.dataset.patches import SUMMARY_FILE, read_patch_array, read_patch_index

use_style()
folder = paths.data_dir() / "patches"
if recompute:
    result = extract_patches(patches, sync["marker"], robot)
    pois, index, summary = result.pois, result.index, result.summary
else:  # what the stage wrote
    pois = pd.read_parquet(paths.data_dir() / "pois.parquet")
    index = read_patch_index(folder)
    summary = json.loads((folder / SUMMARY_FILE).read_text(encoding="utf-8"))
arrays = {view: read_patch_array(folder, view) for view in ("ugv", "uav")}

# %% [markdown]
# ## Counts per terrain and view
# POIs, views and POIs seen by each view (and by both: the ones the comparison can use).

# %%
views = index.merge(pois[["poi_id", "terrain"]], on="poi_id")
counts = pd.DataFrame({
    "pois": pois.groupby("terrain").size(),
    "ugv views": views[views["view"] == "ugv"].groupby("terrain").size(),
    "uav views": views[views["view"] == "uav"].groupby("terrain").size(),
    "pois seen by ugv": views[views["view"] == "ugv"].groupby("terrain")["poi_id"].nunique(),
    "pois seen by uav": views[views["view"] == "uav"].groupby("terrain")["poi_id"].nunique(),
}).fillna(0).astype(int)
both = views.groupby(["terrain", "poi_id"])["view"].nunique()
counts["pois seen by both"] = (both == 2).groupby("terrain").sum()
counts.loc["all"] = counts.sum()
display(counts)

# %% [markdown]
# What was skipped, per session, and why (frames outside the RTK span, drone frames without
# the marker, drone views cut by the frame's border or on the robot's body, a drone video whose
# clock could not be synchronised).

# %%
skips = pd.DataFrame({s: {f"{view}.{k}": v for view in ("ugv", "uav")
                          for k, v in e[view].items() if not isinstance(v, dict)}
                      for s, e in summary["sessions"].items()}).T
display(skips)

# %% [markdown]
# ## Paper vs corrected drone scale
# Per session: the paper's ground sampling distance over the corrected one (the marker plane is
# nearer the camera than the ground), and how far apart the two methods put a patch centre on
# the ground. The shift grows with the patch's distance from the nadir, by h / Z_m ≈ 9 %.

# %%
uav = index[index["view"] == "uav"]
difference = pd.DataFrame({
    "gsd paper / corrected": (uav["gsd_paper_m"] / uav["gsd_m"]).groupby(uav["session"]).median(),
    "corrected gsd (mm)": 1e3 * uav.groupby("session")["gsd_m"].median(),
    "camera height (m)": uav.groupby("session")["altitude_m"].median(),
    "centre shift median (cm)": 1e2 * uav.groupby("session")["paper_shift_m"].median(),
    "centre shift p95 (cm)": 1e2 * uav.groupby("session")["paper_shift_m"].quantile(0.95),
})
display(difference.round(3))

# %% [markdown]
# ## The same POIs from the drone and from the ground (the strip of the paper's Fig. 3)
# One POI per terrain, seen by both views; the drone patch, then the ground patches nearest to
# 1, 3, 5 and 10 m from the camera (the nearest whole one within 0.75 m of that distance; at
# 1 m the camera cannot see the near half: black is outside the image).
# The ground pixel's footprint grows as d²/h: at 10 m one image pixel covers ~0.7 m along the
# line of sight at this scale.

# %%
targets = (1.0, 3.0, 5.0, 10.0)
ugv, uav_views = views[views["view"] == "ugv"], views[views["view"] == "uav"]


def gallery_score(group: pd.DataFrame) -> float:
    """How well a POI's ground views cover the target distances (lower is better)."""
    gaps = [np.min(np.abs(group["distance_m"].to_numpy() - d)) for d in targets]
    return float(np.sum(np.minimum(gaps, 2.0)))


chosen = []
for terrain in sorted(pois["terrain"].unique()):
    seen = set(uav_views.loc[uav_views["terrain"] == terrain, "poi_id"])
    candidates = ugv[(ugv["terrain"] == terrain) & ugv["poi_id"].isin(seen)]
    if len(candidates):
        chosen.append(min(candidates.groupby("poi_id"), key=lambda kv: gallery_score(kv[1]))[0])

fig, axes = plt.subplots(max(len(chosen), 1), 1 + len(targets),
                         figsize=(1.35 * (1 + len(targets)), 1.45 * max(len(chosen), 1)),
                         squeeze=False)
for row, poi_id in enumerate(chosen):
    drone = uav_views[uav_views["poi_id"] == poi_id].sort_values("robot_offset_m").iloc[0]
    axes[row, 0].imshow(arrays["uav"][int(drone["row"])])
    axes[row, 0].set_title(f"UAV, {drone['gsd_m'] * 1e3:.0f} mm/px" if row == 0 else "",
                           fontsize=6, color=VIEW_COLORS["uav"])
    axes[row, 0].set_ylabel(f"{pois.set_index('poi_id').loc[poi_id, 'terrain']}", fontsize=7)
    ground = ugv[ugv["poi_id"] == poi_id]
    for col, d in enumerate(targets, start=1):
        ax = axes[row, col]
        gap = np.abs(ground["distance_m"].to_numpy() - d)
        if gap.min() <= 0.75:
            # the nearest whole view, else the nearest (at 1 m none is whole)
            near = ground[gap <= 0.75].assign(gap=gap[gap <= 0.75])
            whole = near[near["in_view"] >= 0.99]
            view = (whole if len(whole) else near).sort_values("gap").iloc[0]
            ax.imshow(arrays["ugv"][int(view["row"])])
            ax.set_xlabel(f"{view['distance_m']:.1f} m", fontsize=6)
        if row == 0:
            ax.set_title(f"UGV ~{d:.0f} m", fontsize=6, color=VIEW_COLORS["ugv"])
for ax in axes.ravel():
    ax.set_xticks([]), ax.set_yticks([])
fig.tight_layout()
save_figure(fig, "patch_gallery", write=recompute)

# %% [markdown]
# ## Ground views by distance
# How many ground views each distance bin holds (the distance ablation's bins), the ground
# footprint of one image pixel at the patch centre along the line of sight, and the share of the
# patch in view.

# %%
bins = np.arange(0.0, patches["ugv"]["max_distance_m"] + 1.0, 1.0)
by_bin = ugv.groupby(pd.cut(ugv["distance_m"], bins), observed=False).agg(
    views=("view_id", "size"), footprint_long_cm=("footprint_long_m", lambda x: 100 * x.median()),
    in_view=("in_view", "median"))
display(by_bin.round(2))

# %%
print(f"POIs: {len(pois)}; views: {summary['views']}")
if recompute:
    print("seconds per session:", ", ".join(f"{s} {t:.1f}" for s, t in result.seconds.items()))
