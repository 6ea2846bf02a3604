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
# # 03 · Sync: the robot's attitude and the drone's clock
#
# Paper Sec. III-B and stage `sync` of `docs/design.md`. Two things every later stage needs:
#
# **Attitude.** The ground-camera patches are projected onto a locally flat ground, which needs
# the robot's roll and pitch, ${}^G R_T(t)$. As in the paper they come from a Madgwick filter
# (`ahrs.filters.Madgwick`, gyroscope + accelerometer at 100 Hz) started from the gravity seen
# while the robot waits; unlike the paper (which does not say), the accelerations that wheel
# odometry implies (braking, turning) are taken out of the accelerometer first
# (`sync.attitude.compensate_acceleration`). Written to `data/attitude/<session>.parquet` —
# not under `data/interim/`, which is the ingest stage's DVC output.
#
# **Drone clock.** The paper synchronised each drone video by hand, from the frame where the
# robot starts moving: at 30 fps that is ±17 ms at best, and it needs a person per video. Here
# the offset `t_robot = t_drone + offset_s` is estimated: the ArUco marker on the robot's roof is
# tracked through the video, the drone's own motion is removed by registering the ground between
# frames, and the offset that best aligns the marker's ground track with the RTK track, and the
# marker's angle with the gyro's heading, is found to a fraction of a frame
# (`uavterrain.sync`). Each session reports its standard error, residuals and frame counts; a
# session that cannot be synchronised is written as failed with its reason.
#
# Run by the pipeline (`dvc repro sync`) the notebook gets `recompute=True` and writes all this.
# Opened in JupyterLab it keeps `recompute = False`: once DVC says the stage is current it reads
# `data/attitude/` and `data/sync.yaml` and writes nothing; the aligned tracks and cost curves,
# which only the stage's run holds, are shown as it saved them (`uavterrain.core.stage`).

# %% tags=["parameters"]
from uavterrain.core.params import load_section

recompute = False  # the runner passes True (see uavterrain.core.stage)
sync = load_section("sync")
robot = load_section("robot")

# %%
from uavterrain.core.stage import require_current_or_recompute

recompute = require_current_or_recompute("sync", recompute)

# %%
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import yaml
from IPython.display import display

from uavterrain.core import paths
from uavterrain.core.plotting import save_figure, show_saved_figure, use_style
from uavterrain.sync import fine_cost, sync_sessions
from uavterrain.sync.attitude import (
    attitude_path,
    interim_sessions,
    read_attitude,
    roll_pitch_from_quaternions,
    write_attitudes,
)
from uavterrain.sync.config import SYNC_FILE

use_style()
if recompute:
    attitude_files = write_attitudes(sync["attitude"], robot)
    results = sync_sessions(sync, robot)
    table = pd.DataFrame({r.session: r.to_dict() for r in results}).T
else:  # what the stage wrote: one attitude table per ingested session, and data/sync.yaml
    attitude_files = {session: attitude_path(session) for session in interim_sessions()}
    written = yaml.safe_load((paths.data_dir() / SYNC_FILE).read_text(encoding="utf-8"))
    table = pd.DataFrame(written["sessions"]).T

# %% [markdown]
# ## Attitude
# Roll and pitch from the Madgwick filter over the first 35 s of driving of each session,
# beside the attitude the IMU itself published (the MTi's own filter, when the bag has it).

# %%
sessions = sorted(attitude_files)
fig, axes = plt.subplots(len(sessions), 1, figsize=(7.0, 1.6 * len(sessions)), sharex=True,
                         squeeze=False)
