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
# # 02 · Calibration: camera → robot extrinsics from a chessboard on the ground
#
# Paper Sec. III-B ("Patch Extraction"): the ground camera's images are projected to a bird's-eye
# view through the ground plane, which needs the rigid transform ${}^R_C\mathbf{T}$ between the
# camera's optical frame $C$ and the robot's base link $R$. The paper finds it "by placing a
# chessboard on a flat ground in front of the robot". Here the robot stands at rest and the board
# is laid at several placements in front of it; each placement's position and yaw in base_link
# was taped in the field (`data/raw/calibration/capture.yaml`).
#
# In every image the board's inner corners are detected (`cv2.findChessboardCorners`, refined by
# `cv2.cornerSubPix`, each corner's window a fraction of its local spacing) and its pose is solved
# with `cv2.solvePnP` from the intrinsics: given in the file `capture.yaml` names (ROS camera_info
# or OpenCV FileStorage), or, with `calibration.intrinsics: calibrate`, calibrated from the
# captures by `cv2.calibrateCamera` (its RMS and per-view errors go to the output). A board on the
# ground fixes the camera's height, roll and pitch by itself; x, y and yaw come only from the
# tape. Since the camera never moves between captures, one transform must explain every board: it
# is solved jointly over all of them, each board allowed a small in-plane correction (x, y, yaw)
# held to the tape's stated accuracy. The result, the intrinsics, the reprojection errors, the
# per-placement spread and the captures skipped go to `data/calibration.yaml` for the patch
# extraction stage (`uavterrain.calib.extrinsics` has the details, `uavterrain.calib.corners` and
# `uavterrain.calib.intrinsics` the detection and the camera).
#
# Run by the pipeline (`dvc repro calibration`) the notebook gets `recompute=True` and writes
# `data/calibration.yaml` and the figure. Opened in JupyterLab it keeps `recompute = False`: once
# DVC says the stage is current it reads `data/calibration.yaml` and writes nothing; the boards
# are still detected (seconds, nothing written) to draw the corners (`uavterrain.core.stage`).

# %% tags=["parameters"]
from uavterrain.core.params import load_section

recompute = False  # the runner passes True (see uavterrain.core.stage)
calibration = load_section("calibration")

# %%
from uavterrain.core.stage import require_current_or_recompute

recompute = require_current_or_recompute("calibration", recompute)

# %%
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import yaml

from uavterrain.calib import (
    Settings,
    board_transform,
    calibrate,
    calibration_document,
    project,
    read_capture_image,
    write_calibration,
)
from uavterrain.core import paths
from uavterrain.core.plotting import save_figure, use_style

# the captures of the recordings the stages read (params data.raw_dir; data/raw when simulated)
source = (paths.raw_dir() / "calibration").relative_to(paths.ROOT).as_posix()
target = paths.project_path("data/calibration.yaml")
result = calibrate(paths.project_path(source), Settings.from_params(calibration))
if recompute:
    document = calibration_document(result, source)
    write_calibration(result, target, source)
else:  # the tables below show what the stage wrote
    document = yaml.safe_load(target.read_text(encoding="utf-8"))
print(f"{'wrote' if recompute else 'read'} {target}: {document['captures']['used']} captures "
      f"used, {document['captures']['skipped']} skipped")
for skip in document["captures"]["skipped_files"]:
    print(f"  skipped {skip['image']}: {skip['reason']}")

# %% [markdown]
# ## The extrinsics
# `mount`: the camera centre in base_link and the roll, pitch, yaw of its viewing direction
# (REP 103: a positive pitch looks down); `mount_standard_error`: formal 1σ of the joint solve;
# `mount_tape_only`: one PnP over all boards at exactly their taped placements, for comparison.

# %%
pd.DataFrame({k: document[k] for k in ("mount", "mount_standard_error",
                                       "mount_tape_only")}).round(4)

# %% [markdown]
# ## Per capture
# Each board's own estimate (its PnP pose combined with its taped placement), the reprojection
# error of the joint model (`rms_px`) and of the board's own pose (`board_rms_px`), and the
# correction of the taped placement that the joint solve found.

# %%
per_capture = pd.json_normalize(document["per_capture"]).set_index("image")
per_capture.round(4)

# %% [markdown]
# ## Detected corners and their reprojection
# Top: a few captures, with the detected corners (circles) and the corners reprojected through
# the joint solution (crosses), cropped around the board. Bottom: the camera height, pitch and
# roll that each placement alone implies (dots), against the joint solution (line, with its
# formal ±1σ band) and the plain PnP over the taped placements (dashed).

# %%
use_style()
shown = result.views[:: max(1, len(result.views) // 3)][:3]
fig = plt.figure(figsize=(7.0, 4.8))
grid = fig.add_gridspec(2, 3, height_ratios=[1.0, 1.1])
T_cam_base = np.linalg.inv(result.T_base_cam)
board, intrinsics = result.captures.board, result.captures.intrinsics
for k, view in enumerate(shown):
    ax = fig.add_subplot(grid[0, k])
    c = view.capture
    T = T_cam_base @ board_transform(c.x_m + view.correction[0], c.y_m + view.correction[1],
                                     c.yaw_deg + view.correction[2], board.thickness_m)
    uv = project(board.corners_board(), T, intrinsics)
    ax.imshow(read_capture_image(c.image))
    ax.plot(*view.corners_px.T, "o", ms=4, mfc="none", mec="#1b6ca8", mew=0.8, label="detected")
    ax.plot(*uv.T, "+", ms=5, color="#d95f02", mew=0.8, label="reprojected (joint)")
    lo = np.maximum(view.corners_px.min(axis=0) - 30, -0.5)
    hi = np.minimum(view.corners_px.max(axis=0) + 30, [intrinsics.width - 0.5,
                                                        intrinsics.height - 0.5])
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(hi[1], lo[1])
    ax.set_title(f"{c.name.split('/')[-1]}: {view.rms_px:.2f} px RMS", fontsize="small")
    ax.set_xticks([])
    ax.set_yticks([])
    ax.grid(False)
handles, labels = fig.axes[0].get_legend_handles_labels()
quantities = [("height_m", "height (mm)", 1000.0), ("pitch_deg", "pitch (deg)", 1.0),
              ("roll_deg", "roll (deg)", 1.0)]
for k, (key, label, unit) in enumerate(quantities):
    ax = fig.add_subplot(grid[1, k])
    ax.plot(np.arange(len(per_capture)), per_capture[key] * unit, "o", ms=4, color="#1b6ca8",
            label="one placement")
    joint, se = document["mount"][key] * unit, document["mount_standard_error"][key] * unit
    ax.axhspan(joint - se, joint + se, color="0.85", lw=0, label="joint ±1σ")
    ax.axhline(joint, color="k", lw=0.8, label="joint")
    ax.axhline(document["mount_tape_only"][key] * unit, color="k", lw=0.8, ls="--",
               label="PnP at taped placements")
    ax.set_xlabel("capture")
    ax.set_ylabel(label)
more_handles, more_labels = ax.get_legend_handles_labels()
fig.legend(handles + more_handles, labels + more_labels, loc="lower center", ncol=3,
           fontsize="x-small", frameon=False)
fig.tight_layout(rect=(0, 0.07, 1, 1))
save_figure(fig, "calibration", write=recompute)

# %%
pd.DataFrame(document["spread"]).T.round(4)
