# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python (uavterrain)
#     language: python
#     name: uavterrain
# ---

# %% [markdown]
# # 06 · Training: does the aerial view predict terrain better? (Table I)
#
# Paper Sec. III-D and IV-A. A ResNet18 (random initial weights: nothing is downloaded) with a
# three-layer head and a sigmoid regresses the min-max normalised labels of `05_labels` from the
# patches of `04_patch_extraction`, once from the ground robot's camera (UGV) and once from the
# drone (UAV). Each time a POI is drawn, one of its views is picked at random (the paper's
# viewpoint invariance).
#
# **The protocol, as this companion reads the paper** (`uavterrain.learn.crossval`):
#
# * **Paired POIs.** Only POIs with a UAV view and a UGV view within 5 m of the camera
#   (`train.crossval.ugv_max_distance_m`, Table I's note) are used, so both views are scored on
#   exactly the same held-out POIs.
# * **Each row of Table I is its own experiment**: a terrain row is trained, min-max normalised
#   and scored within that terrain; *Whole* is the experiment on all data. The paper's Whole row
#   is below *every* terrain row for $M_z$ on UGV (0.0728 against 0.0819–0.1389), which a single
#   pooled model cannot produce (shown below).
# * **"5-fold" with "90 % / 10 %"**: five held-out folds; in each, 10 % of the training POIs are
#   held back for checkpoint selection (the epoch with the lowest validation loss is kept). Label
#   statistics come from the fold's training POIs only and are saved with each model.
# * **Two split modes.** *random*: the paper's split over POIs. Patches 0.30 m apart and 1.5 m
#   wide overlap by 80 %, so a random split scores the model on ground it has largely seen.
#   *spatial*: folds of whole 10 m blocks of ground per session, POIs whose patches could overlap
#   a patch of another fold dropped; the validation share is cut as blocks too.
# * A terrain row's folds are the Whole folds restricted to that terrain, so all rows share one
#   partition. In the default profile a terrain row does not train a network of its own
#   (`train.crossval.subset_init: recalibrate`): it takes its fold's Whole network and refits two
#   numbers per metric, a scale and a shift of the output's logit, on the row's training POIs, so
#   that the outputs speak the row's label units (the terrain's own min-max), which the Whole
#   network's do not. Fine-tuning the whole network for an epoch at a tenth of the Whole rate
#   (`whole`) left 22 of the 30 terrain cells up to 35 % above the constant predictor, because
#   one epoch did not undo the change of units; the `paper` profile trains every row from
#   scratch.
# * **The head's start** (`train.crossval.head_init`). With `mean` (default profile) a network
#   trained from scratch starts as the constant predictor: the head's last layer has zero weights
#   and the bias that makes the sigmoid output the training folds' mean label. PyTorch's default
#   (`random`, the `paper` profile: the paper names no other) makes the first predictions depend
#   on the input at random, and a short run keeps part of that spread, which follows no label;
#   on longer training the start at the mean cost skill (measured in the notes of issue 6).
#
# What the default profile changes to fit its 7-minute CPU budget is stated in the table's
# caption; the `paper` profile runs the paper's settings (256 px, batch 256, lr 5e-5, one network
# per view and metric, every row in both split modes) on a GPU.

# %% tags=["parameters"]
from uavterrain.core.params import load_section

train = load_section("train")

# %%
import json
import time

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from IPython.display import Markdown, display

from uavterrain.core import paths
from uavterrain.core.atomic import staged_folder
from uavterrain.learn.crossval import (
    VIEWS,
    CrossValConfig,
    paired_pois,
    read_crossval_data,
    run_crossval,
    spatial_fold_draws,
)
from uavterrain.learn.model import select_device
from uavterrain.report.paper import ABSTRACT_IMPROVEMENT, improvement_per_cell, mean_improvement, table1
from uavterrain.core.plotting import VIEW_COLORS, save_figure, use_style
from uavterrain.learn.probe import (
    one_hot,
    patch_statistics,
    probe_over_fold_draws,
    ratio_to_constant,
    share_all_below,
    summarise_fold_draws,
)
from uavterrain.learn.scoring import (
    block_bootstrap_improvement,
    constant_errors,
    error_decomposition,
    paired_errors,
    score_folds,
    spatial_blocks,
    subset_decomposition,
    summarise_folds,
    view_improvement,
)
from uavterrain.report.tables import table1_cells, write_table1

