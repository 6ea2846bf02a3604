"""Relief shading against albedo texture, checked against the linearised hillshade."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uavterrain.sim.appearance import AppearanceError, appearance_contrast
from uavterrain.sim.check import appearance_rows
from uavterrain.sim.renderer import Lighting
from uavterrain.sim.truth import add_truth_items, write_site_truth
from uavterrain.sim.world import flat_world

RES = 0.01


def corrugated_world(amplitude_m: float, wavelength_m: float):
    """Flat, uniformly grey ground with a sine relief z = A sin(2πx/λ) along east."""
    world = flat_world(8.0, RES)
    x = world.origin_xy_m[0] + np.arange(world.shape[1]) * RES
    world.height_m[:] = (amplitude_m * np.sin(2 * np.pi * x / wavelength_m))[None].astype(
        np.float32)
    return world


def test_shading_of_a_sine_relief_matches_the_linearised_hillshade() -> None:
    """E ∝ E_sun (sin el − g cos el) + E_sky for a slope g towards the sun (small g), so
    std(log E) = E_sun cos el / (E_sun sin el + E_sky) · A k / √2, times the band-pass gain."""
    amplitude, wavelength = 0.003, 0.3
    lighting = Lighting(sun_elevation_deg=40.0, sun_azimuth_deg=0.0)  # the sun in the east
    rows = appearance_contrast(corrugated_world(amplitude, wavelength), lighting, (0.05, 2.0))
    assert [r["material"] for r in rows] == ["packed_gravel"]   # material 0 of flat_world
    (row,) = rows
    el, k = math.radians(40.0), 2 * math.pi / wavelength
    slope_gain = (lighting.sun_irradiance * math.cos(el)
                  / (lighting.sun_irradiance * math.sin(el) + lighting.sky_irradiance))
    band_gain = (math.exp(-(k * 0.05 / 4) ** 2 / 2) - math.exp(-(k * 2.0 / 4) ** 2 / 2))
    expected = slope_gain * amplitude * k / math.sqrt(2) * band_gain
    assert row["shading_std"] == pytest.approx(expected, rel=0.03)
    assert row["albedo_std"] == 0.0 and row["shading_share"] == 1.0


def test_a_sun_along_the_ridges_sees_no_relief() -> None:
    """Ridges running east-west under a sun from the north: the slopes face away from neither."""
    world = corrugated_world(0.003, 0.3)
    world.height_m[:] = world.height_m.T  # the sine now runs along north
    (row,) = appearance_contrast(world, Lighting(sun_azimuth_deg=0.0), (0.05, 2.0))
    # the sky term alone still sees the slope, to second order: (1 + cos slope) / 2
    assert row["shading_std"] < 1e-3


def test_flat_textured_ground_has_only_albedo_contrast() -> None:
    world = flat_world(6.0, RES)
    rng = np.random.default_rng(3)
    world.albedo *= np.exp(0.2 * rng.standard_normal(world.shape, dtype=np.float32))[..., None]
    (row,) = appearance_contrast(world)
    assert row["shading_std"] == 0.0 and row["shading_share"] == 0.0
    assert 0.0 < row["albedo_std"] < 0.2   # white texture, partly removed by the band pass


def test_ground_under_canopy_and_bands_below_the_raster_are_left_out() -> None:
    world = flat_world(4.0, RES)
    world.canopy_height_m[:] = 0.5
    assert appearance_contrast(world) == []
    with pytest.raises(AppearanceError, match="two raster cells"):
        appearance_contrast(flat_world(4.0, 0.06), band_m=(0.1, 1.0))
    with pytest.raises(AppearanceError, match="short < long"):
        appearance_contrast(flat_world(4.0, RES), band_m=(1.0, 0.5))


def test_sim_check_reads_each_sessions_contrast_back(tmp_path) -> None:
    from uavterrain.sim.records import TrueMotion

    zeros = np.zeros(2)
    motion = TrueMotion(t=np.array([0.0, 1.0]), x_m=zeros, y_m=zeros, z_m=zeros, roll_rad=zeros,
                        pitch_rad=zeros, yaw_rad=zeros, speed_mps=zeros, yaw_rate_radps=zeros,
                        segment=np.array(["idle", "idle"]), power_w=zeros)
    world = corrugated_world(0.003, 0.3)
    write_site_truth(tmp_path, "gravel", world.downsampled(5), motion)
    add_truth_items(tmp_path, "gravel", {"appearance_contrast": appearance_contrast(world)})
    write_site_truth(tmp_path, "older", world.downsampled(5), motion)   # measured nothing
    rows = appearance_rows(tmp_path)
    assert [r["session"] for r in rows] == ["gravel"]
    assert rows[0]["shading_share"] == 1.0 and rows[0]["material"] == "packed_gravel"
    assert appearance_rows(tmp_path / "absent") == []
