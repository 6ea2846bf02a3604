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
#   on longer training the start at the mean cost skill (measured on the `volume` profile,
#   `docs/results.md`).
#
# What the default profile changes to fit its 7-minute CPU budget is stated in the table's
# caption; the `paper` profile runs the paper's settings (256 px, batch 256, lr 5e-5, one network
# per view and metric, every row in both split modes) on a GPU.

# %% tags=["parameters"]
from uavterrain.core.params import load_section

recompute = False  # the runner passes True (see uavterrain.core.stage)
train = load_section("train")

# %%
from uavterrain.core.stage import require_current_or_recompute

recompute = require_current_or_recompute("train", recompute)

# %%
import time

import numpy as np
import pandas as pd
from IPython.display import Markdown, display

from uavterrain.core import paths
from uavterrain.core.atomic import staged_folder
from uavterrain.core.plotting import save_figure, use_style
from uavterrain.learn import crossval, probe, scoring
from uavterrain.learn.model import select_device
from uavterrain.report import figures, metrics, paper, tables

use_style()
config = crossval.CrossValConfig.from_params(train["crossval"])
device = select_device()
data = crossval.read_crossval_data(paths.data_dir())
# the metrics data/labels.parquet holds: M_p only where every session had a battery table
metric_list = data.metrics
print(f"device {device}; {len(data.pois)} POIs; metrics {', '.join(metric_list)}; patches "
      + ", ".join(f"{v} {a.shape}" for v, a in data.arrays.items()))

# %% [markdown]
# ## Cross-validation
# Every experiment × fold × view, then the held-out predictions. Fold models (the Whole rows by
# default, `train.crossval.save_models`) go to `results/cv/models/` with their label scaler and
# held-out POI ids; they load with `torch.load(..., weights_only=True)`.

# %%
started = time.perf_counter()
if recompute:
    with staged_folder(paths.results_dir() / "cv") as out:
        (out / "models").mkdir()  # a DVC output even when no model is kept
        result = crossval.run_crossval(data, config, device, models_dir=out / "models")
        crossval.write_crossval_tables(result, out)
else:
    result = crossval.read_crossval_result(paths.results_dir() / "cv")
elapsed = time.perf_counter() - started
summary = scoring.summarise_folds(scoring.score_folds(result.predictions))
cells = tables.table1_cells(summary)
images = int(result.timings["images"].sum())
print(f"cross-validation: {elapsed:.0f} s, {images} images through the network "
      f"({images / elapsed:.0f} images/s including data loading and scoring); "
      f"{result.precision}: {result.precision_reason}")
display(result.timings.groupby(["experiment", "split", "view"])["seconds"].sum().unstack().round(1))

# %% [markdown]
# ## Table I, reproduced
# RMSE on normalised labels, mean ± std (ddof = 1) over the folds; `const.` is the constant
# predictor (the training folds' mean label) on the same held-out POIs. Better view underlined,
# bold on the Whole row.

# %%
size_px = int(data.arrays["uav"].shape[1]) if config.size_px is None else config.size_px
caption = tables.table1_caption(config, size_px, int(cells["pois"].max()), result.precision,
                                metrics=metric_list)
if recompute:
    tables.write_table1(cells, caption, paths.project_path("tables"))
display(Markdown((paths.project_path("tables") / "table1.md").read_text(encoding="utf-8")))

# %% [markdown]
# ## Next to the paper's table
# Left the paper's RMSE, right ours (random split, as in the paper), and the improvement
# $(\mathrm{UGV} - \mathrm{UAV}) / \mathrm{UGV}$ of each cell: positive when the drone's view
# predicts better. The absolute values are not comparable (other terrain, other label ranges,
# a simulator, a CPU budget); the sign and size of the improvement are the claim. A published
# metric our labels do not hold keeps its numbers, its `note` says why ours has none.

# %%
published = paper.table1()
ours_split = "random" if "random" in config.splits else config.splits[0]
ours = summary[summary["split"] == ours_split].rename(columns={"rmse_mean": "rmse"})
print(f"ours: the {ours_split} split")
side = paper.improvement_per_cell(published).merge(
    paper.improvement_per_cell(ours), on=["experiment", "metric"], how="outer",
    suffixes=("_paper", "_ours"))
for name, table in (("paper", published), ("ours", ours)):
    wide = table.pivot_table(index=["experiment", "metric"], columns="view", values="rmse")
    side = side.merge(wide.add_prefix(f"{name}_").reset_index(), on=["experiment", "metric"],
                      how="left")
display(paper.mark_not_reproduced(side, metric_list).round(4))

