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
# # 05 · Labels: what the robot felt on each patch
#
# Paper Sec. III-C and stage `labels` of `docs/design.md`. Every point of interest (POI, written by
# the `patches` stage) gets three self-supervised labels from the robot's proprioception over the
# window $W = [t - \alpha, t + \alpha]$, $2\alpha$ = robot length / speed (`robot.footprint_m`,
# `labels.speed_mps`: 1.52 m at 1.5 m/s, 1.01 s):
#
# * **vibration** $M_z = \ln(1 + B)$, $B = \int_{1}^{30} S_{a_z}(f)\,df$ the bandpower of the
#   Welch PSD of the IMU's z acceleration over $W$ (`labels.vibration`: segment length, overlap,
#   window, detrending, and the integration rule — trapezoid on the PSD interpolated onto the
#   exact band edges, or the in-band bins times their width). The band must lie below the IMU's
#   Nyquist frequency; otherwise the stage stops with an error naming both. `auto` follows each
#   session's measured IMU rate $f_s$: band $[1, \min(30, 0.8 f_s / 2)]$ Hz, one segment of
#   $\lfloor 2\alpha f_s \rfloor$ samples, half of it overlap; the summary states what each
#   session used.
# * **bumpiness** $M_\omega$: the mean over $W$ of the roll/pitch-rate norm
#   $\lVert(\omega_x, \omega_y)\rVert$ (`labels.omega_aggregation`: `mean`, or `rms`).
# * **energy** $M_p = \int_W I_b V_b\,dt$ (J): battery power interpolated onto the window's edges,
#   trapezoid rule between the 10 Hz samples, so the value does not jitter with where the window
#   falls between samples (a plain $\sum I V \Delta t$ moves by ±10 %). Only when every session
#   has a battery table: a bag recorded without the battery topic leaves $M_p$ out of the whole
#   campaign (no `m_p` columns at all), and the summary names the sessions that lack it.
#
# Each metric is then smoothed by a discretised Gaussian $\mathcal N(0, 0.5^2)$ whose unit the
# paper does not state: here **σ = 0.5 POI index steps** (0.15 m of travel at the 0.30 m POI
# spacing; weights 0.107 · 0.787 · 0.107), within a run of consecutive POIs only — a turn, a
# removed correction or a dropped POI ends the run (`labels.smoothing`). A POI whose window
# touches a gap in the IMU or battery stream (an interval over `labels.max_gap_factor` × the
# stream's median), a non-finite sample, or the end of the recording is **dropped and counted**
# below, never interpolated over. `data/labels.parquet` holds `m_z, m_omega, m_p` (smoothed) and
# their `*_raw` values per `poi_id`, less any metric whose input is absent.
#
# Run by the pipeline (`dvc repro labels`) the notebook gets `recompute=True` and writes all this.
# Opened in JupyterLab it keeps `recompute = False`: once DVC says the stage is current it reads
# `data/labels.parquet` and `results/labels_summary.json` and writes nothing
# (`uavterrain.core.stage`).

# %% tags=["parameters"]
from uavterrain.core.params import load_section

recompute = False  # the runner passes True (see uavterrain.core.stage)
labels = load_section("labels")
robot = load_section("robot")

# %%
from uavterrain.core.stage import require_current_or_recompute

recompute = require_current_or_recompute("labels", recompute)

# %%
import json

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from IPython.display import display

from uavterrain.core import paths
from uavterrain.core.plotting import TERRAIN_COLORS, save_figure, use_style
from uavterrain.dataset.labels import (
    LabelConfig,
    compute_labels,
    interim_reader,
    label_metrics,
    median_by_terrain,
    write_labels,
)

use_style()
config = LabelConfig.from_params(labels, robot)
pois = pd.read_parquet(paths.data_dir() / "pois.parquet")
summary_path = paths.results_dir() / "labels_summary.json"
read = interim_reader()
if recompute:
    result = compute_labels(pois, config, read, progress=True)
    write_labels(result.labels, paths.data_dir() / "labels.parquet")
    poi_labels, drops, report = result.labels, result.drop_counts(), result.report()
else:  # what the stage wrote: the labels, and what its summary says of them
    poi_labels = pd.read_parquet(paths.data_dir() / "labels.parquet")
    written = json.loads(summary_path.read_text(encoding="utf-8"))
    drops = pd.DataFrame([(*key.split("/", 1), n) for key, n in written["dropped"].items()],
                         columns=["session", "reason", "pois"])
    report = {"absent": written.get("absent", {}), "vibration": written.get("vibration", {})}
metrics = label_metrics(poi_labels)
print(f"window 2α = {config.window_s:.4f} s; {len(poi_labels)} of {len(pois)} POIs labelled, "
      f"{int(drops['pois'].sum())} dropped; metrics {', '.join(metrics)}")
for metric, why in report["absent"].items():
    print(f"{metric} not computed: {why['reason']}")
display(drops if len(drops) else "no POI dropped")
display(pd.DataFrame({s: {"IMU rate (Hz)": v["rate_hz"], "band (Hz)": v["band_hz"],
                          "nperseg": v["nperseg"], "noverlap": v["noverlap"]}
                      for s, v in report["vibration"].items()}).T.rename_axis("M_z settings"))

