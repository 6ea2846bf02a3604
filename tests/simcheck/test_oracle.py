"""The oracle floor: true-world patch features predict the labels better than a constant."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from uavterrain.dataset.labels import LabelConfig, compute_labels
from uavterrain.sim.config import DriveConfig, WorldConfig
from uavterrain.sim.record.campaign import site_streams
from uavterrain.sim.vehicle.proprioception import simulate_proprioception
from uavterrain.sim.world.materials import MATERIAL_INDEX
from uavterrain.sim.world.terrain import build_site_world
from uavterrain.sim.world.world import flat_world
from uavterrain.simcheck.oracle import (
    OracleError,
    assign_block_folds,
    compute_oracle_floor,
    extract_patch_features,
    fit_ridge,
)

from warthog import ROBOT

T0 = 1_693_400_000.0
LABELS = LabelConfig.from_params({
    "speed_mps": 1.5, "max_gap_factor": 1.5, "omega_aggregation": "mean",
    "vibration": {"band_hz": [1.0, 30.0], "nperseg": 100, "noverlap": 50, "window": "hann",
                  "detrend": "linear", "integration": "trapezoid"},
    "smoothing": {"sigma_poi": 0.5, "truncate": 4.0, "max_step_m": 0.45, "max_step_s": 1.0}},
    ROBOT)


def rtk_pois(rec, session: str, terrain: str, spacing_m: float = 0.30) -> pd.DataFrame:
    """POIs every ``spacing_m`` along the RTK path, where the truth says the drive is straight
    for the whole label window (the patches stage decides this from wheel odometry)."""
    t, xy = rec.rtk.t, rec.rtk.position_m[:, :2]
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    t_poi = np.interp(np.arange(spacing_m, s[-1], spacing_m), s, t)
    straight = rec.truth.segment == "straight"
    not_straight = rec.truth.t[~straight]
    nearest = np.min(np.abs(t_poi[:, None] - not_straight[None]), axis=1)
    t_poi = t_poi[nearest > LABELS.window_s]
    x, y = np.interp(t_poi, t, xy[:, 0]), np.interp(t_poi, t, xy[:, 1])
    heading = np.interp(t_poi, rec.truth.t, np.unwrap(rec.truth.yaw_rad))
    return pd.DataFrame({"poi_id": [f"{session}-{i:04d}" for i in range(len(t_poi))],
                         "session": session, "terrain": terrain, "t": t_poi, "x": x, "y": y,
                         "heading": heading})


@pytest.fixture(scope="module")
def gravel_site():
    world_rng, drive_rng, _ = site_streams(20240927, "gravel")
    world = build_site_world("gravel", WorldConfig(size_m=24.0, resolution_m=0.02), world_rng)
    drive = DriveConfig(speed_mps=1.5, straight_s=75.0, idle_start_s=1.0, idle_end_s=0.5,
                        turn_rate_radps=0.8, accel_mps2=1.0, corrections_per_min=0.0,
                        margin_m=3.0)
    rec = simulate_proprioception(world, drive, drive_rng, t0_s=T0)
    imu = pd.DataFrame({"t": rec.imu.t, "az": rec.imu.linear_acceleration[:, 2],
                        "wx": rec.imu.angular_velocity[:, 0], "wy": rec.imu.angular_velocity[:, 1]})
    battery = pd.DataFrame({"t": rec.battery.t, "voltage_v": rec.battery.voltage_v,
                            "current_a": -rec.battery.current_a})
    pois = rtk_pois(rec, "gravel", "gravel")
    labels = compute_labels(pois, LABELS, lambda s, n: imu if n == "imu" else battery).labels
    return world, pois, labels


def test_oracle_beats_the_constant_predictor_on_a_simulated_site(gravel_site) -> None:
    world, pois, labels = gravel_site
    assert len(labels) == len(pois) > 250
    features = extract_patch_features(world.downsampled(2), pois)
    table = compute_oracle_floor(features, labels, pois, folds=5)
    assert set(table["experiment"]) == {"whole", "gravel"}
    whole = table[table["experiment"] == "whole"].set_index("metric")
    for metric, row in whole.iterrows():
        assert row["rmse_oracle"] < 0.9 * row["rmse_constant"], (metric, row.to_dict())
        assert 0 < row["rmse_oracle"] < 0.5
    # energy is nearly determined by rolling resistance and slope under the patch
    assert whole.loc["m_p", "skill"] > 0.4


def test_features_of_a_known_patch() -> None:
    world = flat_world(10.0, 0.02, crr=0.03)
    x = world.origin_xy_m[0] + np.arange(world.shape[1]) * 0.02
    world.height_m[:] = 0.05 * x[None, :]              # 5 % grade uphill towards east
    world.material[:, x > 0] = MATERIAL_INDEX["moss"]  # east half moss
    world.canopy_height_m[:, x > 0] = 0.8
    world.leaf_area_density[:, x > 0] = 2.5
    world.objects = pd.DataFrame({"kind": ["rock", "rock"], "x": [0.5, 3.0], "y": [0.2, 0.0],
                                  "height_m": [0.1, 0.2]})
    pois = pd.DataFrame({"poi_id": ["east", "north"], "x": [0.0, 0.0], "y": [0.0, 0.0],
                         "heading": [0.0, np.pi / 2]})
    f = extract_patch_features(world, pois).set_index("poi_id")
    np.testing.assert_allclose(f["slope_along"], [0.05, 0.0], atol=1e-6)
    np.testing.assert_allclose(f["slope_across"], [0.0, 0.05], atol=1e-6)
    np.testing.assert_allclose(f["rough_rms_m"], 0.0, atol=1e-6)
    frac = f[[c for c in f.columns if c.startswith("frac_")]]
    np.testing.assert_allclose(frac.sum(axis=1), 1.0)
    np.testing.assert_allclose(f["frac_moss"], 15 / 31, atol=1e-9)  # 15 of 31 grid columns
    np.testing.assert_allclose(f["lai_mean"], 2.0 * 15 / 31, rtol=1e-6)
    assert f["n_rock"].tolist() == [1, 1] and f["object_max_height_m"].tolist() == [0.1, 0.1]
    np.testing.assert_allclose(f["crr_mean"], 0.03, rtol=1e-6)


def test_visible_features_ignore_what_no_camera_sees() -> None:
    """Hidden relief (rocks under moss) changes what the wheels ride on, not what is rendered:
    the visible-only features must not move with it, the full oracle's must."""
    rng = np.random.default_rng(4)
    world = flat_world(10.0, 0.02, crr=0.03)
    pois = pd.DataFrame({"poi_id": ["a"], "x": [0.0], "y": [0.0], "heading": [0.3]})
    smooth_visible = extract_patch_features(world, pois, visible_only=True)
    smooth_full = extract_patch_features(world, pois)
    world.hidden_relief_m[:] = rng.normal(0.0, 0.03, world.hidden_relief_m.shape)
    bumpy_visible = extract_patch_features(world, pois, visible_only=True)
    bumpy_full = extract_patch_features(world, pois)
    pd.testing.assert_frame_equal(bumpy_visible, smooth_visible)
    assert bumpy_full["track_rms_m"].iloc[0] > 0.01 > smooth_full["track_rms_m"].iloc[0]
    # bilinear sampling between cells of independent noise lowers its rms below 0.03 m
    assert 0.01 < bumpy_full["hidden_rms_m"].iloc[0] < 0.03
    hidden = {"crr_mean", "damping_mean", "hidden_rms_m", "crr_tracks"}
    assert hidden <= set(smooth_full.columns) and not hidden & set(smooth_visible.columns)


