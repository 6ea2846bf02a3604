"""The ``sync`` section of params.yaml, the stage's file names and its error."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from uavterrain.core.params import ParamsError, read_number, read_value, require_keys
from uavterrain.core.robot import RobotConfig
from uavterrain.sync.errors import SyncError

VIDEO_FILE, VIDEO_META = "drone/video.mp4", "drone/video.yaml"


SYNC_FILE = "sync.yaml"


METHOD = ("ArUco marker in ground-registered drone frames (ORB + MAGSAC homography, LK refined, "
          "height-corrected) aligned over the offset with the RTK track (similarity per window) "
          "and the gyro heading (constant per window)")




@dataclass(frozen=True)
class SyncConfig:
    """``params.yaml`` ``sync`` (its ``attitude`` part belongs to
    :mod:`uavterrain.sync.attitude`)."""

    marker_dictionary: str        # cv2.aruco predefined name, or an OpenCV dictionary file
                                  # (relative to the project root): sync.marker
    marker_id: int
    marker_side_m: float          # black square, border included
    marker_height_m: float        # marker plane above the ground at rest
    upsample: int                 # retry factor for frames where the marker is not found
    mask_radius_m: float          # ground registration ignores this disc around the marker
    max_features: int             # ORB features per frame
    min_inliers: int              # a registration with fewer homography inliers fails
    keyframe_overlap: float       # a new keyframe when less of the old one stays in view
    ransac_threshold_m: float     # homography inlier threshold, as a ground distance
    window_s: float               # each window of the track gets its own similarity
    coarse_step_s: float          # grid step of the coarse offset search
    min_speed_mps: float          # marker speed above which a frame counts as moving
    min_motion_overlap: float     # share of the moving frames an offset must keep in the RTK span
    min_frames: int               # fewest aligned frames for an estimate
    max_residual_m: float         # a track channel whose RMS is above this is left out
    max_heading_residual_deg: float  # likewise for the heading channel
    max_stderr_s: float           # an estimate less certain than this fails
    max_ambiguity: float          # best / second-best basin cost above this fails

    @classmethod
    def from_params(cls, section: Mapping[str, Any], robot: Mapping[str, Any]) -> SyncConfig:
        """``section``: params ``sync``; ``robot``: params ``robot`` (the marker's geometry)."""
        integers = ("upsample", "max_features", "min_inliers", "min_frames")
        groups = {"marker": ("upsample",),
                  "registration": ("mask_radius_m", "max_features", "min_inliers",
                                   "keyframe_overlap", "ransac_threshold_m"),
                  "offset": ("window_s", "coarse_step_s", "min_speed_mps", "min_motion_overlap",
                             "min_frames", "max_residual_m", "max_heading_residual_deg",
                             "max_stderr_s", "max_ambiguity")}
        try:
            marker = RobotConfig.from_params(robot).marker
        except ParamsError as err:
            raise SyncError(str(err)) from err
        values: dict[str, Any] = {"marker_dictionary": marker.dictionary,
                                  "marker_id": marker.id, "marker_side_m": marker.side_m,
                                  "marker_height_m": marker.height_m}
        for group, keys in groups.items():
            where = f"sync.{group}"
            part = require_keys(read_value(section, group, "sync", SyncError), keys, where,
                                SyncError)
            for key in keys:
                values[key] = read_number(part, key, where, integer=key in integers,
                                          error=SyncError)
        return cls(**values)