use_style()
config = CrossValConfig.from_params(train["crossval"])
device = select_device()
data = read_crossval_data(paths.data_dir())
print(f"device {device}; {len(data.pois)} POIs; patches "
      + ", ".join(f"{v} {a.shape}" for v, a in data.arrays.items()))

# %% [markdown]
# ## Cross-validation
# Every experiment × fold × view, then the held-out predictions. Fold models (the Whole rows by
# default, `train.crossval.save_models`) go to `results/cv/models/` with their label scaler and
# held-out POI ids; they load with `torch.load(..., weights_only=True)`.

# %%
started = time.perf_counter()
with staged_folder(paths.results_dir() / "cv") as out:
    (out / "models").mkdir()  # a DVC output even when no model is kept
    result = run_crossval(data, config, device, models_dir=out / "models")
    result.predictions.to_parquet(out / "predictions.parquet", index=False)
    result.history.to_csv(out / "history.csv", index=False)
    result.timings.to_csv(out / "timings.csv", index=False)
    # one small CSV per Whole curve, for `dvc plots show`
    (out / "plots").mkdir()
    for (split, view), curve in result.history[result.history["experiment"] == "whole"] \
            .groupby(["split", "view"]):
        wide = curve.pivot_table(index="epoch", columns="fold", values="val_loss")
        wide.columns = [f"val_loss_fold{f}" for f in wide.columns]
        wide.reset_index().to_csv(out / "plots" / f"whole_{split}_{view}.csv", index=False)
    fold_scores = score_folds(result.predictions)
    summary = summarise_folds(fold_scores)
    cells = table1_cells(summary)
    fold_scores.to_csv(out / "fold_scores.csv", index=False)
elapsed = time.perf_counter() - started
images = int(result.timings["images"].sum())
print(f"cross-validation: {elapsed:.0f} s, {images} images through the network "
      f"({images / elapsed:.0f} images/s including data loading and scoring)")
display(result.timings.groupby(["experiment", "split", "view"])["seconds"].sum().unstack().round(1))

# %% [markdown]
# ## Table I, reproduced
# RMSE on normalised labels, mean ± std (ddof = 1) over the folds; `const.` is the constant
# predictor (the training folds' mean label) on the same held-out POIs. Better view underlined,
# bold on the Whole row.

# %%
settings = []
if config.networks == "joint":
    settings.append("one network with the three metrics as outputs per view")
if config.head_init == "mean":
    settings.append("networks trained from scratch start as the constant predictor (output "
                    "layer: zero weights, bias at the training mean)")
if config.spatial_rows == "whole" and "spatial" in config.splits:
    settings.append("the spatial split on the Whole row only")
if config.subset_init == "recalibrate":
    settings.append("terrain rows: their fold's Whole network (never trained on their held-out "
                    "POIs) with each output recalibrated to the row's label units (logit scale "
                    "and shift, least squares on the row's training POIs)"
                    + (f", then fine-tuned for {config.subset_epochs} "
                       f"epoch{'s' * (config.subset_epochs != 1)} at lr {config.terrain_lr:g}"
                       if config.subset_epochs else ""))
elif config.subset_init == "whole":
    settings.append(f"terrain rows fine-tuned for {config.subset_epochs} "
                    f"epoch{'s' * (config.subset_epochs != 1)} at lr {config.terrain_lr:g} "
                    "from their fold's Whole model (never trained on their held-out POIs)")
elif config.subset_epochs != config.epochs or config.terrain_lr != config.lr:
    settings.append(f"terrain rows trained for {config.subset_epochs} "
                    f"epoch{'s' * (config.subset_epochs != 1)} at lr {config.terrain_lr:g}")
size_px = int(data.arrays["uav"].shape[1]) if config.size_px is None else config.size_px
caption = (f"Prediction RMSE (normalised labels) from ground (UGV, within "
           f"{config.ugv_max_distance_m:g} m) and aerial (UAV) patches, {config.folds}-fold "
           f"cross-validation on {cells['pois'].max()} paired POIs of the simulated campaign; "
           f"mean ± std over folds; const.: training-mean predictor. Settings: {size_px} px "
           f"patches, {config.epochs} epoch{'s' * (config.epochs != 1)} (Whole), batch "
           f"{config.batch_size}, lr "
           f"{config.lr:g} ({config.schedule}), {config.precision}"
           + (f"; {'; '.join(settings)}" if settings else "") + ".")