def test_ridge_recovers_a_linear_law_and_folds_are_contiguous_blocks() -> None:
    rng = np.random.default_rng(0)
    x = rng.normal(size=(400, 3)) * [1.0, 10.0, 0.1]
    y = 2.0 + x @ [0.5, -0.02, 3.0]
    model = fit_ridge(x, y, alpha=1e-8)
    np.testing.assert_allclose(model.predict(x), y, atol=1e-6)
    pois = pd.DataFrame({"session": np.repeat(["a", "b"], [10, 7]),
                         "t": np.r_[np.arange(10)[::-1], np.arange(7)].astype(float)})
    fold = assign_block_folds(pois, 3)
    assert fold[:10].tolist() == [2, 2, 2, 1, 1, 1, 0, 0, 0, 0]  # session a runs backwards
    for session in ("a", "b"):
        rows = pois.index[pois["session"] == session]
        ordered = fold[rows[np.argsort(pois.loc[rows, "t"].to_numpy())]]
        assert np.all(np.diff(ordered) >= 0) and set(ordered) == {0, 1, 2}


def test_too_few_pois_is_an_error() -> None:
    pois = pd.DataFrame({"poi_id": ["a"], "session": "s", "terrain": "t", "t": [0.0]})
    labels = pd.DataFrame({"poi_id": ["a"], "m_z": [1.0], "m_omega": [1.0], "m_p": [1.0]})
    with pytest.raises(OracleError, match="POIs"):
        compute_oracle_floor(pd.DataFrame({"poi_id": ["a"], "f": [1.0]}), labels, pois)
