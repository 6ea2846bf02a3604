"""Warthog dynamics and power against analytic physics (docs/simulator.md "Vehicle")."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from uavterrain.sim.vehicle.drive import DT_S, PlannedPath
from uavterrain.sim.vehicle.warthog import (
    G_MPS2,
    WARTHOG,
    VehicleError,
    battery_state,
    compute_power_w,
    compute_wheel_envelopes,
    equilibrium_state,
    integrate_body_dynamics,
    rigid_wheel_envelope,
    simulate_vehicle,
    vegetation_drag_n,
)
from uavterrain.sim.world.world import flat_world

V = WARTHOG
K, C, M = V.tyre_stiffness_npm, V.tyre_damping_nspm, V.mass_kg
ZETA = 4 * C / (2 * np.sqrt(4 * K * M))


def straight_path(speed_mps: float, duration_s: float, x0: float, y0: float = 0.0,
                  yaw: float = 0.0) -> PlannedPath:
    n = int(round(duration_s / DT_S))
    t = np.arange(n) * DT_S
    return PlannedPath(t=t, x=x0 + speed_mps * np.cos(yaw) * t, y=y0 + speed_mps * np.sin(yaw) * t,
                       yaw=np.full(n, yaw), speed=np.full(n, speed_mps), yaw_rate=np.zeros(n),
                       accel=np.zeros(n), segment=np.full(n, "straight"))


def world_with(height_of_xy, size_m: float = 16.0, resolution_m: float = 0.01, **layers):
    world = flat_world(size_m, resolution_m)
    x = world.origin_xy_m[0] + np.arange(world.shape[1]) * resolution_m
    y = world.origin_xy_m[1] + np.arange(world.shape[0]) * resolution_m
    world.height_m[:] = height_of_xy(x[None, :], y[:, None])
    for name, value in layers.items():
        getattr(world, name)[:] = value
    return world


def sine_fit(t: np.ndarray, x: np.ndarray, omega: float) -> float:
    """Amplitude of the component of x at angular frequency omega (least squares)."""
    basis = np.column_stack([np.sin(omega * t), np.cos(omega * t), np.ones_like(t)])
    coef, *_ = np.linalg.lstsq(basis, x, rcond=None)
    return float(np.hypot(coef[0], coef[1]))


def test_parameters_match_sim_md():
    assert (V.mass_kg, V.wheel_diameter_m, V.wheelbase_m, V.track_m) == (350.0, 0.61, 0.92, 1.08)
    assert (V.length_m, V.width_m, V.height_m) == (1.52, 1.38, 0.83)
    assert (V.tyre_stiffness_npm, V.tyre_damping_nspm, V.rocker_limit_rad) == (35e3, 600.0, 0.15)
    assert V.heave_frequency_hz == pytest.approx(3.18, abs=0.01)
    with pytest.raises(dataclasses.FrozenInstanceError):
        V.mass_kg = 1.0


def test_static_sag_on_flat_ground():
    body = integrate_body_dynamics(np.zeros((4, 4000)), initial_q=np.zeros(4))
    assert body.q[0, -1] == pytest.approx(-M * G_MPS2 / (4 * K), rel=2e-3)
    np.testing.assert_allclose(body.tyre_force_n[:, -1], M * G_MPS2 / 4, rtol=5e-3)
    assert np.abs(body.q[1:, -1]).max() < 1e-9


def test_free_heave_oscillation_at_natural_frequency():
    q0 = equilibrium_state(np.zeros(4))
    q0[0] += 0.01
    body = integrate_body_dynamics(np.zeros((4, 3000)), initial_q=q0)
    z = body.q[0] + V.static_sag_m
    up = np.flatnonzero((z[:-1] < 0) & (z[1:] >= 0))
    f_measured = 1.0 / (np.mean(np.diff(up)) * DT_S)
    f_n = np.sqrt(4 * K / M) / (2 * np.pi)
    assert f_measured == pytest.approx(f_n * np.sqrt(1 - ZETA**2), rel=0.01)
    assert 2.9 < f_measured < 3.4
    peaks = [z[a:b].max() for a, b in zip(up[:-1], up[1:])]
    decrement = np.log(peaks[0] / peaks[1])
    assert decrement == pytest.approx(2 * np.pi * ZETA / np.sqrt(1 - ZETA**2), rel=0.1)


@pytest.mark.parametrize("wavelength_m", [0.92, 0.5, 0.7, 2.0])
def test_undulation_heave_follows_linear_transfer_function(wavelength_m):
    amplitude, speed = 0.004, 1.5
    world = world_with(lambda x, y: amplitude * np.sin(2 * np.pi * x / wavelength_m) + 0 * y)
    path = straight_path(speed, 8.0, x0=-6.0)
    envelope = compute_wheel_envelopes(world, path)
    body = integrate_body_dynamics(envelope)
    keep = path.t > 3.0
    omega = 2 * np.pi * speed / wavelength_m
    excitation = sine_fit(path.t[keep], envelope.mean(axis=0)[keep], omega)
    response = sine_fit(path.t[keep], body.q[0][keep], omega)
    gain = abs((4 * K + 4j * C * omega) / (4 * K - M * omega**2 + 4j * C * omega))
    assert response / excitation == pytest.approx(gain, rel=0.15)
    # front and rear wheels, a wheelbase apart, average the undulation to A·|cos(π·L/λ)|
    wheelbase_filter = abs(np.cos(np.pi * V.wheelbase_m / wavelength_m))
    assert excitation == pytest.approx(amplitude * wheelbase_filter, rel=0.1, abs=2e-4)
    assert np.all(body.tyre_force_n > 0)   # and stay in contact


def test_rigid_wheel_envelope_bridges_a_narrow_spike():
    step, radius, height = 0.01, 0.30, 0.05
    profile = np.zeros(201)
    profile[100] = height
    env = rigid_wheel_envelope(profile, step, radius)
    s = (np.arange(201) - 100) * step
    expected = np.maximum(height - (radius - np.sqrt(np.maximum(radius**2 - s**2, 0))), 0)
    expected[np.abs(s) > radius] = 0
    np.testing.assert_allclose(env, expected, atol=1e-12)
    # the wheel starts to climb sqrt(R² − (R − h)²) before the spike
    reach = np.sqrt(radius**2 - (radius - height) ** 2)
    assert np.flatnonzero(env > 0)[0] == 100 - int(reach / step)


def test_wide_tyre_averages_a_narrow_ridge_along_the_path():
    ridge = 0.05
    # a ridge 4 cm wide running along x under the left wheels only
    world = world_with(lambda x, y: np.where(np.abs(y - V.track_m / 2) < 0.02, ridge, 0.0) + 0 * x)
    envelope = compute_wheel_envelopes(world, straight_path(1.0, 2.0, x0=-3.0))
    assert 0.05 * ridge < envelope[0].mean() < 0.5 * ridge
    assert np.abs(envelope[2]).max() == 0.0


def test_roll_step_from_one_sided_plateau():
    rise, ramp_m = 0.04, 0.4
    # the left side (y > 0) climbs onto a plateau starting at x = 0
    world = world_with(lambda x, y: np.where(y > 0, rise * np.clip(x / ramp_m, 0, 1), 0.0))
    speed = 0.3
    path = straight_path(speed, 14.0, x0=-1.5)
    motion = simulate_vehicle(world, path, np.random.default_rng(0))
    a, b = V.wheelbase_m / 2, V.track_m / 2
    # only the left front wheel up: kinematics of q = J⁻¹ e
    x_mid = (ramp_m + 2 * a) / 2 - a          # base_link x halfway through that phase
    k = np.argmin(np.abs(path.x - x_mid))
    assert motion.roll_rad[k] == pytest.approx(rise / (4 * b), rel=0.05)
    assert motion.pitch_rad[k] == pytest.approx(-rise / (4 * a), rel=0.05)
    assert motion.warp_rad[k] == pytest.approx(-rise / (4 * a), rel=0.05)
    # both left wheels up: a pure roll step, left side up (positive roll, REP 103)
    end = path.x > a + ramp_m + 1.5
    assert np.mean(motion.roll_rad[end]) == pytest.approx(rise / (2 * b), rel=0.02)
    assert np.mean(motion.z_m[end]) == pytest.approx(rise / 2, rel=0.02)
    assert np.abs(motion.pitch_rad[end]).max() < 1e-3
    assert np.abs(motion.warp_rad[end]).max() < 1e-3


def test_rocker_end_stops_hold_warp():
    n = 3000
    env = np.zeros((4, n))
    env[0] = 0.5 * np.clip(np.arange(n) * DT_S - 0.5, 0, 1)   # left front climbs 0.5 m
    body = integrate_body_dynamics(env)
    assert np.abs(body.q[3]).max() < V.rocker_limit_rad + 0.01
    assert np.abs(body.q[3, -1]) > V.rocker_limit_rad - 0.005


def test_tyres_are_unilateral_and_body_falls_freely():
    n = 1500
    env = np.zeros((4, n))
    env[:, 500:] = -0.3                        # the ground drops away under all wheels
    body = integrate_body_dynamics(env)
    assert np.all(body.tyre_force_n >= 0)
    air = slice(520, 600)
    assert np.all(body.tyre_force_n[:, air] == 0)
    accel = np.diff(body.q_rate[0, air]) / DT_S
    np.testing.assert_allclose(accel, -G_MPS2, rtol=1e-9)


def test_bad_envelope_shape_raises():
    with pytest.raises(VehicleError):
        integrate_body_dynamics(np.zeros((3, 10)))


def test_power_formula_terms():
    v, crr = 1.5, 0.05
    mg = M * G_MPS2
    p = compute_power_w(np.array([v]), np.array([0.0]), np.array([0.0]), np.array([crr]),
                        np.array([0.0]), np.array([0.0]), 0.45)
    assert p[0] == pytest.approx(V.hotel_power_w + crr * mg * v / V.drivetrain_efficiency)
    slope = 0.05
    up = compute_power_w(np.array([v]), np.array([0.0]), np.array([0.0]), np.array([crr]),
                         np.array([slope]), np.array([0.0]), 0.45)
    assert up[0] - p[0] == pytest.approx(mg * v * (slope + crr * (np.sqrt(1 - slope**2) - 1))
                                         / V.drivetrain_efficiency)
    turn = compute_power_w(np.array([0.0]), np.array([0.6]), np.array([0.0]), np.array([crr]),
                           np.array([0.0]), np.array([0.0]), 0.45)
    assert turn[0] == pytest.approx(V.hotel_power_w + 0.45 * mg * V.wheelbase_m / 2 * 0.6
                                    / V.drivetrain_efficiency)
    rest = compute_power_w(np.zeros(1), np.zeros(1), np.zeros(1), np.array([crr]), np.zeros(1),
                           np.zeros(1), 0.45)
    assert rest[0] == V.hotel_power_w
    assert vegetation_drag_n(np.ones(1), np.full(1, 3.5), np.zeros(1))[0] == 0.0


@pytest.mark.parametrize("case, crr, canopy_m, lad, low_w, high_w", [
    ("packed trail", 0.045, 0.0, 0.0, 450.0, 650.0),
    ("moss", 0.10, 0.0, 0.0, 850.0, 1150.0),
    ("tall grass", 0.14, 1.0, 3.5, 1400.0, 2200.0),
])
def test_straight_power_per_terrain(case, crr, canopy_m, lad, low_w, high_w):
    world = world_with(lambda x, y: 0 * x + 0 * y, resolution_m=0.05, crr=crr,
                       canopy_height_m=canopy_m, leaf_area_density=lad)
    path = straight_path(1.5, 4.0, x0=-3.0)
    motion = simulate_vehicle(world, path, np.random.default_rng(1))
    assert low_w < motion.power_w[1000:].mean() < high_w


def test_slope_costs_potential_energy_and_descents_do_not_regenerate():
    slope = 0.05
    world = world_with(lambda x, y: slope * x + 0 * y, resolution_m=0.05)
    up = simulate_vehicle(world, straight_path(1.5, 4.0, x0=-3.0), np.random.default_rng(1))
    down = simulate_vehicle(world, straight_path(1.5, 4.0, x0=3.0, yaw=np.pi),
                            np.random.default_rng(1))
    flat = simulate_vehicle(world_with(lambda x, y: 0 * x + 0 * y, resolution_m=0.05),
                            straight_path(1.5, 4.0, x0=-3.0), np.random.default_rng(1))
    climb = (up.power_w[1000:] - flat.power_w[1000:]).mean()
    assert climb == pytest.approx(M * G_MPS2 * np.sin(np.arctan(slope)) * 1.5
                                  / V.drivetrain_efficiency, rel=0.05)
    assert np.all(down.power_w >= V.hotel_power_w)
    assert down.power_w[1000:].mean() < flat.power_w[1000:].mean()


def test_battery_voltage_sags_with_current():
    power = np.array([200.0, 1000.0, 2500.0])
    voltage, current = battery_state(power)
    np.testing.assert_allclose(voltage * current, power)
    np.testing.assert_allclose(voltage, V.battery_voc_v - V.battery_resistance_ohm * current)
    assert np.all(current > 0) and np.all(np.diff(voltage) < 0)
    with pytest.raises(VehicleError):
        battery_state(np.array([1e6]))