written = write_table1(cells, caption, paths.project_path("tables"))
display(Markdown((paths.project_path("tables") / "table1.md").read_text(encoding="utf-8")))

# %% [markdown]
# ## Next to the paper's table
# Left the paper's RMSE, right ours (random split, as in the paper), and the improvement
# $(\mathrm{UGV} - \mathrm{UAV}) / \mathrm{UGV}$ of each cell: positive when the drone's view
# predicts better. The absolute values are not comparable (other terrain, other label ranges,
# a simulator, a CPU budget); the sign and size of the improvement are the claim.

# %%
paper = table1()
ours = summary[summary["split"] == "random"].rename(columns={"rmse_mean": "rmse"})
side = improvement_per_cell(paper).merge(
    improvement_per_cell(ours), on=["experiment", "metric"], how="outer",
    suffixes=("_paper", "_ours"))
side = side.merge(paper.pivot_table(index=["experiment", "metric"], columns="view",
                                    values="rmse").add_prefix("paper_").reset_index(),
                  on=["experiment", "metric"], how="left")
side = side.merge(ours.pivot_table(index=["experiment", "metric"], columns="view",
                                   values="rmse").add_prefix("ours_").reset_index(),
                  on=["experiment", "metric"], how="left")
display(side.round(4))

# %% [markdown]
# ### The abstract's 21.37 % and 37.35 %
# Both are the mean over the three metrics of the per-cell improvement, on the Whole row and on
# the Vegetation row respectively. Over the 15 terrain cells the paper's own table gives 24.12 %,
# so the text's "on average 21.37 % better on all metrics and subsets" does not match its table.

# %%
terrain_rows = tuple(e for e in paper["experiment"].unique() if e != "whole")
claims = pd.DataFrame([
    {"quantity": "mean improvement, Whole row",
     "paper_stated": ABSTRACT_IMPROVEMENT["whole"],
     "paper_table": mean_improvement(paper, ("whole",)),
     "ours": mean_improvement(ours, ("whole",))},
    {"quantity": "mean improvement, Vegetation row",
     "paper_stated": ABSTRACT_IMPROVEMENT["vegetation"],
     "paper_table": mean_improvement(paper, ("vegetation",)),
     "ours": (mean_improvement(ours, ("vegetation",))
              if "vegetation" in set(ours["experiment"]) else np.nan)},
    {"quantity": "mean improvement, the terrain rows' cells",
     "paper_stated": ABSTRACT_IMPROVEMENT["whole"],
     "paper_table": mean_improvement(paper, terrain_rows),
     "ours": mean_improvement(ours, tuple(e for e in ours["experiment"].unique()
                                          if e != "whole"))},
])
display(claims.style.format({c: "{:.2%}" for c in ("paper_stated", "paper_table", "ours")}))

# %% [markdown]
# ### Why the rows must be separate experiments
# For one model and one normalisation, the pooled MSE is the share-weighted mean of the terrain
# MSEs, so the pooled RMSE lies between the smallest and largest terrain RMSE. The paper's Whole
# row breaks that bound for UGV $M_z$ only: for UGV $M_\omega$ its 0.0592 lies above Mossy's
# 0.0490, so the claim (in `SUMMARY.md` and the issue) that it also holds for $M_\omega$ is not
# borne out by the table. One violation suffices: the rows cannot all come from one pooled model
# under one normalisation. Below: the paper's Whole against its row extremes, then our Whole
# models scored within each terrain (in the Whole normalisation), whose pooled RMSE recomputed
# from the terrain shares matches the direct one and lies between the terrain RMSEs.

# %%
paper_wide = paper.pivot_table(index=["metric", "view"], columns="experiment", values="rmse")
bound = pd.DataFrame({"paper_whole": paper_wide["whole"],
                      "min_terrain_row": paper_wide[list(terrain_rows)].min(axis=1),
                      "max_terrain_row": paper_wide[list(terrain_rows)].max(axis=1)})