# %% [markdown]
# ### The abstract's 21.37 % and 37.35 %
# Both are the mean over the three metrics of the per-cell improvement, on the Whole row and on
# the Vegetation row respectively. Over the 15 terrain cells the paper's own table gives 24.12 %,
# so the text's "on average 21.37 % better on all metrics and subsets" does not match its table.

# %%
terrain_rows = tuple(e for e in published["experiment"].unique() if e != "whole")
our_terrains = tuple(e for e in ours["experiment"].unique() if e != "whole")
stated = paper.ABSTRACT_IMPROVEMENT
claims = pd.DataFrame([
    {"quantity": f"mean improvement, {name}", "paper_stated": stated[key],
     "paper_table": paper.mean_improvement(published, rows, metrics=metric_list),
     "ours": (paper.mean_improvement(ours, our_rows)
              if set(our_rows) <= set(ours["experiment"]) else np.nan)}
    for name, key, rows, our_rows in (
        ("Whole row", "whole", ("whole",), ("whole",)),
        ("Vegetation row", "vegetation", ("vegetation",), ("vegetation",)),
        ("the terrain rows' cells", "whole", terrain_rows, our_terrains))])
if set(metric_list) != set(published["metric"]):
    print(f"paper_table: the paper's cells of {', '.join(metric_list)} only, the metrics ours "
          "reproduces; paper_stated is over all three")
display(claims.style.format({c: "{:.2%}" for c in ("paper_stated", "paper_table", "ours")}))

# %% [markdown]
# ### Why the rows must be separate experiments
# For one model and one normalisation, the pooled MSE is the share-weighted mean of the terrain
# MSEs, so the pooled RMSE lies between the smallest and largest terrain RMSE. The paper's Whole
# row breaks that bound for UGV $M_z$ only: for UGV $M_\omega$ its 0.0592 lies above Mossy's
# 0.0490, so the claim that it also holds for $M_\omega$ is not
# borne out by the table. One violation suffices: the rows cannot all come from one pooled model
# under one normalisation. Below: the paper's Whole against its row extremes, then our Whole
# models scored within each terrain (in the Whole normalisation), whose pooled RMSE recomputed
# from the terrain shares matches the direct one and lies between the terrain RMSEs.

# %%
paper_wide = published.pivot_table(index=["metric", "view"], columns="experiment",
                                   values="rmse")
bound = pd.DataFrame({"paper_whole": paper_wide["whole"],
                      "min_terrain_row": paper_wide[list(terrain_rows)].min(axis=1),
                      "max_terrain_row": paper_wide[list(terrain_rows)].max(axis=1)})
bound["whole_below_every_row"] = bound["paper_whole"] < bound["min_terrain_row"]
display(bound)
display(scoring.subset_decomposition(result.predictions).round(4))

# %% [markdown]
# ## Random against spatial split (Whole row)
# The same models and protocol, folds of whole blocks of ground instead of random POIs. The gap
# is how much the paper's split rewards recognising ground already seen in training. Two
# references fitted on the same training POIs: the constant predictor and the *terrain-mean*
# predictor (the training mean of the POI's terrain: what recognising the terrain type alone,
# and nothing about the patch itself, would score). `corr` is the Pearson correlation of
# prediction and label, averaged over folds.

# %%
whole_predictions = result.predictions[result.predictions["experiment"] == "whole"]
correlation = (scoring.error_decomposition(whole_predictions)
               .groupby(["split", "view", "metric"])["correlation"].mean().rename("corr")
               .reset_index())
whole = summary[summary["experiment"] == "whole"].merge(correlation,
                                                       on=["split", "view", "metric"])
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
labels_by_poi = data.labels.set_index("poi_id")[list(metric_list)]
stats = probe.poi_statistics(data.index, data.arrays, config.ugv_max_distance_m)
held_out = whole_predictions[(whole_predictions["metric"] == metric_list[0])
                             & (whole_predictions["view"] == "uav")]
network = whole.assign(probe="ResNet18")[["view", "split", "metric", "probe",
                                          "ratio_to_constant"]]
probes = pd.concat([probe.probe_on_folds(held_out, stats, labels_by_poi), network])
display(probes.pivot_table(index=["split", "metric", "probe"], columns="view",
                           values="ratio_to_constant").round(3))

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
# score). A fourth sees the statistics beside the true terrain: it beats the true terrain alone
# only where the images carry something of the label beyond the terrain's name. Per cell: median
# ratio to the constant over the draws, its 10–90 % range, the share of draws below 1; then the
# share of draws in which *all six* Whole cells (three metrics, two views) are below the
# constant, the strictest form of the spatial criterion.

