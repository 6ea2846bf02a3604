"""How much bare ground each camera sees through the vegetation, against Beer–Lambert.

For a set of camera poses, every pixel is traced twice with the same renderer: once in the world
and once in the same world without its canopy. The canopy-free trace says which ground point the
pixel looks at (and so its horizontal distance from the camera); the pixel sees bare ground when
the real trace hits ground at that same point. The fraction of such pixels per distance bin is the
measured visible-ground fraction, to compare with the gap probability

    P_gap = exp(-G · ∫ LAD dl)      (along the pixel's path inside the canopy, G = 0.5)

which over a uniform canopy lower than the camera is docs/simulator.md's exp(-G·LAI / cos θ);
clumping (Ω < 1) shows as the measured fraction exceeding the mean prediction.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pandas as pd

from uavterrain.sim.render.camera import PinholeCamera, every_nth_pixel
from uavterrain.sim.render.renderer import HitKind, RenderWorld, Scene, prepare_world, render_hits
from uavterrain.sim.world.world import World

G_LEAF = 0.5
#: a ground hit within this distance of the canopy-free hit point is the same ground point
SAME_POINT_M = 0.05


@dataclass(frozen=True)
class OcclusionSample:
    distance_m: np.ndarray     # (N,) horizontal camera-to-ground-point distance of each pixel
    visible: np.ndarray        # (N,) bool: the pixel sees that ground point
    optical_depth: np.ndarray  # (N,) ∫ LAD dl along the pixel's path inside the canopy, m^2/m^2


def bare_world(world: World) -> World:
    """The same world without its canopy."""
    zeros = np.zeros_like(world.canopy_height_m)
    return replace(world, canopy_height_m=zeros, leaf_area_density=zeros.copy())


def canopy_optical_depth(world: World, eye_m: np.ndarray, targets_m: np.ndarray,
                         samples: int = 96) -> np.ndarray:
    """(N,) ∫ LAD dl along the segments from ``eye_m`` (3,) to ``targets_m`` (N, 3), inside the
    canopy slab [ground, ground + canopy height] of the world (midpoint rule)."""
    frac = (np.arange(samples) + 0.5) / samples
    points = (eye_m[None, None, :]
              + frac[None, :, None] * (targets_m[:, None, :] - eye_m[None, None, :]))
    x, y, z = points[..., 0], points[..., 1], points[..., 2]
    ok = world.contains(x, y)
    xs, ys = np.where(ok, x, targets_m[:, None, 0]), np.where(ok, y, targets_m[:, None, 1])
    ground = world.sample("height_m", xs, ys)
    top = ground + world.sample("canopy_height_m", xs, ys)
    lad = world.sample("leaf_area_density", xs, ys)
    inside = ok & (z >= ground) & (z <= top)
    step = np.linalg.norm(targets_m - eye_m[None, :], axis=1) / samples
    return np.sum(np.where(inside, lad, 0.0), axis=1) * step


def sample_visibility(rw: RenderWorld, rw_bare: RenderWorld, camera: PinholeCamera,
                      T_world_cam: np.ndarray, scene: Scene = Scene(),
                      pixel_step: int = 3) -> OcclusionSample:
    """Visibility of the canopy-free ground points of every ``pixel_step``-th pixel of a frame
    (along rows and columns; only those pixels' centre rays are traced)."""
    sparse = every_nth_pixel(camera, pixel_step)
    real = render_hits(rw, sparse, T_world_cam, scene, max_subsamples=1)
    bare = render_hits(rw_bare, sparse, T_world_cam, scene, max_subsamples=1)
    ground = bare.kind == HitKind.GROUND
    target = bare.point_m[ground].astype(np.float64)
    hit = real.point_m[ground].astype(np.float64)
    same = ((real.kind[ground] == HitKind.GROUND)
            & (np.linalg.norm(hit - target, axis=1) < SAME_POINT_M))
    eye = np.asarray(T_world_cam, dtype=np.float64)[:3, 3]
    depth = canopy_optical_depth(rw.world, eye, target)
    return OcclusionSample(np.hypot(*(target[:, :2] - eye[:2]).T), same, depth)


def visibility_curve(samples: list[OcclusionSample], edges_m: np.ndarray) -> pd.DataFrame:
    """Per distance bin: measured visible fraction, Beer–Lambert prediction, pixel count."""
    d = np.concatenate([s.distance_m for s in samples])
    vis = np.concatenate([s.visible for s in samples])
    predicted = np.exp(-G_LEAF * np.concatenate([s.optical_depth for s in samples]))
    rows = []
    for lo, hi in zip(edges_m[:-1], edges_m[1:]):
        sel = (d >= lo) & (d < hi)
        if sel.sum() == 0:
            continue
        rows.append({"distance_lo_m": lo, "distance_hi_m": hi, "pixels": int(sel.sum()),
                     "visible_fraction": float(vis[sel].mean()),
                     "beer_lambert": float(predicted[sel].mean())})
    return pd.DataFrame(rows)


def nadir_visibility(samples: list[OcclusionSample]) -> dict[str, float]:
    """Whole-frame visible fraction of a nadir view, with its Beer–Lambert prediction."""
    vis = np.concatenate([s.visible for s in samples])
    predicted = np.exp(-G_LEAF * np.concatenate([s.optical_depth for s in samples]))
    return {"visible_fraction": float(vis.mean()), "beer_lambert": float(predicted.mean()),
            "pixels": int(vis.size)}


def prepare_pair(world: World) -> tuple[RenderWorld, RenderWorld]:
    """Render-ready copies of a world with and without its canopy."""
    return prepare_world(world), prepare_world(bare_world(world))


def measure_site_visibility(world: World, truth, flight, mount, scale: int, frames: int = 4,
                            edges_m: np.ndarray | None = None,
                            ) -> tuple[pd.DataFrame, dict[str, float]]:
    """The visibility curve of the ground camera and the nadir fraction of the drone on one site.

    ``frames`` instants are spread over the straight runs of ``truth``; the ground camera is at
    its ``mount`` on the true robot pose, the drone at its flight pose nearest in time.
    ``edges_m`` are the distance bin edges (m), by default 1 m bins from 1 to 10 m.
    """
    from uavterrain.sim.record.capture import pose_at
    from uavterrain.sim.render.camera import camera_pose, mavic_3e, nadir_pose, zed_x_left
    from uavterrain.sim.render.renderer import robot_box

    if edges_m is None:
        edges_m = np.arange(1.0, 11.0, 1.0)
    rw, rw_bare = prepare_pair(world)
    straight = np.flatnonzero(truth.segment == "straight")
    picks = truth.t[straight[np.linspace(0, len(straight) - 1, frames).astype(int)]]
    ground_samples, nadir_samples = [], []
    for t, T_world_base in zip(picks, pose_at(truth, picks)):
        scene = Scene(bodies=(robot_box(T_world_base),), lighting=rw.lighting)
        ground_samples.append(sample_visibility(rw, rw_bare, zed_x_left(scale),
                                                camera_pose(T_world_base, mount.transform()),
                                                scene))
        k = int(np.argmin(np.abs(flight.t - t)))
        T_drone = nadir_pose(tuple(flight.position_m[k]), float(flight.yaw_rad[k]),
                             tuple(flight.tilt_rad[k]))
        nadir_samples.append(sample_visibility(rw, rw_bare, mavic_3e(scale), T_drone, scene))
    return visibility_curve(ground_samples, edges_m), nadir_visibility(nadir_samples)