bound["whole_below_every_row"] = bound["paper_whole"] < bound["min_terrain_row"]
display(bound)
decomposition = subset_decomposition(result.predictions)
display(decomposition[decomposition["split"] == "random"].round(4))

# %% [markdown]
# ## Random against spatial split (Whole row)
# The same models and protocol, folds of whole blocks of ground instead of random POIs. The gap
# is how much the paper's split rewards recognising ground already seen in training. Two
# references fitted on the same training POIs: the constant predictor and the *terrain-mean*
# predictor (the training mean of the POI's terrain: what recognising the terrain type alone,
# and nothing about the patch itself, would score). `corr` is the Pearson correlation of
# prediction and label, averaged over folds.

# %%
whole = summary[summary["experiment"] == "whole"]
correlation = (error_decomposition(result.predictions[result.predictions["experiment"] == "whole"])
               .groupby(["split", "view", "metric"])["correlation"].mean().rename("corr")
               .reset_index())
whole = whole.merge(correlation, on=["split", "view", "metric"])
display(whole.pivot_table(index=["metric", "view"], columns="split",
                          values=["rmse_mean", "constant_mean", "terrain_mean",
                                  "ratio_to_constant", "corr"]).round(4))

# %% [markdown]
# ## The network or the images? A linear probe
# A ridge regression on twelve plain statistics of each patch (colour means and spreads, gradient
# and Laplacian energy, brightness percentiles; averaged over up to three of the POI's views),
# with and without the terrain as one-hot columns, and on the terrain alone, on the Whole row's
# folds. Ratios to
# the constant predictor (below 1: better than the mean). If the probe beats the network, the
# network is under-trained; if nothing beats the terrain alone on held-out ground, the patches
# carry little information about that label that transfers to new ground.

# %%
whole_rows = result.predictions[(result.predictions["experiment"] == "whole")
                                & (result.predictions["metric"] == "m_z")
                                & (result.predictions["view"] == "uav")]
probe = []
labels_by_poi = data.labels.set_index("poi_id")
stats_by_view = {}
for view in ("ugv", "uav"):
    rows = data.index[data.index["view"] == view]
    if view == "ugv":
        rows = rows[rows["distance_m"] <= config.ugv_max_distance_m]
    rows = rows.sort_values("row").groupby("poi_id").head(3)  # the views of a POI differ little
    stats = pd.DataFrame(patch_statistics(data.arrays[view][rows["row"].to_numpy()]),
                         index=rows["poi_id"].to_numpy()).groupby(level=0).mean()
    stats_by_view[view] = stats
    for split, split_rows in whole_rows.groupby("split"):
        ids = split_rows["poi_id"].to_numpy()
        position = pd.Series(np.arange(len(ids)), index=ids)
        held = [position[g["poi_id"]].to_numpy() for _, g in split_rows.groupby("fold")]
        terrain = one_hot(split_rows["terrain"])
        inputs = {"statistics": stats.loc[ids].to_numpy(),
                  "statistics + terrain": np.column_stack([stats.loc[ids].to_numpy(), terrain]),
                  "terrain only": terrain}
        for metric in ("m_z", "m_omega", "m_p"):
            y = labels_by_poi.loc[ids, metric].to_numpy()
            for name, features in inputs.items():
                probe.append({"view": view, "split": split, "metric": metric, "probe": name,
                              "ratio_to_constant": ratio_to_constant(features, y, held)})
probe = pd.DataFrame(probe)
network = whole.assign(probe="ResNet18")[["view", "split", "metric", "probe",
                                          "ratio_to_constant"]]
display(pd.concat([probe, network]).pivot_table(index=["split", "metric", "probe"],
                                                columns="view", values="ratio_to_constant")
        .round(3))

# %% [markdown]
# ## How much does the partition decide? The probes over other fold draws
# The networks are trained on one spatial partition (`train.crossval.seed`); whether a Whole
# cell lands just below or just above the constant can depend on which blocks were held out. A
# network per partition is beyond this stage's budget, but the probes cost milliseconds, so they
# are re-run on `train.probe.fold_draws` spatial partitions of the same paired POIs (draw 0 is the
# networks' own). Three readers of each patch: the ridge probe on the statistics; a *terrain
# recogniser* on the same statistics (a softmax regression that learns which terrain a patch
# shows, then predicts that terrain's training mean, weighted by its class probabilities;
# `accuracy` on held-out ground); and the true terrain (what recognising it every time would
# score). Per cell: median ratio to the constant over the draws, its 10–90 % range, the share of
# draws below 1; then the share of draws in which *all six* Whole cells (three metrics, two
# views) are below the constant, the form of the spatial criterion of issue 6.

