"""The visibility measurement (notebook 00's figure) agrees with Beer–Lambert on a uniform
canopy."""

from __future__ import annotations

import numpy as np
import pytest

from uavterrain.sim.render import camera as cam
from uavterrain.sim.render.occlusion import (
    canopy_optical_depth,
    nadir_visibility,
    prepare_pair,
    sample_visibility,
    visibility_curve,
)
from uavterrain.sim.world.world import flat_world


def uniform_canopy(height_m: float = 0.5, lai: float = 2.0):
    w = flat_world(30.0, 0.02)
    w.canopy_height_m[:] = height_m
    w.leaf_area_density[:] = lai / height_m
    w.seed = 3
    return w


def test_optical_depth_of_a_slant_path_is_lai_over_cos() -> None:
    w = uniform_canopy(0.5, 2.0)
    eye = np.array([0.0, 0.0, 0.8])
    targets = np.array([[d, 0.0, 0.0] for d in (0.0, 1.0, 3.0)])
    cos = 0.8 / np.hypot(targets[:, 0], 0.8)
    # a camera above the canopy: the path inside it is canopy height / cos(theta)
    assert canopy_optical_depth(w, eye, targets, samples=400) == pytest.approx(2.0 / cos, rel=0.02)


def test_measured_visibility_follows_beer_lambert_and_falls_with_distance() -> None:
    w = uniform_canopy()
    rw, rw_bare = prepare_pair(w)
    T_zed = cam.camera_pose(cam.body_pose((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
                            cam.mount_transform((0.0, 0.0, 0.8), (0.0, 0.1, 0.0)))
    curve = visibility_curve([sample_visibility(rw, rw_bare, cam.zed_x_left(4), T_zed,
                                                pixel_step=1)],
                             np.array([1.0, 1.5, 2.0, 3.0, 4.0]))
    assert np.all(np.diff(curve["visible_fraction"]) < 0)
    near = curve.iloc[:2]
    assert np.allclose(near["visible_fraction"], near["beer_lambert"], rtol=0.2)
    nadir = nadir_visibility([sample_visibility(rw, rw_bare, cam.mavic_3e(4),
                                                cam.nadir_pose((0.0, 0.0, 10.0), 0.0))])
    assert nadir["visible_fraction"] == pytest.approx(np.exp(-0.5 * 2.0), rel=0.15)
    # from 2 m on the ground camera sees far less ground than the drone
    assert np.all(curve["visible_fraction"].iloc[2:] < 0.5 * nadir["visible_fraction"])


def test_a_sparse_sample_traces_the_same_rays_as_every_nth_pixel_of_the_full_frame() -> None:
    from uavterrain.sim.render.renderer import HitKind, render_hits

    w = uniform_canopy()
    rw, rw_bare = prepare_pair(w)
    T_zed = cam.camera_pose(cam.body_pose((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
                            cam.mount_transform((0.0, 0.0, 0.8), (0.0, 0.1, 0.0)))
    camera = cam.zed_x_left(4)
    full_real = render_hits(rw, camera, T_zed, max_subsamples=1)
    full_bare = render_hits(rw_bare, camera, T_zed, max_subsamples=1)
    ground = full_bare.kind[::3, ::3] == HitKind.GROUND
    expected_points = full_bare.point_m[::3, ::3][ground]
    sample = sample_visibility(rw, rw_bare, camera, T_zed, pixel_step=3)
    assert len(sample.distance_m) == ground.sum() > 1000
    np.testing.assert_allclose(sample.distance_m,
                               np.hypot(*(expected_points[:, :2] - T_zed[:2, 3]).T), atol=1e-3)
    seen = full_real.kind[::3, ::3][ground] == HitKind.GROUND
    assert np.mean(sample.visible == seen) > 0.99
