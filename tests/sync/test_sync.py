"""The drone clock offset: sub-frame recovery of a known shift from synthetic tracks, the checks
that turn a bad estimate into a reported failure, and a small rendered session end to end."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pandas as pd
import pytest
import yaml

from uavterrain.sync import (
    MarkerTrack,
    RobotMotion,
    SyncConfig,
    SyncError,
    check_estimate,
    estimate_offset,
    marker_angle_rad,
    read_clock_offset,
    sync_sessions,
    yaw_from_gyro,
)

from warthog import ROBOT

#: the ``sync`` section proposed for params.yaml, minus ``attitude`` (tests/test_attitude.py)
SECTION = {
    "marker": {"upsample": 2},
    "registration": {"mask_radius_m": 1.6, "max_features": 1500, "min_inliers": 20,
                     "keyframe_overlap": 0.6, "ransac_threshold_m": 0.05},
    "offset": {"window_s": 20.0, "coarse_step_s": 0.1, "min_speed_mps": 0.3,
               "min_motion_overlap": 0.9, "min_frames": 8, "max_residual_m": 0.25,
               "max_heading_residual_deg": 5.0, "max_stderr_s": 0.05, "max_ambiguity": 0.5},
}
CONFIG = SyncConfig.from_params(SECTION, ROBOT)
SHIFT_S = 3.217  # t_robot = t_drone + SHIFT_S


def drive_profile(rate_hz: float = 100.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, speed, yaw rate) of a robot that waits, then drives runs with spot turns between."""
    knots_t, knots_v, knots_w = [0.0, 5.0], [0.0, 0.0], [0.0, 0.0]
    t = 5.0
    for turn_rad in (1.2, -2.0, 0.7, 2.6, -1.1):
        # accelerate at 0.6 m/s², cruise, brake, pause, turn at 0.6 rad/s, pause
        for dt, v, w in ((2.5, 1.5, 0), (6.0, 1.5, 0), (2.5, 0, 0), (0.5, 0, 0),
                         (0.3, 0, 0.6 * np.sign(turn_rad)),
                         (abs(turn_rad) / 0.6 - 0.3, 0, 0.6 * np.sign(turn_rad)),
                         (0.3, 0, 0), (0.5, 0, 0)):
            t += dt
            knots_t.append(t), knots_v.append(v), knots_w.append(w)
    knots_t.append(t + 5), knots_v.append(0.0), knots_w.append(0.0)
    time = np.arange(0.0, knots_t[-1], 1 / rate_hz)
    return time, np.interp(time, knots_t, knots_v), np.interp(time, knots_t, knots_w)


def corners_at(angle_rad: np.ndarray, centre_px: np.ndarray, side_px: float = 24.0) -> np.ndarray:
    """(N, 4, 2) ArUco-ordered corners whose :func:`marker_angle_rad` is ``angle_rad``."""
    edge = side_px * np.column_stack([np.cos(angle_rad), -np.sin(angle_rad)])
    normal = np.column_stack([-edge[:, 1], edge[:, 0]])
    c0 = centre_px - (edge + normal) / 2
    return np.stack([c0, c0 + edge, c0 + edge + normal, c0 + normal], axis=1)


def synthetic_session(rng: np.random.Generator, fps: float = 1.0, t_robot0: float = 1000.0,
                      noise_m: float = 0.01) -> tuple[MarkerTrack, RobotMotion]:
    """A marker track (drone clock, a similarity away from ENU) and the robot's RTK and gyro."""
    t, speed, rate = drive_profile()
    yaw = 0.4 + yaw_from_gyro(t, rate)
    xy = np.column_stack([np.cumsum(speed * np.cos(yaw)), np.cumsum(speed * np.sin(yaw))]) / 100
    t = t + t_robot0
    rtk = slice(None, None, 20)  # 5 Hz
    wz = rate + 0.001 + rng.normal(0, 0.003, len(t))
    motion = RobotMotion(t[rtk], xy[rtk] + rng.normal(0, 0.01, xy[rtk].shape), t,
                         yaw_from_gyro(t, wz))
    t_drone = 77.0 + np.arange(0, t[-1] - t_robot0 + 6, 1 / fps)
    t_true = t_drone + (t_robot0 - 77.0 + SHIFT_S - 4.0)  # the video starts ~4 s early
    at = np.clip(t_true, t[0], t[-1])
    z = np.interp(at, t, xy[:, 0]) + 1j * np.interp(at, t, xy[:, 1])
    z_image = 0.97 * np.exp(1j * np.radians(-35.0)) * z + (3 - 2j)
    z_image += noise_m * (rng.standard_normal(len(z)) + 1j * rng.standard_normal(len(z)))
    angle = np.interp(at, t, yaw) - np.radians(20.0) + rng.normal(0, np.radians(0.5), len(at))
    n = len(t_drone)
    track = MarkerTrack(t_drone, corners_at(angle, np.full((n, 2), 240.0)),
                        np.column_stack([z_image.real, z_image.imag]), np.zeros(n, int),
                        np.full(n, 10.0))
    return track, motion


