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
# # 01 · Ingest: raw robot recordings → tidy tables
#
# Paper Sec. III-A (data collection) and stage `ingest` of `docs/design.md`. Every session folder of
# the recordings (`data.raw_dir`: `data/raw/` when simulated; a `session.yaml` and a ROS 1 or ROS 2
# bag) is read once through the topic map of
# `params.yaml` (`ingest.topics`: role → topic, message type, field paths), and written to
# `data/interim/<session>/` as parquet tables with header stamps as the time base `t`:
# IMU (rotated into base_link by its mount), battery (discharge-positive current, power), wheel
# odometry, RTK in local ENU, camera info, and the ground camera's frame index keyed by (session,
# topic, stamp in ns); a role the bag lacks has no table. Images stay in the
# bag. The per-topic report (counts, rates, gaps, stamps out of order, duplicates, NaNs, corrupt
# frames) goes to each session's `ingest_report.json` and, combined, to the metric file
# `results/ingest_report.json`. Bad input (a missing topic, an unreadable bag, stamps stepping
# back too far, no motion) stops the stage with the session, topic and stamp named; see
# `uavterrain.ingest.bags` for what is an error and what is counted.
#
# Run by the pipeline (`dvc repro ingest`) the notebook gets `recompute=True` and writes all this.
# Opened in JupyterLab it keeps `recompute = False`: it reads the reports the stage wrote, once DVC
# says they are current, and writes nothing (`uavterrain.core.stage`).

# %% tags=["parameters"]
from uavterrain.core.params import load_section

recompute = False  # the runner passes True (see uavterrain.core.stage)
ingest = load_section("ingest")

# %%
from uavterrain.core.stage import require_current_or_recompute

recompute = require_current_or_recompute("ingest", recompute)

# %%
import matplotlib.pyplot as plt
import pandas as pd
from IPython.display import display

from uavterrain.core import paths
from uavterrain.core.plotting import save_figure, use_style
from uavterrain.ingest.bags import REPORT_FILE, ingest_sessions
from uavterrain.ingest.report import read_session_report, report_frame

if recompute:
    reports = ingest_sessions(ingest)
else:  # each session's report, as the stage wrote it beside its tables
    reports = [read_session_report(path)
               for path in sorted((paths.data_dir() / "interim").glob(f"*/{REPORT_FILE}"))]

# %% [markdown]
# ## Per-topic report, per session

# %%
for report in reports:
    print(f"{report.session}: terrain {report.meta['terrain']}, {report.bag_format} "
          f"{report.bag} ({report.bag_bytes / 1e6:.1f} MB); unmapped topics: "
          f"{sorted(report.unmapped_topics) or 'none'}")
    display(report_frame(report))
    for topic in report.topics:
        if topic.corrupt_frames:
            print(f"  {topic.topic}: {topic.corrupt_frames} corrupt frames at stamps (ns) "
                  f"{topic.corrupt_stamps_ns[:10]} ({'; '.join(topic.corrupt_reasons)})")

# %% [markdown]
# ## The IMU's mount, gravity, and where position and speed come from
# The IMU table is base_link's after the mount (`ingest.imu`); gravity, measured on the samples at
# rest, must then point within `max_gravity_tilt_deg` of +z. Position comes from RTK odometry or
# NavSatFix, else from dead reckoning; speed from wheel odometry, else from the track
# (`uavterrain.ingest.motion`).

# %%
display(pd.DataFrame({r.session: {
    "mount_rpy_deg": (r.imu_mount or {}).get("rpy_deg"),
    "mount_from": (r.imu_mount or {}).get("source"),
    "gravity_tilt_deg": (r.imu_mount or {}).get("gravity", {}).get("tilt_deg"),
    **(r.motion_sources or {})} for r in reports}).T)

# %% [markdown]
# ## Rates and the longest stamp interval of each topic
# Left: message rate (1 / median interval). Right: the longest interval as a multiple of the
# median one; above the dashed line (`gap_factor`) an interval counts as a gap.

# %%
use_style()
summary = pd.concat({r.session: report_frame(r) for r in reports}, names=["session"])
summary = summary[summary["messages"] > 1]
summary["max_over_median"] = summary["max_dt_s"] * summary["rate_hz"]
fig, (ax_rate, ax_gap) = plt.subplots(1, 2, figsize=(7.0, 2.8), sharey=True)
roles = list(dict.fromkeys(summary.index.get_level_values("role")))
sessions = list(dict.fromkeys(summary.index.get_level_values("session")))
height = 0.8 / max(len(sessions), 1)
for k, session in enumerate(sessions):
    rows = summary.loc[session].reindex(roles)
    y = [i + k * height for i in range(len(roles))]
    ax_rate.barh(y, rows["rate_hz"], height=height, label=session)
    ax_gap.barh(y, rows["max_over_median"], height=height)
ax_rate.set_xscale("log")
ax_rate.set_xlim(left=1.0)
ax_rate.set_xlabel("rate (Hz)")
ax_rate.set_yticks([i + 0.4 - height / 2 for i in range(len(roles))], roles)
ax_gap.axvline(ingest["gap_factor"], color="k", ls="--", lw=0.8)
ax_gap.set_xlabel("longest interval / median interval")
ax_rate.legend(fontsize="small")
fig.tight_layout()
save_figure(fig, "ingest_topics", write=recompute)
