"""The drone video's clock offset to the robot clock, found from the robot's ArUco marker.

The paper synchronised the drone video by hand, from the frame where the robot starts to move.
Here it is automatic and sub-frame, even at 0.5–1 fps:

1. Marker: the ArUco marker (DICT_4X4_50 id 0, 0.35 m side) is detected in every frame of
   ``data/raw/<session>/drone/video.mp4`` (retried on a 2× upsampled frame: at low resolution
   a module is about two pixels); frames without it are counted.
2. Ego-motion: the drone lags behind the robot and drifts in the wind, so the marker's image
   motion is the robot's minus the drone's. Each frame is registered onto a keyframe (else the
   previous frame) through the ground, the robot masked out: ORB matches and a MAGSAC homography,
   refined by pyramidal Lucas–Kanade. Chaining puts every marker position in one ground-fixed
   image frame; a broken chain starts a new segment.
3. Parallax and metres: the marker is 0.83 m above the ground, so its ground-plane image point
   is pulled toward the nadir by ``h / A`` (``A``: camera height above the ground, from the
   marker's 1.4 m perimeter at depth ``A − h``); metres per pixel come from the same perimeter.
4. Evidence, two channels, both against robot-clock data at ``t_drone + δ``:
   *track*: the marker's ground track against the RTK track (interpolated), after a
   least-squares 2-D similarity (rotation, translation, scale) per piece of track;
   *heading*: the marker's angle in the image against the heading integrated from the IMU's
   z rate, after a constant per piece. Pieces are ``window_s`` windows of each registration
   segment: over a monocular chain on uneven ground, rotation and scale drift by about a degree
   and a few per cent per minute, and the heading reference (drone yaw, gyro bias) drifts too.
   The robot moves 1.5 m/s and spot-turns at 0.6 rad/s, so either misfit resolves milliseconds.
5. Offset: a coarse grid over every offset that keeps the moving part of the track inside the
   RTK recording (each channel's RMS relative to its best), then a bounded 1-D minimisation of
   Σ SSE/σ² with each channel's σ re-estimated from its residuals and gross outliers dropped.
6. Confidence: residual RMS (m, deg), frames used, fitted scale, both channels' own offsets, and
   a standard error from the cost curvature (Gauss–Newton, inflated for correlated residuals).
   A session that fails a check (too few frames, ambiguous minimum, large standard error,
   channels that disagree) is reported as failed with its reason, never as a silent number.

Time convention (docs/design.md): ``t_robot = t_drone + offset_s``. Output: ``data/sync.yaml``.
This module knows nothing of the simulator: it reads ``data/raw`` and ``data/interim`` only.
"""

from uavterrain.sync.attitude import (
    ATTITUDE_COLUMNS,
    GAP_FACTOR,
    IMU_COLUMNS,
    ODOM_COLUMNS,
    AttitudeConfig,
    AttitudeError,
    attitude_of_tables,
    attitude_path,
    estimate_attitude,
    interim_sessions,
    kinematic_acceleration,
    quaternion_from_gravity,
    read_attitude,
    roll_pitch_from_gravity,
    roll_pitch_from_quaternions,
    rotation_ground_robot,
    write_attitudes,
)
from uavterrain.sync.clock import (
    BASIN_S,
    CHANNELS,
    COARSE_MAX_FRAMES,
    MAX_RECENTRE,
    MIN_PIECE_FRAMES,
    OUTLIER_FACTOR,
    PRIOR_SIGMA,
    SIGMA_FLOOR,
    ChannelFit,
    OffsetEstimate,
    RobotMotion,
    check_estimate,
    estimate_offset,
    fine_cost,
    fit_heading,
    fit_track,
    moving_frames,
    track_pieces,
    yaw_from_gyro,
)
from uavterrain.sync.config import (
    METHOD,
    SYNC_FILE,
    VIDEO_FILE,
    VIDEO_META,
    SyncConfig,
)
from uavterrain.sync.errors import (
    SyncError,
)
from uavterrain.sync.marker import (
    detect_marker,
    detect_marker_near,
    make_marker_detector,
    marker_angle_rad,
    marker_perimeter_px,
    read_marker_dictionary,
)
from uavterrain.sync.registration import (
    NOMINAL_ALTITUDE_M,
    GroundRegistration,
    MarkerTrack,
    fit_similarity,
    track_marker,
)
from uavterrain.sync.sessions import (
    SessionSync,
    read_clock_offset,
    read_robot_motion,
    sync_session,
    sync_sessions,
    write_sync_yaml,
)
from uavterrain.sync.video import (
    DroneVideo,
    iter_gray_frames,
    read_drone_video,
)

__all__ = [
    "ATTITUDE_COLUMNS",
    "AttitudeConfig",
    "AttitudeError",
    "BASIN_S",
    "CHANNELS",
    "COARSE_MAX_FRAMES",
    "ChannelFit",
    "DroneVideo",
    "GAP_FACTOR",
    "GroundRegistration",
    "IMU_COLUMNS",
    "MAX_RECENTRE",
    "METHOD",
    "MIN_PIECE_FRAMES",
    "MarkerTrack",
    "NOMINAL_ALTITUDE_M",
    "ODOM_COLUMNS",
    "OUTLIER_FACTOR",
    "OffsetEstimate",
    "PRIOR_SIGMA",
    "RobotMotion",
    "SIGMA_FLOOR",
    "SYNC_FILE",
    "SessionSync",
    "SyncConfig",
    "SyncError",
    "VIDEO_FILE",
    "VIDEO_META",
    "attitude_of_tables",
    "attitude_path",
    "check_estimate",
    "detect_marker",
    "detect_marker_near",
    "estimate_attitude",
    "estimate_offset",
    "fine_cost",
    "fit_heading",
    "fit_similarity",
    "fit_track",
    "interim_sessions",
    "iter_gray_frames",
    "kinematic_acceleration",
    "make_marker_detector",
    "read_marker_dictionary",
    "marker_angle_rad",
    "marker_perimeter_px",
    "moving_frames",
    "quaternion_from_gravity",
    "read_attitude",
    "read_clock_offset",
    "read_drone_video",
    "read_robot_motion",
    "roll_pitch_from_gravity",
    "roll_pitch_from_quaternions",
    "rotation_ground_robot",
    "sync_session",
    "sync_sessions",
    "track_marker",
    "track_pieces",
    "write_attitudes",
    "write_sync_yaml",
    "yaw_from_gyro",
]
