"""What the geometry predicts for the paper's vegetation question: can either camera see the
rocks under the grass?

The paper expects the drone to win on vegetation because it looks down through the canopy while
the ground camera looks along it. For every rock of a world that lies under the canopy
(``objects.under == "canopy"``), the chance that a line of sight from the camera reaches its top
is Beer–Lambert's gap probability ``exp(−G·Ω·∫ LAD dl)`` along that line inside the canopy
(:func:`~uavterrain.sim.render.occlusion.canopy_optical_depth`, G = 0.5, Ω the site's clumping
index): from the drone straight above at its altitude, and from the ground camera at its mount
height and a horizontal distance d, averaged over ``azimuths`` directions around the rock. A
prediction from geometry only, to set beside the learned result: it says nothing of whether a
visible rock is recognised.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from uavterrain.sim.render.occlusion import G_LEAF, canopy_optical_depth
from uavterrain.sim.world.world import World
from uavterrain.simcheck.errors import SimCheckError

__all__ = ["VisibilityError", "rock_top_visibility", "sessions_rock_visibility"]


class VisibilityError(SimCheckError, ValueError):
    """A camera height, altitude, distance or clumping index that cannot be used."""


def rock_top_visibility(world: World, camera_height_m: float, distances_m: Sequence[float],
                        drone_altitude_m: float, clumping: float = 1.0,
                        azimuths: int = 8) -> dict[str, object]:
    """Mean gap probability to the tops of the rocks under the canopy of ``world``.

    ``camera_height_m``: the ground camera's height above the ground (m); ``distances_m``: its
    horizontal distances from the rock (m); ``drone_altitude_m``: the drone's height above the
    ground (m), straight above the rock; ``clumping``: Ω in (0, 1] (1: a random canopy).
    Returns ``rocks`` (how many lie under canopy), ``drone`` and ``ground`` (distance → mean
    probability); NaNs where no rock lies under canopy.
    """
    if not 0 < clumping <= 1 or camera_height_m <= 0 or drone_altitude_m <= camera_height_m:
        raise VisibilityError(f"need 0 < clumping <= 1 and 0 < camera height < drone altitude, "
                              f"got {clumping}, {camera_height_m}, {drone_altitude_m}")
    if any(not d > 0 for d in distances_m):
        raise VisibilityError(f"distances must be > 0 m, got {list(distances_m)}")
    objects = world.objects
    if len(objects) and "under" in objects.columns:
        rocks = objects[(objects["kind"] == "rock") & (objects["under"] == "canopy")]
    else:
        rocks = objects.iloc[:0]
    x, y = rocks["x"].to_numpy(np.float64), rocks["y"].to_numpy(np.float64)
    inside = world.contains(x, y)
    x, y, height = x[inside], y[inside], rocks["height_m"].to_numpy(np.float64)[inside]
    out: dict[str, object] = {"rocks": len(x), "clumping": clumping,
                              "drone_altitude_m": drone_altitude_m,
                              "camera_height_m": camera_height_m}
    if not len(x):
        out.update(drone=float("nan"), ground={float(d): float("nan") for d in distances_m})
        return out
    top = np.column_stack([x, y, world.sample("height_m", x, y)])

    canopy_top = float(np.max(world.height_m + world.canopy_height_m))

    def gap(eyes: np.ndarray) -> np.ndarray:
        # the integral runs from where the sight line enters the slab the canopy can occupy: a
        # drone 10 m up would otherwise spend most of the quadrature's samples in empty air
        above = np.clip((eyes[:, 2] - canopy_top) / (eyes[:, 2] - top[:, 2]), 0.0, 1.0)
        entry = eyes + above[:, None] * (top - eyes)
        depth = np.array([canopy_optical_depth(world, eye, target[None, :])[0]
                          for eye, target in zip(entry, top)])
        return np.exp(-G_LEAF * clumping * depth)

    ground = top[:, 2] - height   # the rock's protrusion stands on the ground
    drone = gap(np.column_stack([x, y, ground + drone_altitude_m]))
    out["drone"] = float(drone.mean())
    by_distance = {}
    for d in distances_m:
        probabilities = []
        for phi in np.linspace(0.0, 2 * np.pi, azimuths, endpoint=False):
            ex, ey = x + d * np.cos(phi), y + d * np.sin(phi)
            ok = world.contains(ex, ey)
            ez = np.where(ok, world.sample("height_m", np.where(ok, ex, x), np.where(ok, ey, y)),
                          ground) + camera_height_m
            probabilities.append(gap(np.column_stack([ex, ey, ez])))
        by_distance[float(d)] = float(np.mean(probabilities))
    out["ground"] = by_distance
    return out


def sessions_rock_visibility(truth_dir, drone_altitude_m: float,
                             distances_m: Sequence[float] = (2.0, 3.0, 5.0, 10.0),
                             ) -> list[dict[str, object]]:
    """:func:`rock_top_visibility` of every sim-truth session with rocks under its canopy, from
    its recorded ground-camera mount height, with the session world's clumping index (median Ω
    of 1 m blocks of canopy)."""
    from uavterrain.sim.record.truth import list_truth_sessions, read_truth, read_world
    from uavterrain.sim.world.vegetation import block_clumping_index

    rows = []
    for session in list_truth_sessions(truth_dir):
        world = read_world(truth_dir, session)
        objects = world.objects
        if not len(objects) or "under" not in objects.columns or \
                not ((objects["kind"] == "rock") & (objects["under"] == "canopy")).any():
            continue
        mount = read_truth(truth_dir, session).get("ground_camera_extrinsics", {})
        height = float(mount.get("xyz_m", [0.0, 0.0, 0.8])[2])
        vegetated = world.canopy_height_m > 0
        block = max(1, int(round(1.0 / world.resolution_m)))
        omega = block_clumping_index(world.leaf_area_index(), vegetated, block)
        omega = 1.0 if not np.isfinite(omega) else float(np.clip(omega, 1e-3, 1.0))
        rows.append({"session": session, **rock_top_visibility(
            world, height, distances_m, drone_altitude_m, clumping=omega)})
    return rows