# %%
draw_params = train["probe"]
pois = paired_pois(data, config.ugv_max_distance_m)
paired = pois["poi_id"].tolist()
draws = spatial_fold_draws(pois, config, draw_params["fold_draws"])
paired_labels = labels_by_poi.loc[paired, ["m_z", "m_omega", "m_p"]]
paired_terrain = one_hot(pois["terrain"])
over_draws = pd.concat([
    probe_over_fold_draws({"statistics": stats_by_view[view].loc[paired].to_numpy(),
                           "terrain (true)": paired_terrain}, paired_labels, draws,
                          recognise={"statistics": stats_by_view[view].loc[paired].to_numpy()},
                          terrains=pois["terrain"].to_numpy()).assign(view=view)
    for view in VIEWS], ignore_index=True)
draw_summary = summarise_fold_draws(over_draws, by=("input", "metric", "view"))
display(draw_summary.pivot_table(index=["input", "metric"], columns="view",
                                 values=["median", "p10", "p90", "share_below_1"]).round(3))
recognition = over_draws.dropna(subset=["accuracy"]).groupby("view")["accuracy"].agg(
    ["median", "min", "max"])
display(recognition.round(3).rename_axis("terrain recognised from the statistics, held out"))
criterion_share = share_all_below(over_draws)
network_cells = whole[whole["split"] == "spatial"]
network_meets = bool((network_cells["rmse_mean"] < network_cells["constant_mean"]).all())
display(Markdown(
    f"Share of {draw_params['fold_draws']} spatial partitions in which all six Whole cells are "
    "below the constant: " + ", ".join(f"{name} {share:.0%}" for name, share
                                        in criterion_share.items())
    + f". The networks, on draw 0 only: {'all six below' if network_meets else 'not all six'}."))

# %%
fig, axes = plt.subplots(1, 3, figsize=(7.2, 2.6))
readers = ["statistics", "statistics -> terrain", "terrain (true)"]
for ax, metric in zip(axes, ("m_z", "m_omega", "m_p")):
    for i, reader in enumerate(readers):
        for j, view in enumerate(VIEWS):
            ratios = over_draws[(over_draws["input"] == reader) & (over_draws["metric"] == metric)
                                & (over_draws["view"] == view)]["ratio_to_constant"]
            x = i + (j - 0.5) * 0.3
            ax.plot(np.full(len(ratios), x), ratios, "o", ms=2.5, alpha=0.6,
                    color=VIEW_COLORS[view], label=view.upper() if (i, metric) == (0, "m_z")
                    else None)
    for j, view in enumerate(VIEWS):
        cell = network_cells[(network_cells["metric"] == metric) & (network_cells["view"] == view)]
        ax.plot(3 + (j - 0.5) * 0.3, float(cell["ratio_to_constant"].iloc[0]), "*", ms=7,
                color=VIEW_COLORS[view])
    ax.axhline(1.0, color="0.3", lw=0.8, ls="--")
    ax.set_xticks(range(4), ["probe", "recognised\nterrain", "true\nterrain",
                             "ResNet18\n(draw 0)"], fontsize=7)
    ax.set_title({"m_z": "$M_z$", "m_omega": "$M_\\omega$", "m_p": "$M_p$"}[metric], fontsize=9)
axes[0].set_ylabel("RMSE / constant's (spatial, Whole)")
axes[0].legend(fontsize=7)
fig.tight_layout()
save_figure(fig, "train_fold_draws")

# %% [markdown]
# ## Is the aerial view better? A paired interval
# Five fold means cannot carry a meaningful p-value. Instead every held-out POI (pooled over the
# folds) contributes the squared errors of both views, and whole 10 m blocks of ground are
# resampled with replacement (`train.bootstrap`), both views together: the interval of
# $(\mathrm{RMSE_{UGV}} - \mathrm{RMSE_{UAV}}) / \mathrm{RMSE_{UGV}}$ respects both the pairing and
# the overlap of neighbouring patches. `share_not_better` is the share of resamples in which UAV
# is not better.

