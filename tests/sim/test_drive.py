"""The planned drive against its kinematic contract: speed, margin, segments, continuity."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from uavterrain.sim.config import DriveConfig
from uavterrain.sim.vehicle.drive import DT_S, DriveError, plan_drive
from uavterrain.sim.world.world import flat_world

DRIVE = DriveConfig(speed_mps=1.5, straight_s=40.0, idle_start_s=3.0, idle_end_s=1.5,
                    turn_rate_radps=0.6, accel_mps2=0.6, corrections_per_min=6.0, margin_m=3.0)


@pytest.fixture(scope="module")
def world():
    return flat_world(24.0, 0.1)


@pytest.fixture(scope="module")
def path(world):
    return plan_drive(world, DRIVE, np.random.default_rng(7))


def _runs(mask: np.ndarray) -> list[slice]:
    """Contiguous True stretches of a boolean mask."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    return [slice(a, b) for a, b in zip(edges[::2], edges[1::2])]


def test_sampled_at_1khz_from_zero(path):
    assert path.t[0] == 0.0
    np.testing.assert_allclose(np.diff(path.t), DT_S, rtol=1e-9)
    assert {len(path.x), len(path.yaw), len(path.speed), len(path.segment)} == {len(path.t)}


def test_straight_runs_at_commanded_speed(path):
    straight = path.segment == "straight"
    rel = np.abs(path.speed[straight] / DRIVE.speed_mps - 1.0)
    assert np.all(rel < 0.05)
    assert 0.003 < np.std(path.speed[straight]) / DRIVE.speed_mps < 0.03   # hidden wander exists


def test_straight_time_and_idle_periods(path):
    assert np.count_nonzero(path.segment == "straight") * DT_S == pytest.approx(DRIVE.straight_s,
                                                                               abs=2 * DT_S)
    first_move = np.flatnonzero(path.segment != "idle")[0]
    last_move = np.flatnonzero(path.segment != "idle")[-1]
    assert first_move * DT_S == pytest.approx(DRIVE.idle_start_s, abs=2 * DT_S)
    assert (len(path) - 1 - last_move) * DT_S == pytest.approx(DRIVE.idle_end_s, abs=2 * DT_S)
    idle = path.segment == "idle"
    assert np.all(path.speed[idle] == 0) and np.all(path.yaw_rate[idle] == 0)


def test_runs_stay_inside_margin(world, path):
    assert np.all(world.contains(path.x, path.y, margin_m=DRIVE.margin_m))
    # and the robot really criss-crosses the site rather than shuffling in one corner
    x_min, x_max, y_min, y_max = world.extent_m
    assert np.ptp(path.x) > 0.5 * (x_max - x_min - 2 * DRIVE.margin_m)
    assert np.ptp(path.y) > 0.5 * (y_max - y_min - 2 * DRIVE.margin_m)


def test_turns_are_spot_turns_at_turn_rate(path):
    turn = path.segment == "turn"
    assert len(_runs(turn)) >= 2
    assert np.all(path.speed[turn] == 0)
    assert np.max(np.abs(path.yaw_rate)) <= DRIVE.turn_rate_radps + 1e-9
    peaks = [np.max(np.abs(path.yaw_rate[s])) for s in _runs(turn)]
    assert max(peaks) == pytest.approx(DRIVE.turn_rate_radps, rel=1e-6)


def test_corrections_shift_the_line_but_keep_heading(path):
    runs = _runs(path.segment == "correction")
    assert len(runs) >= 1
    for s in runs:
        peak = np.max(np.abs(path.yaw_rate[s]))
        assert 0.1 < peak < 0.4
        assert 1.0 - 2 * DT_S <= (s.stop - s.start) * DT_S <= 2.0 + 2 * DT_S
        assert path.yaw[s.stop] == pytest.approx(path.yaw[s.start - 1], abs=1e-3)
        heading = path.yaw[s.start - 1]
        dx, dy = path.x[s.stop] - path.x[s.start - 1], path.y[s.stop] - path.y[s.start - 1]
        lateral = -np.sin(heading) * dx + np.cos(heading) * dy
        assert 0.02 < abs(lateral) < 0.6
    straight = path.segment == "straight"
    assert np.all(path.yaw_rate[straight] == 0)


def test_heading_constant_on_straight_runs(path):
    for s in _runs(path.segment == "straight"):
        assert np.ptp(path.yaw[s]) < 1e-9
        heading = path.yaw[s.start]
        step = np.hypot(np.diff(path.x[s]), np.diff(path.y[s]))
        direction = np.arctan2(np.diff(path.y[s]), np.diff(path.x[s]))
        assert np.allclose(np.angle(np.exp(1j * (direction - heading))), 0, atol=1e-6)
        assert np.allclose(step / DT_S, path.speed[s][:-1], rtol=1e-6)


def test_profiles_are_continuous(path):
    # a jump would put a spike into the simulated IMU
    assert np.max(np.abs(np.diff(path.speed))) <= DRIVE.accel_mps2 * DT_S * 1.2
    # spot turns ramp at 1.5 rad/s², the shortest, strongest correction pulse at 2π·0.35/1 s
    assert np.max(np.abs(np.diff(path.yaw_rate))) <= 2 * np.pi * 0.35 * DT_S * 1.01
    assert np.max(np.abs(np.diff(path.yaw))) <= DRIVE.turn_rate_radps * DT_S * 1.01
    assert np.max(np.abs(path.accel)) <= DRIVE.accel_mps2 * 1.2


def test_segment_order(path):
    codes = [path.segment[s.start] for s in _runs(np.ones(len(path), bool))]
    assert codes == ["idle"]
    starts = np.concatenate([[0], np.flatnonzero(path.segment[1:] != path.segment[:-1]) + 1])
    changes = path.segment[starts]
    for before, after in zip(changes[:-1], changes[1:]):
        assert (before, after) in {("idle", "accelerate"), ("accelerate", "straight"),
                                   ("straight", "correction"), ("correction", "straight"),
                                   ("straight", "brake"), ("brake", "idle"), ("idle", "turn"),
                                   ("turn", "idle")}


def test_too_small_site_raises():
    with pytest.raises(DriveError, match="too small"):
        plan_drive(flat_world(8.0, 0.1), DRIVE, np.random.default_rng(0))


@pytest.mark.parametrize("seed", range(12))
def test_smallest_sites_still_plan(seed):
    # the smoke profile: a 14 m site with a 3 m margin leaves an 8 m square for the runs
    small = flat_world(14.0, 0.5)
    drive = dataclasses.replace(DRIVE, straight_s=12.0)
    path = plan_drive(small, drive, np.random.default_rng(seed))
    assert np.all(small.contains(path.x, path.y, margin_m=drive.margin_m))
    assert np.count_nonzero(path.segment == "straight") * DT_S == pytest.approx(12.0, abs=2 * DT_S)


def test_deterministic(world, path):
    again = plan_drive(world, DRIVE, np.random.default_rng(7))
    for f in dataclasses.fields(path):
        np.testing.assert_array_equal(getattr(path, f.name), getattr(again, f.name))
    other = plan_drive(world, DRIVE, np.random.default_rng(8))
    assert len(other) != len(path) or not np.array_equal(other.x, path.x)


def test_no_straight_driving_is_just_rest(world):
    drive = dataclasses.replace(DRIVE, straight_s=0.0)
    rest = plan_drive(world, drive, np.random.default_rng(1))
    assert len(rest) * DT_S == pytest.approx(drive.idle_start_s + drive.idle_end_s, abs=2 * DT_S)
    assert set(rest.segment) == {"idle"}