# %%
pois = crossval.paired_pois(data, config.ugv_max_distance_m)
draws = crossval.spatial_fold_draws(pois, config, train["probe"]["fold_draws"],
                                     data.patch_size_m)
over_draws = probe.probe_fold_draws_by_view(stats, pois, labels_by_poi, draws)
draw_summary = probe.summarise_fold_draws(over_draws, by=("input", "metric", "view"))
display(draw_summary.pivot_table(index=["input", "metric"], columns="view",
                                 values=["median", "p10", "p90", "share_below_1"]).round(3))
recognition = over_draws.dropna(subset=["accuracy"]).groupby("view")["accuracy"].agg(
    ["median", "min", "max"])
display(recognition.round(3).rename_axis("terrain recognised from the statistics, held out"))
criterion_share = probe.share_all_below(over_draws)
beyond_terrain = probe.share_beating(over_draws, probe.STATISTICS_AND_TERRAIN, "terrain (true)")
display(beyond_terrain.unstack("view").rename_axis(
    "share of draws: statistics + true terrain below true terrain alone"))
network_cells = whole[whole["split"] == "spatial"]
network_meets = bool((network_cells["rmse_mean"] < network_cells["constant_mean"]).all())
every = f"all {2 * len(metric_list)}"  # metrics by views: six, four without M_p
display(Markdown(
    f"Share of {len(draws)} spatial partitions in which {every} Whole cells are below the "
    "constant: " + ", ".join(f"{name} {share:.0%}" for name, share in criterion_share.items())
    + f". The networks, on draw 0 only: {every + ' below' if network_meets else 'not ' + every}."))

# %%
save_figure(figures.plot_fold_draws(over_draws, network_cells), "train_fold_draws",
            write=recompute)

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
blocks = scoring.spatial_blocks(data.pois, boot["block_m"])
intervals, skill = scoring.bootstrap_whole_row(result.predictions, blocks, config.splits,
                                               boot["n_boot"],
                                               np.random.default_rng(boot["seed"]),
                                               boot["level"])
display(intervals.round(4))

# %% [markdown]
# The same paired interval on each terrain row (the recalibrated rows of Table I), from its own
# stream of draws: the paper's vegetation question is the Vegetation row's.

# %%
row_intervals = scoring.bootstrap_terrain_rows(result.predictions, blocks, config.splits,
                                               boot["n_boot"],
                                               np.random.default_rng((boot["seed"], 1)),
                                               boot["level"])
display(row_intervals.round(4))

# %% [markdown]
# ## Does either view beat the mean? The same interval against the constant
# The question the spatial split exists to ask, with its uncertainty: per view, the skill
# $(\mathrm{RMSE_{const}} - \mathrm{RMSE_{net}}) / \mathrm{RMSE_{const}}$ of the Whole row over the
# training-mean predictor of each POI's own fold, with the same block bootstrap. An interval that
# straddles 0 means five folds of this campaign cannot tell the network from the mean.

# %%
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
decomposition = scoring.whole_row_decomposition(result.predictions)
parts = ["excess", "bias2_excess", "var_prediction", "two_cov"]
shown = decomposition.copy()
shown[parts] *= 1e3
display(shown.round(3).rename(columns={c: f"{c} ×1e3" for c in parts}))

# %% [markdown]
# ## Learning curves (Whole rows)
# Validation loss (MSE, normalised labels) per epoch and fold; the marked epoch is the one kept.

# %%
save_figure(figures.plot_validation_curves(result.history, config.splits), "train_curves",
            write=recompute)

# %% [markdown]
# ## Metrics for DVC
# `results/cv/metrics.json`: per split, row, view and metric the mean and std RMSE and the
# constant predictor's; the improvements; the bootstrap intervals (UAV against UGV, each view
# against the constant); the Whole rows' error decomposition (fold means); the probes over other
# spatial partitions; the time the stage took.

# %%
document = metrics.training_metrics(
    summary, scoring.view_improvement(summary), intervals, skill, decomposition,
    metrics.fold_draw_metrics(len(draws), criterion_share, recognition, draw_summary,
                              beyond_terrain),
    {"seconds": elapsed, "images": images, "device": device.type,
     "precision": result.precision, "precision_reason": result.precision_reason},
    row_intervals)
if recompute:
    metrics.write_metrics(document, paths.results_dir() / "cv" / "metrics.json")
for split, cells_of_split in whole.groupby("split"):
    above = [f"{r.view} {r.metric}" for r in cells_of_split.itertuples()
             if r.rmse_mean >= r.constant_mean]
    print(f"{split} split: the Whole row is below the constant predictor in "
          f"{len(cells_of_split) - len(above)} of {len(cells_of_split)} cells"
          + (f": not in {', '.join(above)}" if above else ""))
