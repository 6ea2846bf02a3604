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
# # 99 · The pipeline against the simulator's truth
#
# Every stage before this one saw only `data/raw/`, as it would see a real campaign. Here, and
# only here, its estimates meet what the simulator knows: the ground camera's extrinsics from the
# chessboard captures, the Madgwick roll and pitch, the drone's clock offset. The stage fails when
# an error exceeds its tolerance (`params.yaml`, section `sim_check`). On real recordings there is
# no truth, and it writes "not applicable".
#
# Run by the pipeline (`dvc repro sim_check`) the notebook gets `recompute=True` and writes
# `results/sim_check.json`. Opened in JupyterLab it keeps `recompute = False`: once DVC says the
# stage is current it reads that file and writes nothing (`uavterrain.core.stage`).

# %% tags=["parameters"]
from uavterrain.core.params import load_section

recompute = False  # the runner passes True (see uavterrain.core.stage)
sim_check = load_section("sim_check")

# %%
from uavterrain.core.stage import require_current_or_recompute

recompute = require_current_or_recompute("sim_check", recompute)

# %%
import json

import pandas as pd
from IPython.display import display

from uavterrain.core import paths
from uavterrain.simcheck.checks import raise_on_failure, run_checks, write_results

target = paths.results_dir() / "sim_check.json"
if recompute:
    results = run_checks(paths.ROOT, sim_check["tolerances"])
    write_results(target, results)
else:  # what the stage wrote
    results = json.loads(target.read_text(encoding="utf-8"))
print("status:", results["status"])

# %% [markdown]
# ## Each estimate against the truth

# %%
table = pd.DataFrame(results.get("checks", []))
display(table)

# %% [markdown]
# ## Findings without a tolerance
# Where the patch centres really lie (the image point each patch was cut around, cast from the
# true camera pose into the true terrain): the ground camera's flat-ground projection drifts with
# distance on real relief, the drone's marker-based crop does not. And the oracle floor: a ridge
# regressor fed the true world features under each patch, cross-validated; its RMSE (normalised
# labels) is the floor an image model can approach.

# %%
found = results.get("findings", {})
rows = []
for entry in found.get("patch_geometry", []):
    for view in ("ugv", "uav"):
        for key, value in entry.get(view, {}).items():
            if isinstance(value, dict):
                rows.append({"session": entry["session"], "view": view, "bin": key, **value})
pd.DataFrame(rows)

# %%
pd.DataFrame(found.get("oracle_floor", []))

# %% [markdown]
# The same regression restricted to what a camera could see: relief of the rendered surface
# (not the hidden relief under it), materials, vegetation and objects, but no rolling
# resistance, tyre damping or hidden relief. Its RMSE is the floor an image model can approach;
# the gap to the full oracle is what the simulated world hides from every camera.

# %%
pd.DataFrame(found.get("oracle_floor_visible", []))

# %% [markdown]
# Does the relief reach the pixels? Per view (UGV by distance from the camera) and terrain: the
# out-of-fold share of the variance of the visible track curvature (the true-world feature that
# tracks $M_z$ best, `corr_relief_m_z`) that plain statistics of the rendered patches explain
# (`uavterrain.simcheck.relief`). Near zero: the images barely show what the wheels feel.

# %%
pd.DataFrame(found.get("relief_visibility", []))

# %% [markdown]
# Why not: the ground's radiance is albedo times irradiance, so in log units the relief's shading
# and the painted texture add. Per session and material of the open ground, measured on the
# full-resolution world at simulation time (`uavterrain.sim.render.appearance`), their contrast over
# 0.1–1 m wavelengths (a wheel's bumps inside one patch): `shading_share` is the relief's part
# of the variance the camera sees at those scales. The sun stands where it stood for each
# session's clock and GNSS origin (`uavterrain.sim.render.solar`); a low morning sun shows more
# relief.

# %%
pd.DataFrame(found.get("appearance_contrast", []))

# %% [markdown]
# ## Places, not luck
# An image of a metre of ground is the same on every pass, so only the part of a label that a
# second pass repeats can be learned from it (`uavterrain.simcheck.places`). Per site: the
# Spearman agreement of the smoothed label over pairs of POIs from different straight runs of
# one session at most 1 m apart, and its autocorrelation within runs at a 3 m lag. The world
# is judged against Spearman ≥ 0.3 (≥ 50 pairs) on four of the five sites and an autocorrelation
# ≥ 0.15 on every site; `places_agree` and `autocorrelated` say whether it passes.

# %%
for metric, summary in found.get("places", {}).items():
    verdict = {k: summary[k] for k in ("places_agree", "autocorrelated", "sites_agreeing")}
    print(metric, verdict)
    display(pd.DataFrame(summary["sites"]).T)

# %% [markdown]
# ## Can a camera see the rocks under the grass?
# The paper expects the drone to win on vegetation because it looks down through the canopy. What
# the geometry alone predicts (`uavterrain.simcheck.visibility`): the Beer–Lambert gap
# probability to the top of each rock under the canopy, from the drone straight above and from
# the ground camera at its mount height by horizontal distance (m), with the site's clumping
# index. Not whether a visible rock is recognised: that is the Vegetation row of Table I.

# %%
pd.DataFrame([{**{k: v for k, v in row.items() if k != "ground"},
               **{f"ground {float(d):g} m": p for d, p in row["ground"].items()}}
              for row in found.get("rocks_under_canopy", [])])

# %% [markdown]
# The trained predictor (`06_training`, Whole row, both views and split modes) beside that floor
# and its own constant predictor; `gap_closed_*` is the share of the constant-to-oracle gap each
# view's images closed (1: the floor reached, 0: no better than the mean).

# %%
pd.DataFrame(found.get("learned_vs_oracle", []))

# %% [markdown]
# A breached tolerance fails the stage here, after the table and the JSON are written, so the
# numbers behind the failure can be read.

# %%
raise_on_failure(results)
