"""The five forest sites, driven by the simulated Warthog, feel like docs/simulator.md's realism
targets.

Labels here are computed independently of the pipeline: 1 s windows of the IMU's z acceleration
on straight runs, Welch PSD (nperseg 100 at 100 Hz), bandpower over 1-30 Hz by the trapezoid rule,
M_z = ln(1 + B); M_omega the window mean of the roll/pitch-rate norm; power from the battery.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from uavterrain.sim.config import FOREST_SITES, DriveConfig, WorldConfig
from uavterrain.sim.record.campaign import site_streams
from uavterrain.sim.vehicle.proprioception import simulate_proprioception
from uavterrain.sim.world.terrain import build_site_world

DRIVE = DriveConfig(speed_mps=1.5, straight_s=40.0, idle_start_s=1.0, idle_end_s=0.5,
                    turn_rate_radps=0.8, accel_mps2=1.0, corrections_per_min=1.0, margin_m=3.0)


def _windows(t: np.ndarray, straight: np.ndarray, length_s: float = 1.0) -> list[np.ndarray]:
    out = []
    n = int(round(length_s * 100))
    idx = np.flatnonzero(straight)
    runs = np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1)
    for run in runs:
        for k in range(0, len(run) - n + 1, n):
            out.append(run[k:k + n])
    return out


@pytest.fixture(scope="module")
def site_labels() -> dict[str, dict[str, float]]:
    labels = {}
    for site in FOREST_SITES:
        world_rng, drive_rng, _ = site_streams(20240927, site)
        world = build_site_world(site, WorldConfig(size_m=24.0, resolution_m=0.02), world_rng)
        p = simulate_proprioception(world, DRIVE, drive_rng, t0_s=0.0)
        straight = np.interp(p.imu.t, p.truth.t,
                             (p.truth.segment == "straight").astype(float)) > 0.99
        mz, mw = [], []
        for w in _windows(p.imu.t, straight):
            f, pxx = signal.welch(p.imu.linear_acceleration[w, 2], fs=100.0, nperseg=100)
            band = (f >= 1.0) & (f <= 30.0)
            mz.append(np.log1p(np.trapezoid(pxx[band], f[band])))
            mw.append(np.mean(np.hypot(*p.imu.angular_velocity[w, :2].T)))
        on = np.interp(p.battery.t, p.truth.t, (p.truth.segment == "straight").astype(float)) > 0.99
        power = -(p.battery.voltage_v * p.battery.current_a)[on]
        labels[site] = {"mz": float(np.median(mz)), "mw": float(np.median(mw)),
                        "power_w": float(np.mean(power)), "windows": len(mz)}
    return labels


def test_every_site_yields_enough_windows(site_labels) -> None:
    for site, lab in site_labels.items():
        assert lab["windows"] >= 25, site


def test_mz_medians_inside_the_realism_range_rough_above_smooth(site_labels) -> None:
    for site, lab in site_labels.items():
        assert 0.03 <= lab["mz"] <= 2.0, (site, lab)
    # gravel and quarry (rocks, class D-E ground) shake more than the packed trails
    assert site_labels["gravel"]["mz"] > site_labels["trails"]["mz"]
    assert site_labels["quarry"]["mz"] > site_labels["trails"]["mz"]


def test_momega_medians_inside_the_realism_range(site_labels) -> None:
    for site, lab in site_labels.items():
        assert 0.015 <= lab["mw"] <= 0.3, (site, lab)


def test_battery_power_vegetation_and_moss_above_trails(site_labels) -> None:
    for site, lab in site_labels.items():
        assert 300.0 <= lab["power_w"] <= 2500.0, (site, lab)
    assert site_labels["vegetation"]["power_w"] > site_labels["trails"]["power_w"]
    assert site_labels["mossy"]["power_w"] > site_labels["trails"]["power_w"]
