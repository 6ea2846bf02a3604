"""Points of interest on a simulated drive with known segments: spacing along the interpolated
RTK path, nothing inside a turn or a supervisor correction, headings against the true yaw, and the
errors bad tables raise. The simulator only makes the data; the truth is its drive plan."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from uavterrain.dataset.pois import (
    POI_COLUMNS,
    PoiConfig,
    PoiError,
    build_robot_track,
    make_pois,
    sample_pois,
    straight_mask,
)

SECTION = {"spacing_m": 0.30, "min_speed_mps": 1.0, "max_yaw_rate_radps": 0.03,
           "smoothing_s": 0.5, "guard_s": 1.0, "min_run_s": 1.0, "max_rtk_sigma_m": 0.10,
           "gyro_drift_radps": 0.002}
CONFIG = PoiConfig.from_params(SECTION)


@pytest.fixture(scope="module")
def drive():
    """Ingest-shaped tables of a 60 s drive with turns and 4 corrections a minute, and its truth."""
    from uavterrain.sim.config import DriveConfig
    from uavterrain.sim.vehicle.proprioception import simulate_proprioception
    from uavterrain.sim.world.world import flat_world

    rec = simulate_proprioception(flat_world(34.0, 0.05),
                                  DriveConfig(1.5, 60.0, 2.0, 1.0, 0.8, 1.0, 4.0, 4.0),
                                  np.random.default_rng(3), 1.7e9)
    rtk, odom, imu = rec.rtk, rec.wheel_odometry, rec.imu
    tables = {
        "rtk": pd.DataFrame({"t": rtk.t, "x": rtk.position_m[:, 0], "y": rtk.position_m[:, 1],
                             "sigma_x": rtk.position_sigma_m, "sigma_y": rtk.position_sigma_m}),
        "wheel_odom": pd.DataFrame({"t": odom.t, "v": odom.linear_velocity[:, 0],
                                    "omega": odom.angular_velocity[:, 2]}),
        "imu": pd.DataFrame({"t": imu.t, "wz": imu.angular_velocity[:, 2]}),
    }
    return tables, rec.truth


def _truth_at(truth, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    k = np.clip(np.searchsorted(truth.t, t), 0, len(truth.t) - 1)
    return truth.segment[k], np.interp(t, truth.t, np.unwrap(truth.yaw_rad))


def _wrap(a: np.ndarray) -> np.ndarray:
    return np.angle(np.exp(1j * a))


def test_pois_are_spaced_030_m_along_straight_runs(drive) -> None:
    tables, _ = drive
    track = build_robot_track(tables["rtk"], tables["wheel_odom"], tables["imu"], CONFIG)
    pois = make_pois("flat", "gravel", track, CONFIG)
    same_run = np.diff(pois["run"].to_numpy()) == 0
    assert same_run.sum() > 100
    # along the interpolated path itself: exactly the spacing; as chords: within 1 cm
    arc = np.diff(pois["s_m"].to_numpy())[same_run]
    np.testing.assert_allclose(arc, 0.30, atol=1e-9)
    chord = np.hypot(np.diff(pois["x"]), np.diff(pois["y"]))[same_run]
    assert np.all(np.abs(chord - 0.30) <= 0.01), (chord.min(), chord.max())
    # and the POIs lie on the path: their positions are the track's at their times
    np.testing.assert_allclose(track.position_at(pois["t"].to_numpy()),
                               pois[["x", "y"]].to_numpy(), atol=1e-5)


def test_no_poi_inside_a_turn_or_correction(drive) -> None:
    tables, truth = drive
    track = build_robot_track(tables["rtk"], tables["wheel_odom"], tables["imu"], CONFIG)
    pois = make_pois("flat", "gravel", track, CONFIG)
    t = pois["t"].to_numpy()
    assert set(np.unique(_truth_at(truth, t)[0])) <= {"straight", "accelerate", "brake"}
    # not even within the guard time of one (the heading is off at a correction's edges)
    bad = np.isin(truth.segment, ["turn", "correction", "idle"])
    nearest_bad = np.min(np.abs(t[:, None] - truth.t[bad][None, ::10]), axis=1)
    assert nearest_bad.min() > 0.5 * CONFIG.guard_s
    # most of the straight driving is kept: POIs for >= 75 % of its distance
    straight = truth.segment == "straight"
    distance = np.sum(truth.speed_mps[straight]) * np.median(np.diff(truth.t))
    assert len(pois) >= 0.75 * distance / CONFIG.spacing_m


def test_headings_follow_the_true_yaw(drive) -> None:
    tables, truth = drive
    track = build_robot_track(tables["rtk"], tables["wheel_odom"], tables["imu"], CONFIG)
    pois = make_pois("flat", "gravel", track, CONFIG)
    _, yaw = _truth_at(truth, pois["t"].to_numpy())
    error = np.abs(_wrap(pois["heading"].to_numpy() - yaw))
    assert np.percentile(error, 95) < 0.005 and error.max() < 0.02
    # between the runs (turns, corrections, stops) the bridged gyro heading holds too
    t = truth.t[::20]
    bridge = np.abs(_wrap(track.heading_at(t) - truth.yaw_rad[::20]))
    assert np.percentile(bridge, 95) < 0.02, np.percentile(bridge, 95)


def test_poi_table_has_the_contract_columns(drive) -> None:
    tables, _ = drive
    track = build_robot_track(tables["rtk"], tables["wheel_odom"], tables["imu"], CONFIG)
    pois = make_pois("flat", "gravel", track, CONFIG)
    assert tuple(pois.columns) == POI_COLUMNS
    assert pois["poi_id"].is_unique and pois["poi_id"].str.startswith("flat-").all()
    assert (pois["terrain"] == "gravel").all() and (pois["session"] == "flat").all()
    assert np.isfinite(pois[["t", "x", "y", "heading"]].to_numpy()).all()
    assert np.all(np.diff(pois["t"]) > 0)


def test_a_correction_doublet_is_removed_whole() -> None:
    """The doublet's yaw rate crosses zero in its middle, where the heading is furthest off:
    the guard must not let a POI in there."""
    t = np.arange(0.0, 20.0, 0.05)
    omega = np.where((t > 8) & (t < 10), 0.25 * np.sin(np.pi * (t - 8)), 0.0)
    odom = pd.DataFrame({"t": t, "v": np.full(len(t), 1.5), "omega": omega})
    _, ok = straight_mask(odom, CONFIG)
    assert not ok[(t > 8 - 0.5) & (t < 10 + 0.5)].any()
    assert ok[(t > 2) & (t < 7)].all() and ok[(t > 11.5) & (t < 18)].all()


def test_no_straight_driving_gives_no_pois() -> None:
    t = np.arange(0.0, 10.0, 0.05)
    odom = pd.DataFrame({"t": t, "v": np.full(len(t), 0.5), "omega": np.zeros(len(t))})
    rtk = pd.DataFrame({"t": t[::4], "x": 0.5 * t[::4], "y": 0.0 * t[::4]})
    imu = pd.DataFrame({"t": t, "wz": np.zeros(len(t))})
    track = build_robot_track(rtk, odom, imu, CONFIG)
    assert len(track.intervals) == 0 and sample_pois(track, 0.3).empty
    assert np.isnan(track.heading_at(np.array([1.0]))).all()


def test_bad_tables_and_parameters_raise() -> None:
    t = np.arange(0.0, 10.0, 0.05)
    odom = pd.DataFrame({"t": t, "v": np.full(len(t), 1.5), "omega": np.zeros(len(t))})
    imu = pd.DataFrame({"t": t, "wz": np.zeros(len(t))})
    rtk = pd.DataFrame({"t": t[::4], "x": 1.5 * t[::4], "y": 0.0 * t[::4]})
    with pytest.raises(PoiError, match="rtk table lacks columns"):
        build_robot_track(rtk.drop(columns="y"), odom, imu, CONFIG)
    with pytest.raises(PoiError, match="wheel_odom table lacks"):
        build_robot_track(rtk, odom.drop(columns="omega"), imu, CONFIG)
    with pytest.raises(PoiError, match="fewer than two rows"):
        build_robot_track(rtk.iloc[:1], odom, imu, CONFIG)
    degraded = rtk.assign(sigma_x=0.5, sigma_y=0.5)
    with pytest.raises(PoiError, match="state a sigma"):
        build_robot_track(degraded, odom, imu, CONFIG)
    with pytest.raises(PoiError, match="exactly"):
        PoiConfig.from_params({**SECTION, "extra": 1})
    with pytest.raises(PoiError, match="spacing_m"):
        PoiConfig.from_params({**SECTION, "spacing_m": 0})
    with pytest.raises(PoiError, match="guard_s"):
        PoiConfig.from_params({**SECTION, "guard_s": True})