# %%
boot = train["bootstrap"]
blocks = spatial_blocks(data.pois, boot["block_m"])
rng = np.random.default_rng(boot["seed"])
intervals = []
for split in config.splits:
    for metric in ("m_z", "m_omega", "m_p"):
        errors = paired_errors(result.predictions, "whole", split, metric)
        intervals.append({"split": split, "metric": metric, **block_bootstrap_improvement(
            errors, blocks, boot["n_boot"], rng, boot["level"])})
intervals = pd.DataFrame(intervals)
display(intervals.round(4))

# %% [markdown]
# ## Does either view beat the mean? The same interval against the constant
# The question the spatial split exists to ask, with its uncertainty: per view, the skill
# $(\mathrm{RMSE_{const}} - \mathrm{RMSE_{net}}) / \mathrm{RMSE_{const}}$ of the Whole row over the
# training-mean predictor of each POI's own fold, with the same block bootstrap. An interval that
# straddles 0 means five folds of this campaign cannot tell the network from the mean.

# %%
skill = []
for split in config.splits:
    for view in VIEWS:
        for metric in ("m_z", "m_omega", "m_p"):
            errors = constant_errors(result.predictions, "whole", split, metric, view)
            skill.append({"split": split, "view": view, "metric": metric,
                          **block_bootstrap_improvement(errors, blocks, boot["n_boot"], rng,
                                                        boot["level"],
                                                        columns=("constant", "network"))})
skill = pd.DataFrame(skill).rename(columns={"improvement": "skill"})
display(skill.round(4))

# %% [markdown]
# ## What did the network learn? Its error, decomposed
# Per fold, over the held-out POIs, $\mathrm{MSE} = \mathrm{bias}^2 + \mathrm{var}(\hat y) +
# \mathrm{var}(y) - 2\,\mathrm{cov}(\hat y, y)$, and the constant's is $\mathrm{bias}^2_c +
# \mathrm{var}(y)$ (`uavterrain.learn.scoring.error_decomposition`). So the network beats the mean
# only where the covariance of its predictions with the labels pays for their variance. Under the
# random split a held-out POI has training neighbours 0.3 m away on the same ground, so whatever
# the network learned about *that place* still covaries with the label; under the spatial split
# only what it learned about *that kind of ground* can. The terrain-mean predictor, scored the
# same way, shows how much the terrain alone carries. Fold means; `excess` > 0: worse than the
# mean. How much ground the campaign covers decides how hard the spatial question is: with few
# blocks per site, a held-out block is unlike the rest, and the network has little ground to
# learn from. The `volume` profile runs this stage unchanged on three times the ground and
# driving.

# %%
whole_predictions = result.predictions[result.predictions["experiment"] == "whole"]
# the terrain mean is fitted on the fold's training POIs, the same for both views: shown once
by_terrain = whole_predictions[whole_predictions["view"] == "uav"]
decomposition = pd.concat([
    error_decomposition(whole_predictions).assign(predictor="ResNet18"),
    error_decomposition(by_terrain.assign(prediction=by_terrain["terrain_mean"]))
    .assign(predictor="terrain mean", view="either")], ignore_index=True)
decomposition["bias2_excess"] = decomposition["bias2"] - decomposition["bias2_constant"]
decomposition["two_cov"] = 2.0 * decomposition["covariance"]
parts = ["excess", "bias2_excess", "var_prediction", "two_cov"]
decomposition_mean = decomposition.groupby(["split", "metric", "predictor", "view"])[
    parts + ["correlation"]].mean()
shown = decomposition_mean.copy()
shown[parts] *= 1e3
display(shown.round(3).rename(columns={c: f"{c} ×1e3" for c in parts}))

# %% [markdown]
# ## Learning curves (Whole rows)
# Validation loss (MSE, normalised labels) per epoch and fold; the marked epoch is the one kept.

# %%
curves = result.history[result.history["experiment"] == "whole"]
fig, axes = plt.subplots(1, len(config.splits), figsize=(3.6 * len(config.splits), 2.8),
                         squeeze=False, sharey=True)