for ax, session in zip(axes[:, 0], sessions):
    attitude = read_attitude(session)
    imu = pd.read_parquet(paths.data_dir() / "interim" / session / "imu.parquet")
    wheel = pd.read_parquet(paths.data_dir() / "interim" / session / "wheel_odom.parquet")
    # the drive starts where the track is first fast enough for the clock estimate to use
    moving_speed = np.abs(wheel["v"].to_numpy()) > sync["offset"]["min_speed_mps"]
    moving = wheel["t"].iloc[int(np.argmax(moving_speed))]
    stretch = (attitude["t"] >= moving - 5) & (attitude["t"] <= moving + 35)
    t = attitude["t"][stretch] - moving
    ax.plot(t, np.degrees(attitude["roll_rad"][stretch]), label="roll (Madgwick)")
    ax.plot(t, np.degrees(attitude["pitch_rad"][stretch]), label="pitch (Madgwick)")
    if {"qx", "qy", "qz", "qw"} <= set(imu.columns):
        roll, pitch = roll_pitch_from_quaternions(imu[["qw", "qx", "qy", "qz"]].to_numpy())
        keep = ((imu["t"] >= moving - 5) & (imu["t"] <= moving + 35)).to_numpy()
        ax.plot(imu["t"][keep] - moving, np.degrees(roll[keep]), "k:", lw=0.7, label="IMU's own")
        ax.plot(imu["t"][keep] - moving, np.degrees(pitch[keep]), "k:", lw=0.7)
    ax.set_ylabel(f"{session}\n(deg)")
axes[0, 0].legend(ncol=3, loc="upper right")
axes[-1, 0].set_xlabel("time since the robot starts to drive (s)")
fig.tight_layout()
save_figure(fig, "attitude", write=recompute)

# %% [markdown]
# ## Drone clock offsets
# One row per session: the offset and its standard error, the residuals of both channels, how
# many frames saw the marker and how many the fit used, and each channel's own offset (they
# must agree). `failed` rows carry their reason instead of a number.

# %%
display(table.drop(columns=["method"]))
for session, row in table.iterrows():
    if row["status"] != "ok":
        print(f"{session}: FAILED — {row['reason']}")

# %% [markdown]
# ## Aligned tracks and cost curves
# Top: the RTK track (grey) and the marker's ground track mapped onto it at the estimated
# offset (one similarity per window). Middle: the coarse cost over every candidate offset
# (1 at the best). Bottom: the fine cost near the minimum, in milliseconds from the estimate.

# %%
if recompute:
    shown = [r for r in results if r.estimate is not None]
    fig, axes = plt.subplots(3, max(len(shown), 1), figsize=(2.4 * max(len(shown), 1), 6.4),
                             squeeze=False)
    for col, r in enumerate(shown):
        e, ax_track, ax_coarse, ax_fine = r.estimate, *axes[:, col]
        ax_track.plot(r.motion.rtk_xy[:, 0], r.motion.rtk_xy[:, 1], color="0.6", lw=0.8)
        if "track" in e.channels:
            model = e.channels["track"].model
            ax_track.plot(model[:, 0], model[:, 1], ".", ms=3, color="C0")
        ax_track.set_aspect("equal")
        ax_track.set_title(f"{r.session}: {r.status}\n"
                           f"{e.offset_s:.3f} ± {e.stderr_s * 1e3:.0f} ms", fontsize=7)
        ax_track.set_xlabel("east (m)")
        ax_coarse.semilogy(e.grid_s - e.offset_s, e.grid_cost)
        ax_coarse.set_xlabel("offset − estimate (s)")
        d = np.linspace(-0.15, 0.15, 61)
        ax_fine.plot(d * 1e3, fine_cost(e, r.track, r.motion, e.offset_s + d))
        ax_fine.axvspan(-e.stderr_s * 1e3, e.stderr_s * 1e3, color="C1", alpha=0.2)
        ax_fine.set_xlabel("offset − estimate (ms)")
    axes[0, 0].set_ylabel("north (m)")
    axes[1, 0].set_ylabel("coarse cost")
    axes[2, 0].set_ylabel("Σ SSE/σ²")
    fig.tight_layout()
    save_figure(fig, "sync")
else:  # the tracks and cost curves exist only in the stage's run: the figure it saved
    show_saved_figure("sync")

# %%
print("sessions synchronised:", int((table["status"] == "ok").sum()), "of", len(table))
if recompute:
    print(f"tracking + alignment time per session: "
          f"{', '.join(f'{r.session} {r.seconds:.1f} s' for r in results)}")