def true_offset(track: MarkerTrack) -> float:
    return 1000.0 - 77.0 + SHIFT_S - 4.0


def test_marker_angle_follows_the_corners() -> None:
    angles = np.radians([0.0, 30.0, -100.0, 179.0])
    np.testing.assert_allclose(marker_angle_rad(corners_at(angles, np.zeros((4, 2)))), angles)


def test_known_shift_is_recovered_to_a_fraction_of_the_frame_interval() -> None:
    track, motion = synthetic_session(np.random.default_rng(5))
    estimate = estimate_offset(track, motion, CONFIG)
    error = estimate.offset_s - true_offset(track)
    assert abs(error) < 0.05
    assert abs(error) < 5 * estimate.stderr_s < 0.05
    assert check_estimate(estimate, CONFIG) == []
    for channel, (offset, _stderr) in estimate.alone_s.items():
        assert abs(offset - true_offset(track)) < 0.05, channel
    assert abs(estimate.channels["track"].scale - 1 / 0.97) < 0.01
    assert estimate.channels["track"].rms < 0.03


def test_each_channel_alone_recovers_the_shift() -> None:
    """The track without turns' help (heading scrambled) and the heading without a track."""
    track, motion = synthetic_session(np.random.default_rng(6))
    no_heading = dataclasses.replace(motion, yaw_rad=np.random.default_rng(0).uniform(
        -np.pi, np.pi, len(motion.yaw_rad)))
    estimate = estimate_offset(track, no_heading, CONFIG)
    assert "heading" in estimate.dropped
    assert abs(estimate.offset_s - true_offset(track)) < 0.05
    shaky = copy.copy(track)
    shaky.xy_m = track.xy_m + np.random.default_rng(1).normal(0, 1.0, track.xy_m.shape)
    estimate = estimate_offset(shaky, motion, CONFIG)
    assert "track" in estimate.dropped
    assert abs(estimate.offset_s - true_offset(track)) < 0.05


def test_without_the_marker_or_motion_there_is_no_estimate() -> None:
    track, motion = synthetic_session(np.random.default_rng(7))
    blind = copy.copy(track)
    blind.corners_px = np.full_like(track.corners_px, np.nan)
    blind.xy_m = np.full_like(track.xy_m, np.nan)
    with pytest.raises(SyncError, match="detected in 0 of"):
        estimate_offset(blind, motion, CONFIG)
    still = copy.copy(track)
    still.xy_m = np.zeros_like(track.xy_m)
    with pytest.raises(SyncError, match="never moves"):
        estimate_offset(still, motion, CONFIG)
    short = dataclasses.replace(motion, rtk_t=motion.rtk_t[:100], rtk_xy=motion.rtk_xy[:100])
    with pytest.raises(SyncError, match="inside the RTK recording"):
        estimate_offset(track, short, CONFIG)


def test_an_uncertain_estimate_is_rejected_with_its_reason() -> None:
    track, motion = synthetic_session(np.random.default_rng(8), noise_m=0.2)
    strict = dataclasses.replace(CONFIG, max_stderr_s=1e-4, max_residual_m=0.5)
    problems = check_estimate(estimate_offset(track, motion, strict), strict)
    assert any("standard error" in p for p in problems)


def test_config_names_the_bad_key() -> None:
    with pytest.raises(SyncError, match="sync.offset"):
        SyncConfig.from_params({**SECTION, "offset": {"window_s": 20.0}}, ROBOT)
    with pytest.raises(SyncError, match="dictionary"):
        SyncConfig.from_params(SECTION, {**ROBOT, "marker": {**ROBOT["marker"], "dictionary": "X"}})


# -- end to end: a rendered drone video over a simulated gravel site ----------------------------