for ax, split in zip(axes[0], config.splits):
    for (view, fold), curve in curves[curves["split"] == split].groupby(["view", "fold"]):
        ax.plot(curve["epoch"], curve["val_loss"], "-", color=VIEW_COLORS[view], lw=0.9,
                alpha=0.8, label=view.upper() if fold == 0 else None)
        best = curve.loc[curve["val_loss"].idxmin()]
        ax.plot(best["epoch"], best["val_loss"], "o", color=VIEW_COLORS[view], ms=3)
    ax.set_title(f"Whole, {split} split", fontsize=9)
    ax.set_xlabel("epoch")
axes[0, 0].set_ylabel("validation MSE")
axes[0, 0].legend(fontsize=7)
fig.tight_layout()
written = save_figure(fig, "train_curves")

# %% [markdown]
# ## Metrics for DVC
# `results/cv/metrics.json`: per split, row, view and metric the mean and std RMSE and the
# constant predictor's; the improvements; the bootstrap intervals (UAV against UGV, each view
# against the constant); the Whole rows' error decomposition (fold means); the probes over other
# spatial partitions; the time the stage took.

# %%
def nested(table: pd.DataFrame) -> dict:
    out: dict = {}
    for row in table.itertuples():
        cell = out.setdefault(row.split, {}).setdefault(row.experiment, {}) \
            .setdefault(row.view, {})
        cell[row.metric] = {"rmse": float(row.rmse_mean),
                            "rmse_std": None if pd.isna(row.rmse_std) else float(row.rmse_std),
                            "constant": float(row.constant_mean),
                            "terrain_mean": float(row.terrain_mean), "folds": int(row.folds)}
    return out


improvements = view_improvement(summary)
metrics = {
    "rmse": nested(summary),
    "improvement": {s: {e: {m: float(v) for m, v in g.set_index("metric")["improvement"].items()}
                        for e, g in group.groupby("experiment")}
                    for s, group in improvements.groupby("split")},
    "mean_improvement_whole": {s: float(g[g["experiment"] == "whole"]["improvement"].mean())
                               for s, g in improvements.groupby("split")},
    "bootstrap": {f"{r.split}/{r.metric}": {"improvement": r.improvement, "ci_low": r.ci_low,
                                            "ci_high": r.ci_high,
                                            "share_not_better": r.share_not_better}
                  for r in intervals.itertuples()},
    "skill_over_constant": {f"{r.split}/{r.view}/{r.metric}": {
        "skill": r.skill, "ci_low": r.ci_low, "ci_high": r.ci_high,
        "share_not_better": r.share_not_better} for r in skill.itertuples()},
    "error_decomposition": {f"{split}/{view}/{metric}": {
        "correlation": float(r["correlation"]), "excess": float(r["excess"]),
        "var_prediction": float(r["var_prediction"]), "two_cov": float(r["two_cov"])}
        for (split, metric, _, view), r in decomposition_mean.xs(
            "ResNet18", level="predictor", drop_level=False).iterrows()},
    "fold_draws": {
        "draws": int(draw_params["fold_draws"]),
        "share_all_six_below_constant": {name: float(v) for name, v in criterion_share.items()},
        "recognition_accuracy_median": {view: float(r["median"])
                                        for view, r in recognition.iterrows()},
        "cells": {f"{r.input}/{r.view}/{r.metric}": {
            "median": float(r.median), "p10": float(r.p10), "p90": float(r.p90),
            "share_below_1": float(r.share_below_1)} for r in draw_summary.itertuples()}},
    "timing": {"seconds": elapsed, "images": images, "device": device.type},
}
(paths.results_dir() / "cv" / "metrics.json").write_text(json.dumps(metrics, indent=2),
                                                         encoding="utf-8")
for split, cells_of_split in whole.groupby("split"):
    below = cells_of_split[cells_of_split["rmse_mean"] < cells_of_split["constant_mean"]]
    print(f"{split} split: the Whole row is below the constant predictor in {len(below)} of "
          f"{len(cells_of_split)} cells"
          + ("" if len(below) == len(cells_of_split) else ": not in "
             + ", ".join(f"{r.view} {r.metric}" for r in cells_of_split.itertuples()
                         if r.rmse_mean >= r.constant_mean)))