# %% [markdown]
# ## Raw signals and the metrics made from them (the right side of the paper's Fig. 2)
# A stretch of straight driving from the middle of the longest run of POIs: the IMU's $a_z$, the
# roll/pitch-rate norm and the battery power $I \cdot V$, each with its metric at every POI (dots:
# raw, line: smoothed). The shaded span is one POI's window $W$. $M_p$ is shown as the mean power
# over the window, $M_p / 2\alpha$, to share the axis with $I \cdot V$ (its panel only where
# $M_p$ was computed).

# %%
labelled = pois.merge(poi_labels, on="poi_id").sort_values(["session", "t"])
steps = labelled.groupby("session")["t"].diff()
labelled["run"] = (steps.isna() | (steps > config.smoothing.max_step_s)).cumsum()
run = labelled[labelled["run"] == labelled["run"].value_counts().idxmax()]
session = run["session"].iloc[0]
t_mid = run["t"].iloc[len(run) // 2]
span = (t_mid - 5.0, t_mid + 5.0)
imu = read(session, "imu")
shown = run[(run["t"] >= span[0]) & (run["t"] <= span[1])]

panels = [
    (imu, imu["az"], "$a_z$ (m/s²)", "m_z", "$M_z$"),
    (imu, np.hypot(imu["wx"], imu["wy"]), r"$\|(\omega_x, \omega_y)\|$ (rad/s)", "m_omega",
     r"$M_\omega$ (rad/s)"),
]
if "m_p" in metrics:
    battery = read(session, "battery")
    panels.append((battery, battery["current_a"] * battery["voltage_v"], r"$I \cdot V$ (W)",
                   "m_p", r"$M_p / 2\alpha$ (W)"))
fig, axes = plt.subplots(len(panels), 1, figsize=(7.0, 2.0 * len(panels)), sharex=True)
for ax, (table, values, ylabel, metric, mlabel) in zip(axes, panels):
    keep = ((table["t"] >= span[0]) & (table["t"] <= span[1])).to_numpy()
    ax.plot(table["t"][keep] - span[0], np.asarray(values)[keep], color="0.55", lw=0.7)
    ax.set_ylabel(ylabel)
    scale = 1.0 / config.window_s if metric == "m_p" else 1.0
    target = ax if metric in ("m_omega", "m_p") else ax.twinx()
    target.plot(shown["t"] - span[0], shown[f"{metric}_raw"] * scale, ".", color="C0", ms=3,
                label=f"{mlabel} raw")
    target.plot(shown["t"] - span[0], shown[metric] * scale, "-", color="C1", lw=1.2,
                label=f"{mlabel} smoothed")
    if target is not ax:
        target.set_ylabel(mlabel)
    target.legend(loc="upper right", fontsize=7)
    ax.axvspan(t_mid - span[0] - config.window_s / 2, t_mid - span[0] + config.window_s / 2,
               color="C2", alpha=0.15)
axes[0].set_title(f"{session}: {len(shown)} POIs over {span[1] - span[0]:.0f} s", fontsize=9)
axes[-1].set_xlabel("time (s)")
fig.tight_layout()
save_figure(fig, "labels_signals", write=recompute)

# %% [markdown]
# ## Label distributions per terrain
# One box per terrain (the rows of Table I) and metric, smoothed labels; whiskers at the 5th and
# 95th percentiles. $M_p$ in joules per robot length.

# %%
terrains = [t for t in TERRAIN_COLORS if t in set(labelled["terrain"])]
terrains += sorted(set(labelled["terrain"]) - set(terrains))
names = {"m_z": "$M_z$", "m_omega": r"$M_\omega$ (rad/s)", "m_p": "$M_p$ (J)"}
fig, axes = plt.subplots(1, len(metrics), figsize=(3.0 * len(metrics), 3.0))
for ax, metric in zip(axes, metrics):
    data = [labelled.loc[labelled["terrain"] == t, metric].to_numpy() for t in terrains]
    boxes = ax.boxplot(data, whis=(5, 95), showfliers=False, patch_artist=True)
    for patch, terrain in zip(boxes["boxes"], terrains):
        patch.set_facecolor(TERRAIN_COLORS.get(terrain, "0.7"))
    ax.set_xticks(range(1, len(terrains) + 1), terrains, rotation=35, ha="right")
    ax.set_title(names[metric], fontsize=9)
fig.tight_layout()
save_figure(fig, "labels_distributions", write=recompute)

# %% [markdown]
# ## Medians per terrain
# Smoothed and raw; `power_w` is $M_p / 2\alpha$, the mean electrical power over a window (where
# $M_p$ was computed).

# %%
medians = median_by_terrain(poi_labels, pois)
if "m_p" in metrics:
    medians["power_w"] = medians["m_p"] / config.window_s
display(medians.round(4))
display(median_by_terrain(poi_labels, pois, suffix="_raw").round(4))
if recompute:
    summary = {
        "window_s": config.window_s,
        "pois": len(pois), "labelled": len(poi_labels),
        "dropped": {f"{r.session}/{r.reason}": int(r.pois) for r in drops.itertuples()},
        "medians": {t: {k: float(v) for k, v in row.items()} for t, row in medians.iterrows()},
        **report,
    }
    summary_path.parent.mkdir(parents=True, exist_ok=True)
    summary_path.write_text(json.dumps(summary, indent=2), encoding="utf-8")
for terrain in ("vegetation", "mossy") if "m_p" in metrics else ():
    if {terrain, "trails"} <= set(medians.index):
        ratio = medians.loc[terrain, "m_p"] / medians.loc["trails", "m_p"]
        print(f"median energy {terrain} / trails: {ratio:.2f}")
