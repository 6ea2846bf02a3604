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
# # 00 · Simulate the field campaign
#
# The Montmorency recordings of Fortin et al. (2024, Sec. III-A) are not public, so this stage
# records a virtual campaign instead: five forest sites (quarry, trails, mossy, gravel,
# vegetation), each driven in straight runs at 1.5 m/s by a simulated Clearpath Warthog, with
# turns and supervisor corrections between and during runs. It writes what the real robot would
# have written — one ROS 2 bag per session with the Warthog's topics (IMU 100 Hz, battery 10 Hz,
# wheel odometry 20 Hz, RTK odometry and NavSatFix 5 Hz) and a `session.yaml` — to `data/raw/`,
# and the simulator's ground truth (world rasters, true motion) to `data/sim_truth/`, which only
# tests and the `sim_check` stage read. Physics and sources: `docs/simulator.md`.
#
# Run by the pipeline (`dvc repro simulate`) the notebook gets `recompute=True` and records the
# campaign (minutes). Opened in JupyterLab it keeps `recompute = False`: once DVC says the stage is
# current it writes nothing; it reads what each session's truth says and shows the figures as the
# stage saved them, since the worlds and drives they are drawn from exist only in the stage's run
# (`uavterrain.core.stage`).

# %% tags=["parameters"]
from uavterrain.core.params import load_section

recompute = False  # the runner passes True (see uavterrain.core.stage)
sim = load_section("sim")

# %%
from uavterrain.core.stage import require_current_or_recompute

recompute = require_current_or_recompute("simulate", recompute)

# %%
import pandas as pd
from IPython.display import display

from uavterrain.core import paths
from uavterrain.core.plotting import save_figure, show_saved_figure, use_style
from uavterrain.sim.plots import plot_signals, plot_sites, plot_two_views, plot_visibility
from uavterrain.sim.record.campaign import record_campaign, summarise
from uavterrain.sim.record.capture import GroundCameraMount
from uavterrain.sim.record.truth import list_truth_sessions, project_truth_dir, read_truth
from uavterrain.sim.render.occlusion import measure_site_visibility
from uavterrain.sim.world.terrain import site_summary

use_style()
if recompute:
    records, campus = record_campaign(sim, paths.raw_dir(), project_truth_dir())

# %% [markdown]
# ## The sessions
# One row per session: what the world holds, how long the robot drove, and how long each part of
# the simulation took on this machine. Without `recompute`: what each session's `truth.yaml` holds.

# %%
if recompute:
    summary = summarise(records)
else:
    truth = {s: read_truth(project_truth_dir(), s)
             for s in list_truth_sessions(project_truth_dir())}
    summary = pd.DataFrame({s: {
        "site": t["site"], "world_extent_m": t["world"]["extent_m"],
        "duration_s": t["clock"]["motion_end_s"] - t["clock"]["motion_start_s"],
        "sun_elevation_deg": t["sun"]["elevation_deg"],
        "drone_clock_offset_s": t["drone_clock_offset_s"],
        "ground_camera_frames": t["ground_camera_frames"]} for s, t in truth.items()}).T
display(summary.T)

# %%
if recompute:
    display(pd.DataFrame({r.site: site_summary(r.world)["material_fraction"] for r in records})
            .fillna(0).round(3))

# %% [markdown]
# ## The sites from above
# Appearance (material albedo and canopy, lit by the surface normal) with the driven path
# coloured by what the robot was doing; below, the relief and the outline of the canopy.

# %%
if recompute:
    save_figure(plot_sites(records, campus), "sim_sites")
else:
    show_saved_figure("sim_sites")

# %% [markdown]
# ## Raw signals
# A few seconds of a straight run on each site, as the bag holds them: the z acceleration and
# the roll/pitch rates the IMU measured, and the battery power. The paper's labels (Sec. III-C)
# are made from exactly these streams; the rough sites shake more, vegetation and moss cost more
# power than packed trail.

# %%
if recompute:
    save_figure(plot_signals(records), "sim_signals")
else:
    show_saved_figure("sim_signals")

# %% [markdown]
# ## Fig. 1: the same scene from the drone and from the ground
# One moment of a straight run, as the recordings hold it: the drone's video frame (nadir, about
# 10 m up, the robot's ArUco marker on its roof) and the ground camera's JPEG from the bag at the
# nearest stamp. Both come out of the same renderer; only pose, intrinsics, resolution and rate
# differ.

# %%
if recompute:
    views = ([r for r in records if r.site == "vegetation"]
             + [r for r in records if r.site != "vegetation"][:1])
    save_figure(plot_two_views(paths.raw_dir(), views), "fig1_views")
else:
    show_saved_figure("fig1_views")

# %% [markdown]
# ## What each camera can see through the vegetation
# Every pixel traced with and without the canopy: the fraction whose ground point is really seen,
# by horizontal distance from the ground camera, and for the whole nadir frame of the drone —
# next to the Beer–Lambert gap probability exp(−G·LAD·L) for the path length L inside the canopy
# (G = 0.5). This geometry, not any per-camera noise, is what can give the aerial view its edge.

# %%
if recompute:
    vegetated = [r for r in records if r.site == "vegetation"] or records[:1]
    curve, nadir = measure_site_visibility(vegetated[0].world, vegetated[0].proprioception.truth,
                                           vegetated[0].flight, GroundCameraMount(), sim["scale"])
    save_figure(plot_visibility(curve, nadir), "sim_visibility")
    display(curve.assign(nadir_visible=nadir["visible_fraction"],
                         nadir_beer_lambert=nadir["beer_lambert"]).round(4))
else:
    show_saved_figure("sim_visibility")

# %% [markdown]
# ## The campus survey
# The unseen campus (a gravel road through a field, a log pile, a puddle, a large depression,
# rough patches) was flown in a lawnmower pattern, as a DJI mapping mission does: nadir JPEGs,
# and their RTK positions, altitudes and compass yaws in `poses.csv`. The map demo reads these.

# %%
pd.read_csv(paths.raw_dir() / "campus" / "survey" / "poses.csv").head()

# %%
print("sessions written:", sorted(p.name for p in paths.raw_dir().iterdir() if p.is_dir()))
