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
# # 08 · Blur ablation: is it the pixels, or the view? (Fig. 4)
#
# Paper Sec. IV-B. If the ground camera loses skill with distance only because its pixels grow,
# then aerial patches blurred to the same pixel footprint should lose it the same way. The paper
# blurs the aerial patches with a mostly vertical Gaussian whose σ is the ground camera's pixel
# footprint at a distance d, retrains, and finds the error rising with d like the ground view's.
#
# **As this companion runs it** (`uavterrain.ablation`): for each d of `ablation.blur_distances_m`
# every aerial patch is blurred along its rows (travel direction up) by σ_v = the calibrated
# ground camera's pinhole along-ground footprint at d in patch pixels, and across them by σ_h,
# its lateral footprint (about range/h times smaller: the ground camera sees the ground at a
# grazing angle, so its footprint is stretched along the ray only), each minus the patch's own
# pixel in quadrature (`uavterrain.ablation.kernels.aerial_blur_sigma_px`; the paper's IFOV curve
# is drawn in 07, not used). The fold's UAV Whole network is then trained `ablation.epochs` more
# on the blurred patches of the other folds' POIs and scored on the held-out POIs' blurred
# patches; d = 0 is the Whole network itself, scored the same way.

# %% tags=["parameters"]
from uavterrain.core.params import load_section

recompute = False  # the runner passes True (see uavterrain.core.stage)
ablation = load_section("ablation")
train = load_section("train")

# %%
from uavterrain.core.stage import require_current_or_recompute

recompute = require_current_or_recompute("ablation_blur", recompute)

# %%
import json
import time

import numpy as np
import pandas as pd
from IPython.display import display

from uavterrain.ablation import experiments as ex
from uavterrain.ablation.figures import plot_blur
from uavterrain.ablation.kernels import aerial_blur_sigma_px, blur_patches
from uavterrain.core import paths
from uavterrain.core.plotting import save_figure, use_style
from uavterrain.learn import crossval
from uavterrain.learn.model import select_device

use_style()
config = ex.AblationConfig.from_params(ablation)
cv_config = crossval.CrossValConfig.from_params(train["crossval"])
data = crossval.read_crossval_data(paths.data_dir())
size_px = cv_config.size_px or int(data.arrays["uav"].shape[1])
camera = ex.read_ground_camera(paths.data_dir() / "calibration.yaml")
csv_path, json_path = (paths.results_dir() / f"ablation_blur.{e}" for e in ("csv", "json"))

# %% [markdown]
# ## The blur of each level
# σ in the stored patches' pixels (the network then resizes them to its input, as for Table I).

# %%
stored_px = int(data.arrays["uav"].shape[1])
levels = {0.0: (0.0, 0.0)} | {d: aerial_blur_sigma_px(d, data.patch_size_m, stored_px,
                                                      camera.height_m, camera.focal_px,
                                                      pitch_rad=camera.pitch_rad)
                              for d in config.blur_distances_m}
display(pd.DataFrame(levels, index=["sigma_vertical_px", "sigma_horizontal_px"]).T.round(2))

# %%
started = time.perf_counter()
if recompute:
    blurred = {d: data.arrays["uav"] if d == 0 else blur_patches(data.arrays["uav"], sv, sh)
               for d, (sv, sh) in levels.items()}
    scores = ex.run_blur(data, cv_config, config, paths.results_dir() / "cv" / "models",
                         size_px, select_device(), blurred)
    table = ex.rmse_by(scores, "level_m")
    table["sigma_vertical_px"] = table["level_m"].map(lambda d: levels[d][0])
    table["sigma_horizontal_px"] = table["level_m"].map(lambda d: levels[d][1])
    table.to_csv(csv_path, index=False)
    summary = {"spearman_rmse_blur_distance": ex.monotonicity(scores, "level_m"),
               "ran": {"splits": list(config.splits), "folds": int(scores["fold"].nunique()),
                       "levels_m": sorted(levels), "epochs": config.epochs, "size_px": size_px}}
    json_path.write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
else:
    table = pd.read_csv(csv_path)
    summary = json.loads(json_path.read_text(encoding="utf-8"))
print(f"{time.perf_counter() - started:.0f} s")
display(table.round(4))
print(json.dumps(summary, indent=1))

# %% [markdown]
# ## Fig. 4: the aerial view blurred as the ground camera sees farther ground
# With the distance ablation's UGV curve over it (07): if pixel size were all, they would match.

# %%
distance = pd.read_csv(paths.results_dir() / "ablation_distance.csv")
bins = distance[distance["experiment"] == "ugv"].rename(columns={"bin_m": "bin"})
bins["bin_centre_m"] = bins["bin"] + config.bin_m / 2
title = (f"{', '.join(config.splits)} split, {int(table['folds'].max())} folds, "
         f"{config.epochs} epoch(s) from the UAV Whole nets, {size_px} px")
fig = plot_blur(table, bins, title)
save_figure(fig, "fig4_blur", write=recompute)

# %% [markdown]
# ## What a blur level looks like
# One aerial patch at every level, beside its σ.

# %%
import matplotlib.pyplot as plt

sample = np.asarray(data.arrays["uav"][:1])
fig, axes = plt.subplots(1, len(levels), figsize=(1.3 * len(levels), 1.5))
for ax, (d, (sv, sh)) in zip(np.atleast_1d(axes), levels.items()):
    ax.imshow(sample[0] if d == 0 else blur_patches(sample, sv, sh)[0])
    ax.set_title(f"d {d:g} m\nσ {sv:.1f} / {sh:.1f} px", fontsize=6)
    ax.set_axis_off()
