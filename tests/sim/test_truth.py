"""Sim truth written with the module's writers reads back as the objects it came from."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from uavterrain.sim.config import GeodeticOrigin
from uavterrain.sim.record.truth import (
    MOTION_COLUMNS,
    TruthError,
    add_truth_items,
    list_truth_sessions,
    read_motion,
    read_truth,
    read_world,
    write_site_truth,
    write_truth_readme,
)
from uavterrain.sim.records import TrueMotion
from uavterrain.sim.world.world import LAYERS, World, flat_world

ORIGIN = GeodeticOrigin(47.3216, -71.1473, 670.0)


def make_motion(n: int = 500, t0_s: float = 1693400000.0 + 1 / 3) -> TrueMotion:
    t = t0_s + np.arange(n) * 0.01
    s = np.linspace(0.0, 1.0, n)
    segment = np.where(s < 0.2, "idle", np.where(s < 0.9, "straight", "brake")).astype(object)
    return TrueMotion(t=t, x_m=1.5 * s, y_m=0.1 * s**2, z_m=0.01 * np.sin(20 * s),
                      roll_rad=0.01 * s, pitch_rad=-0.02 * s, yaw_rad=np.full(n, 0.3),
                      speed_mps=np.clip(3 * s, 0, 1.5), yaw_rate_radps=np.zeros(n),
                      segment=segment, power_w=400 + 100 * s)


def make_world() -> World:
    world = flat_world(size_m=2.0, resolution_m=0.05, site="quarry")
    world.height_m[:] = np.random.default_rng(1).normal(0, 0.01, world.shape).astype(np.float32)
    return world


@pytest.fixture
def written(tmp_path: Path) -> Path:
    extra = {"imu_extrinsic": np.eye(4), "drone": {"clock_offset_s": np.float64(12.345678901)}}
    write_site_truth(tmp_path, "quarry", make_world(), make_motion(), extra, origin=ORIGIN)
    return tmp_path


def test_world_and_motion_read_back_exactly(written: Path) -> None:
    world, back = make_world(), read_world(written, "quarry")
    for name in LAYERS:
        np.testing.assert_array_equal(getattr(back, name), getattr(world, name))
    assert (back.site, back.resolution_m, back.origin_xy_m) == (world.site, world.resolution_m,
                                                                 world.origin_xy_m)
    motion, got = make_motion(), read_motion(written, "quarry")
    for f in dataclasses.fields(TrueMotion):
        assert np.array_equal(getattr(got, f.name), getattr(motion, f.name)), f.name
    assert got.t.dtype == np.float64 and list(got.segment[:1]) == ["idle"]


def test_truth_yaml_holds_origin_clock_and_extra_items(written: Path) -> None:
    doc = read_truth(written, "quarry")
    assert doc["session"] == "quarry" and doc["site"] == "quarry"
    assert doc["enu_origin"] == dataclasses.asdict(ORIGIN)
    motion = make_motion()
    assert doc["clock"]["motion_start_s"] == motion.t[0]  # float64 survives YAML exactly
    assert doc["clock"]["motion_rate_hz"] == pytest.approx(100.0, rel=1e-6)
    assert doc["motion"]["rows"] == len(motion)
    assert doc["world"]["shape"] == list(make_world().shape)
    assert doc["imu_extrinsic"] == np.eye(4).tolist()
    assert doc["drone"]["clock_offset_s"] == 12.345678901


def test_later_items_are_added_without_clobbering(written: Path) -> None:
    add_truth_items(written, "quarry", {"ground_camera_extrinsic": {"xyz_m": [0.7, 0.0, 0.8]}})
    assert read_truth(written, "quarry")["ground_camera_extrinsic"]["xyz_m"] == [0.7, 0.0, 0.8]
    with pytest.raises(TruthError, match="already holds"):
        add_truth_items(written, "quarry", {"imu_extrinsic": np.zeros(3)})
    add_truth_items(written, "quarry", {"imu_extrinsic": np.zeros(3)}, replace=True)
    assert read_truth(written, "quarry")["imu_extrinsic"] == [0.0, 0.0, 0.0]
    with pytest.raises(TruthError, match="reserved"):
        add_truth_items(written, "quarry", {"clock": 1.0})
    assert read_truth(written, "quarry")["clock"]["time_base"].startswith("robot clock")


def test_sessions_are_written_whole_or_not_at_all(written: Path) -> None:
    with pytest.raises(TruthError, match="exists already"):
        write_site_truth(written, "quarry", make_world(), make_motion())
    with pytest.raises(TruthError, match="cannot store a object"):
        write_site_truth(written, "gravel", make_world(), make_motion(), {"bad": object()})
    broken = make_world()
    broken.objects = None  # type: ignore[assignment]  # World.save fails half-way
    with pytest.raises(TruthError, match="writing sim truth"):
        write_site_truth(written, "mossy", broken, make_motion())
    assert [p.name for p in written.iterdir()] == ["quarry"]
    assert list_truth_sessions(written) == ["quarry"]
    write_site_truth(written, "quarry", make_world(), make_motion(50), overwrite=True)
    assert len(read_motion(written, "quarry")) == 50
    with pytest.raises(TruthError, match="no sim truth for session 'gravel'"):
        read_motion(written, "gravel")
    with pytest.raises(TruthError, match="plain folder name"):
        write_site_truth(written, "../x", make_world(), make_motion())


def test_readme_says_what_is_where(tmp_path: Path) -> None:
    text = write_truth_readme(tmp_path / "sim_truth").read_text()
    assert set(MOTION_COLUMNS) == {f.name for f in dataclasses.fields(TrueMotion)}
    for name in [*LAYERS, *MOTION_COLUMNS, "motion.parquet", "truth.yaml", "world/layers.npz",
                 "sim_check"]:
        assert name in text, name
