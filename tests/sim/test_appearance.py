"""Relief shading against albedo texture, checked against the linearised hillshade."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uavterrain.sim.record.truth import add_truth_items, write_site_truth
from uavterrain.sim.render.appearance import AppearanceError, appearance_contrast
from uavterrain.sim.render.renderer import Lighting
from uavterrain.sim.world.world import flat_world
from uavterrain.simcheck.checks import appearance_rows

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
    add_truth_items(tmp_path, "gravel", {"appearance_contrast": appearance_contrast(world),
                                         "sun": {"elevation_deg": 50.0, "azimuth_enu_deg": 120.0}})
    write_site_truth(tmp_path, "moss", world.downsampled(5), motion)
    add_truth_items(tmp_path, "moss", {"appearance_contrast": appearance_contrast(world)})
    write_site_truth(tmp_path, "older", world.downsampled(5), motion)   # measured nothing
    rows = appearance_rows(tmp_path)
    assert [r["session"] for r in rows] == ["gravel", "moss"]
    assert rows[0]["shading_share"] == 1.0 and rows[0]["material"] == "packed_gravel"
    assert rows[0]["sun_elevation_deg"] == 50.0 and rows[1]["sun_elevation_deg"] is None
    assert appearance_rows(tmp_path / "absent") == []


# -- cast shadows ------------------------------------------------------------------------------

def block_world(height_m: float, res: float = 0.01):
    """Flat ground with one 0.2 m wide wall of ``height_m`` running north-south at x = 0."""
    world = flat_world(4.0, res)
    x = world.origin_xy_m[0] + np.arange(world.shape[1]) * res
    world.height_m[:, np.abs(x) <= 0.1] = height_m
    return world, x


@pytest.mark.parametrize("elevation_deg", [20.0, 35.0, 60.0])
def test_a_wall_casts_a_shadow_of_height_over_tan_elevation(elevation_deg: float) -> None:
    from uavterrain.sim.render.renderer import sun_visibility

    height, res = 0.12, 0.01
    world, x = block_world(height, res)
    sun = Lighting(sun_elevation_deg=elevation_deg, sun_azimuth_deg=0.0).sun_direction()  # east
    lit = sun_visibility(world.height_m, res, sun)
    row = lit[world.shape[0] // 2]
    length = height / math.tan(math.radians(elevation_deg))
    west = x < -0.1                      # the side away from the sun
    shadowed = west & ~row
    assert shadowed.any() and row[x > 0.1].all() and row[np.abs(x) <= 0.1].all()
    measured = -0.1 - x[shadowed].min()  # from the wall's foot to the shadow's far end
    assert measured == pytest.approx(length, abs=1.5 * res)


def test_shadows_darken_the_ground_to_the_sky_light_alone() -> None:
    from uavterrain.sim.render.renderer import ground_irradiance

    world, x = block_world(0.12)
    lighting = Lighting(sun_elevation_deg=30.0, sun_azimuth_deg=0.0)
    row = ground_irradiance(world, lighting)[world.shape[0] // 2]
    open_sky = lighting.sky_irradiance / np.pi             # a level cell, sky only
    sunny = (lighting.sun_irradiance * math.sin(math.radians(30.0))
             + lighting.sky_irradiance) / np.pi
    # in the shadow, d from the wall's foot, the wall also hides sky: towards it (azimuth φ from
    # its normal) the horizon rises to atan(H cos φ / d) within the 0.3 m reach, of 8 azimuths
    shade = (x < -0.15) & (x > -0.25)
    d = -0.1 - x[shade]
    towards = 1.0 / (1.0 + (0.12 / d) ** 2)
    oblique = np.where(np.sqrt(2) * d <= 0.3, 1.0 / (1.0 + (0.12 / (np.sqrt(2) * d)) ** 2), 1.0)
    sky_view = (towards + 2 * oblique + 5) / 8
    assert row[shade] == pytest.approx(open_sky * sky_view, rel=0.03)
    assert row[x < -0.5] == pytest.approx(sunny, rel=1e-4)
    assert row[x > 0.5] == pytest.approx(sunny, rel=1e-4)


def test_an_overhead_sun_casts_no_shadow_and_a_set_sun_lights_nothing() -> None:
    from uavterrain.sim.render.renderer import sun_visibility

    world, _ = block_world(0.3)
    assert sun_visibility(world.height_m, 0.01, np.array([0.0, 0.0, 1.0])).all()
    assert not sun_visibility(world.height_m, 0.01, np.array([1.0, 0.0, 0.0])).any()


# -- the sun of the recording ------------------------------------------------------------------

def elevation_azimuth(unix_s: float, lat: float, lon: float) -> tuple[float, float]:
    from uavterrain.sim.render.solar import sun_direction_enu

    s = sun_direction_enu(unix_s, lat, lon)
    return math.degrees(math.asin(s[2])), math.degrees(math.atan2(s[1], s[0]))


def test_the_sun_rises_due_east_at_the_equinox_and_culminates_at_the_colatitude() -> None:
    # 2023-03-20 21:24 UTC is the March equinox: δ ≈ 0 all day, on the equator line of the sky
    noon = 1679313600.0   # 2023-03-20 12:00 UTC
    # at longitude 0 the true solar noon is 12:00 minus the equation of time (+7.5 min that day)
    times = noon + np.arange(-1800, 1800, 10.0)
    elevations = [elevation_azimuth(t, 47.0, 0.0)[0] for t in times]
    culmination = times[int(np.argmax(elevations))]
    assert (culmination - noon) / 60 == pytest.approx(7.5, abs=1.0)
    assert max(elevations) == pytest.approx(90.0 - 47.0, abs=0.5)
    assert elevation_azimuth(culmination, 47.0, 0.0)[1] == pytest.approx(-90.0, abs=0.5)  # south
    # six solar hours earlier the sun is on the horizon, due east
    elevation, azimuth = elevation_azimuth(culmination - 6 * 3600, 47.0, 0.0)
    assert elevation == pytest.approx(0.0, abs=0.5) and azimuth == pytest.approx(0.0, abs=0.5)


def test_morning_and_afternoon_mirror_about_the_meridian_and_longitude_shifts_the_clock() -> None:
    t = 1693400000.0   # 2023-08-30 12:53 UTC, the first simulated session
    e1, a1 = elevation_azimuth(t, 47.32, -71.15)
    # 15° further east the same sky comes one hour earlier
    e2, a2 = elevation_azimuth(t - 3600, 47.32, -56.15)
    assert (e1, a1) == pytest.approx((e2, a2), abs=0.05)
    # a morning sun south-east of the site (ENU azimuth between -90° and 0°), 28° up
    assert -90.0 < a1 < 0.0 and e1 == pytest.approx(28.2, abs=0.5)


def test_daylight_refuses_a_sun_below_the_horizon() -> None:
    from uavterrain.sim.render.solar import SolarError, daylight

    light = daylight(1693400000.0, 47.32, -71.15)
    assert light.sun_elevation_deg == pytest.approx(28.2, abs=0.5)
    assert light.sky_irradiance == Lighting().sky_irradiance
    with pytest.raises(SolarError, match="sun is -"):
        daylight(1693400000.0 + 12 * 3600, 47.32, -71.15)   # 00:53 local time


def test_a_prepared_worlds_irradiance_gives_the_same_contrast() -> None:
    from uavterrain.sim.render.renderer import prepare_world

    lighting = Lighting(sun_elevation_deg=40.0, sun_azimuth_deg=0.0)
    world = corrugated_world(0.003, 0.3)
    rw = prepare_world(world, lighting)
    assert appearance_contrast(world, lighting, (0.05, 2.0), irradiance=rw.irradiance) == \
        appearance_contrast(world, lighting, (0.05, 2.0))
    with pytest.raises(AppearanceError, match="shape"):
        appearance_contrast(world, lighting, (0.05, 2.0), irradiance=rw.irradiance[1:])