@pytest.fixture(scope="module")
def rendered_campaign(tmp_path_factory):
    from uavterrain.sim.config import DriveConfig, WorldConfig
    from uavterrain.sim.record.capture import prepare_session_world, record_drone_video
    from uavterrain.sim.vehicle.drone import DroneConfig
    from uavterrain.sim.vehicle.proprioception import simulate_proprioception
    from uavterrain.sim.world.terrain import build_site_world

    root = tmp_path_factory.mktemp("campaign")
    rng = np.random.default_rng(7)
    world = build_site_world("gravel", WorldConfig(14.0, 0.03), rng)
    drive = DriveConfig(speed_mps=1.5, straight_s=12.0, idle_start_s=2.0, idle_end_s=1.0,
                        turn_rate_radps=0.6, accel_mps2=0.6, corrections_per_min=0.0,
                        margin_m=3.0)
    rec = simulate_proprioception(world, drive, rng, 1_693_400_000.0)
    offsets = {}
    for session in ("gravel", "gravel_hidden", "no_video"):
        folder = root / "raw" / session
        (folder / "bag").mkdir(parents=True)
        (folder / "bag" / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
        (folder / "session.yaml").write_text(yaml.safe_dump(
            {"session": session, "terrain": "gravel", "site": "gravel", "robot": "warthog"}))
        interim = root / "interim" / session
        interim.mkdir(parents=True)
        pd.DataFrame({"t": rec.rtk.t, "x": rec.rtk.position_m[:, 0],
                      "y": rec.rtk.position_m[:, 1], "z": rec.rtk.position_m[:, 2]}
                     ).to_parquet(interim / "rtk.parquet")
        imu = np.hstack([rec.imu.linear_acceleration, rec.imu.angular_velocity])
        pd.DataFrame({"t": rec.imu.t, **{c: imu[:, i] for i, c in enumerate(
            ("ax", "ay", "az", "wx", "wy", "wz"))}}).to_parquet(interim / "imu.parquet")
    flight = record_drone_video(root / "raw" / "gravel" / "drone", prepare_session_world(world),
                                rec.truth, 8, 1.0, DroneConfig(), rng, drone_clock_start_s=812.25)
    offsets["gravel"] = flight.clock_offset_s
    # the same video, looked at for a marker id that is not on the robot
    (root / "raw" / "gravel_hidden" / "drone").mkdir()
    for name in ("video.mp4", "video.yaml"):
        (root / "raw" / "gravel_hidden" / "drone" / name).write_bytes(
            (root / "raw" / "gravel" / "drone" / name).read_bytes())
    return root, offsets


def test_rendered_session_offset_is_recovered_within_30_ms(rendered_campaign) -> None:
    root, truth = rendered_campaign
    output = root / "sync.yaml"
    results = {r.session: r for r in sync_sessions(SECTION, ROBOT, raw_dir=root / "raw",
                                                   interim_dir=root / "interim", output=output,
                                                   progress=False)}
    gravel = results["gravel"]
    assert gravel.status == "ok", gravel.reason
    assert abs(gravel.estimate.offset_s - truth["gravel"]) < 0.030
    assert gravel.frames_tracked >= 0.8 * gravel.frames_total
    assert abs(read_clock_offset("gravel", output) - truth["gravel"]) < 0.030
    doc = yaml.safe_load(output.read_text())
    entry = doc["sessions"]["gravel"]
    assert doc["convention"].startswith("t_robot = t_drone + offset_s")
    assert entry["frames_total"] == gravel.frames_total and entry["stderr_s"] < 0.03
    assert entry["residual_m"] < 0.1
    # the time taken stays on the result: in the file, DVC would see a new output every run
    assert gravel.seconds > 0 and "seconds" not in entry
    # missing video: reported as failed, with the reason, no number
    assert results["no_video"].status == "failed"
    assert "no drone video" in results["no_video"].reason
    assert doc["sessions"]["no_video"]["offset_s"] is None
    with pytest.raises(SyncError, match="no drone video"):
        read_clock_offset("no_video", output)


def test_marker_not_visible_is_a_reported_failure(rendered_campaign) -> None:
    root, _ = rendered_campaign
    robot = {**ROBOT, "marker": {**ROBOT["marker"], "id": 7}}
    results = {r.session: r for r in sync_sessions(SECTION, robot, raw_dir=root / "raw",
                                                   interim_dir=root / "interim",
                                                   output=root / "sync_hidden.yaml",
                                                   progress=False)}
    hidden = results["gravel_hidden"]
    assert hidden.status == "failed" and hidden.estimate is None
    assert hidden.frames_tracked == 0 and hidden.frames_total > 0
    assert f"detected in 0 of {hidden.frames_total} frames" in hidden.reason


def test_params_yaml_sync_section_is_valid() -> None:
    from uavterrain.core.params import load_params
    from uavterrain.sync.attitude import AttitudeConfig

    params = load_params()
    if "sync" not in params:
        pytest.skip("params.yaml has no sync section yet")
    SyncConfig.from_params(params["sync"], params["robot"])
    AttitudeConfig.from_params(params["sync"]["attitude"], params["robot"])
