"""Discrete terrain objects: rocks, roots, logs, holes and ruts, drawn and stamped into rasters.

``draw_*`` functions return one :data:`OBJECT_COLUMNS` row per object (ENU metres, the ground
truth kept in ``World.objects``); ``stamp_*`` functions add their relief (m) to a raster in place.
Relief is relative to the local ground, so an object follows the slope it lies on.

Columns: ``length_m``/``width_m`` are the object's extents along/across ``yaw_rad`` (ENU,
counter-clockwise from east); ``height_m`` its protrusion above the ground (negative: depth of a
hole or rut); ``layer`` the raster it lives in (``height_m`` or ``hidden_relief_m``); ``under``
what covers it (``none``, ``canopy`` or ``moss``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from uavterrain.sim.errors import SimError
from uavterrain.sim.world.stamping import stamp_stones

OBJECT_COLUMNS = ["kind", "x", "y", "length_m", "width_m", "height_m", "yaw_rad", "layer", "under"]


class ObjectError(SimError, ValueError):
    """An object request is malformed (rate, size range, raster)."""


@dataclass(frozen=True)
class Raster:
    """Geometry of a world raster: ``[i, j]`` is at ``x = x0 + j·res``, ``y = y0 + i·res``."""

    shape: tuple[int, int]
    resolution_m: float
    origin_xy_m: tuple[float, float]

    def axes(self) -> tuple[np.ndarray, np.ndarray]:
        """``(x (1, W), y (H, 1))`` cell-centre coordinates, m, float32 for broadcasting."""
        x0, y0 = self.origin_xy_m
        x = (x0 + self.resolution_m * np.arange(self.shape[1], dtype=np.float64)).astype(np.float32)
        y = (y0 + self.resolution_m * np.arange(self.shape[0], dtype=np.float64)).astype(np.float32)
        return x[None, :], y[:, None]

    def window(self, x: float, y: float, radius_m: float,
               ) -> tuple[tuple[slice, slice], np.ndarray, np.ndarray] | None:
        """Slices and local ``(dx (1, w), dy (h, 1))`` (m, from ``(x, y)``) of a square window.

        None when the window misses the raster.
        """
        x0, y0 = self.origin_xy_m
        res = self.resolution_m
        j0 = max(int(np.floor((x - radius_m - x0) / res)), 0)
        j1 = min(int(np.ceil((x + radius_m - x0) / res)) + 1, self.shape[1])
        i0 = max(int(np.floor((y - radius_m - y0) / res)), 0)
        i1 = min(int(np.ceil((y + radius_m - y0) / res)) + 1, self.shape[0])
        if i0 >= i1 or j0 >= j1:
            return None
        dx = (x0 + res * np.arange(j0, j1) - x).astype(np.float32)[None, :]
        dy = (y0 + res * np.arange(i0, i1) - y).astype(np.float32)[:, None]
        return (slice(i0, i1), slice(j0, j1)), dx, dy

    def inside(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Whether the nearest cell of each ENU point (m) lies on the raster."""
        i = np.round((np.asarray(y) - self.origin_xy_m[1]) / self.resolution_m).astype(int)
        j = np.round((np.asarray(x) - self.origin_xy_m[0]) / self.resolution_m).astype(int)
        return (i >= 0) & (i < self.shape[0]) & (j >= 0) & (j < self.shape[1])

    def cell_of(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(i, j)`` of the nearest cell of each ENU point (m), clipped to the raster."""
        i = np.round((np.asarray(y) - self.origin_xy_m[1]) / self.resolution_m).astype(int)
        j = np.round((np.asarray(x) - self.origin_xy_m[0]) / self.resolution_m).astype(int)
        return np.clip(i, 0, self.shape[0] - 1), np.clip(j, 0, self.shape[1] - 1)


def object_frame(kind: str, x, y, length_m, width_m, height_m, yaw_rad, layer: str = "height_m",
                 under: str = "none") -> pd.DataFrame:
    """Rows of :data:`OBJECT_COLUMNS` for arrays of one kind of object."""
    x = np.atleast_1d(np.asarray(x, dtype=np.float64))
    n = len(x)
    numbers = {"x": x, "y": y, "length_m": length_m, "width_m": width_m, "height_m": height_m,
               "yaw_rad": yaw_rad}
    cols = {k: np.broadcast_to(np.asarray(v, dtype=np.float64), (n,)) for k, v in numbers.items()}
    return pd.DataFrame({"kind": [kind] * n, **cols, "layer": [layer] * n, "under": [under] * n},
                        columns=OBJECT_COLUMNS)


def _poisson_points(raster: Raster, rate_per_m2: float, rng: np.random.Generator,
                    within: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    if rate_per_m2 < 0:
        raise ObjectError(f"object rate must be >= 0 per m^2, got {rate_per_m2}")
    x0, y0 = raster.origin_xy_m
    w = (raster.shape[1] - 1) * raster.resolution_m
    h = (raster.shape[0] - 1) * raster.resolution_m
    n = rng.poisson(rate_per_m2 * w * h)
    x = x0 + w * rng.random(n)
    y = y0 + h * rng.random(n)
    if within is not None:
        # thinning a Poisson process by the mask keeps the rate per m^2 of the masked area
        keep = within[raster.cell_of(x, y)]
        x, y = x[keep], y[keep]
    return x, y


def draw_rocks(raster: Raster, rate_per_m2: float, rng: np.random.Generator, *,
               median_height_m: float = 0.08, sigma_ln: float = 0.5,
               height_range_m: tuple[float, float] = (0.03, 0.25),
               width_range_m: tuple[float, float] = (0.10, 0.50),
               within: np.ndarray | None = None, kind: str = "rock", layer: str = "height_m",
               under: str = "none") -> pd.DataFrame:
    """Poisson rocks (per m² of ``within``), lognormal heights, footprints 2–4× their height."""
    x, y = _poisson_points(raster, rate_per_m2, rng, within)
    n = len(x)
    height = np.clip(median_height_m * np.exp(sigma_ln * rng.standard_normal(n)), *height_range_m)
    diameter = height * rng.uniform(2.2, 4.0, n)
    elongation = np.sqrt(rng.uniform(1.0, 1.6, n))
    length = np.clip(diameter * elongation, *width_range_m)
    width = np.clip(diameter / elongation, width_range_m[0], length)
    yaw = rng.uniform(-np.pi, np.pi, n)
    return object_frame(kind, x, y, length, width, height, yaw, layer, under)


def draw_holes(raster: Raster, rate_per_m2: float, rng: np.random.Generator,
               within: np.ndarray | None = None) -> pd.DataFrame:
    """Poisson holes 0.3–1.0 m across, 3–12 cm deep (``height_m`` negative)."""
    x, y = _poisson_points(raster, rate_per_m2, rng, within)
    n = len(x)
    length = rng.uniform(0.3, 1.0, n)
    width = length / rng.uniform(1.0, 1.8, n)
    return object_frame("hole", x, y, length, width, -rng.uniform(0.03, 0.12, n),
                        rng.uniform(-np.pi, np.pi, n))


def draw_logs(raster: Raster, rate_per_m2: float, rng: np.random.Generator, *,
              diameter_range_m: tuple[float, float] = (0.10, 0.25),
              length_range_m: tuple[float, float] = (1.5, 4.0),
              within: np.ndarray | None = None) -> pd.DataFrame:
    """Fallen logs lying on the ground, 10–30 % of their diameter sunk in."""
    x, y = _poisson_points(raster, rate_per_m2, rng, within)
    n = len(x)
    diameter = rng.uniform(*diameter_range_m, n)
    top = diameter * (1.0 - rng.uniform(0.1, 0.3, n))
    return object_frame("log", x, y, rng.uniform(*length_range_m, n), diameter, top,
                        rng.uniform(-np.pi, np.pi, n))


def _local_uv(dx: np.ndarray, dy: np.ndarray, yaw: float) -> tuple[np.ndarray, np.ndarray]:
    c, s = np.float32(np.cos(yaw)), np.float32(np.sin(yaw))
    return dx * c + dy * s, -dx * s + dy * c


def stamp_rocks(relief: np.ndarray, raster: Raster, rocks: pd.DataFrame,
                cover: np.ndarray | None = None) -> None:
    """Raise ``relief`` (m) by rounded ellipsoidal rocks; mark their footprint in ``cover``.

    The profile exponent 0.6 (< 1) gives steep flanks and a rounded top, like a half-buried stone;
    the footprint is where ρ² < 0.9 (:func:`~uavterrain.sim.world.stamping.stamp_stones`).
    """
    stamp_stones(relief, raster, *(rocks[c].to_numpy(np.float64) for c in
                                   ("x", "y", "length_m", "width_m", "height_m", "yaw_rad")),
                 exponent=0.6, cover=cover, cover_rho2=0.9)


def stamp_holes(relief: np.ndarray, raster: Raster, holes: pd.DataFrame) -> None:
    """Lower ``relief`` (m) by cosine-bowl holes (``height_m`` < 0 is the depth)."""
    for r in holes.itertuples(index=False):
        win = raster.window(r.x, r.y, 0.5 * r.length_m)
        if win is None:
            continue
        sl, dx, dy = win
        u, v = _local_uv(dx, dy, r.yaw_rad)
        rho = np.sqrt((u / (0.5 * r.length_m)) ** 2 + (v / (0.5 * r.width_m)) ** 2)
        z = np.float32(r.height_m) * 0.5 * (1.0 + np.cos(np.pi * np.clip(rho, 0.0, 1.0)))
        np.minimum(relief[sl], z.astype(np.float32), out=relief[sl])


def stamp_ridges(relief: np.ndarray, raster: Raster, ridges: pd.DataFrame,
                 cover: np.ndarray | None = None, taper: float = 0.5) -> None:
    """Raise ``relief`` by roots or logs: ridges of half-elliptic or circular section.

    A log (``kind == 'log'``) is a straight cylinder of diameter ``width_m`` whose top is
    ``height_m`` above the ground. A root bows sideways by ``bend_m`` at its middle (column
    optional), wiggles slightly, thins by ``taper`` from its thick end (``width_m``, ``height_m``)
    to its tip and dives into the ground at both ends.
    """
    for r in ridges.itertuples(index=False):
        half = 0.5 * r.length_m
        bend = getattr(r, "bend_m", 0.0)
        bend = 0.0 if not np.isfinite(bend) else float(bend)
        win = raster.window(r.x, r.y, half + r.width_m + abs(bend))
        if win is None:
            continue
        sl, dx, dy = win
        u, v = _local_uv(dx, dy, r.yaw_rad)
        if r.kind == "log":
            radius = np.float32(0.5 * r.width_m)
            z = (r.height_m - radius) + np.sqrt(np.clip(radius**2 - v * v, 0.0, None))
            z = np.where((np.abs(u) <= half) & (np.abs(v) < radius), z, 0.0).astype(np.float32)
        else:
            t = np.clip(u / np.float32(half), -1.0, 1.0)
            # the wiggle's phase comes from the position so the row alone fixes the shape
            phase = (7.3 * r.x + 3.1 * r.y) % (2 * np.pi)
            centre = bend * (1.0 - t * t) + 0.02 * half * np.sin(3.0 * np.pi * t + phase)
            scale = 1.0 - taper * 0.5 * (t + 1.0)
            half_w = 0.5 * r.width_m * scale
            section = np.sqrt(np.clip(1.0 - ((v - centre) / half_w) ** 2, 0.0, None))
            dive = smoothstep_ends(t)
            z = np.float32(r.height_m) * scale * section * dive * (np.abs(u) <= half)
            z = z.astype(np.float32)
        np.maximum(relief[sl], z, out=relief[sl])
        if cover is not None:
            cover[sl] |= z > 0.2 * r.height_m


def smoothstep_ends(t: np.ndarray, ramp: float = 0.1) -> np.ndarray:
    """1 in the middle of ``t`` ∈ [−1, 1], easing to 0 over ``ramp`` at both ends."""
    x = np.clip((1.0 - np.abs(t)) / ramp, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def draw_ruts(raster: Raster, n_pairs: int, rng: np.random.Generator) -> pd.DataFrame:
    """Pairs of tyre ruts crossing the site: one row per pair (``width_m`` of one groove).

    ``length_m`` is the track spacing (centre to centre of the two grooves) - a rut pair runs
    across the whole raster along ``yaw_rad`` through ``(x, y)``.
    """
    x0, y0 = raster.origin_xy_m
    w = (raster.shape[1] - 1) * raster.resolution_m
    h = (raster.shape[0] - 1) * raster.resolution_m
    n = int(n_pairs)
    x = x0 + w * rng.uniform(0.25, 0.75, n)
    y = y0 + h * rng.uniform(0.25, 0.75, n)
    return object_frame("rut", x, y, rng.uniform(1.6, 1.9, n), rng.uniform(0.25, 0.40, n),
                        -rng.uniform(0.03, 0.08, n), rng.uniform(-np.pi, np.pi, n))


def carve_ruts(relief: np.ndarray, raster: Raster, ruts: pd.DataFrame,
               rng: np.random.Generator, depth_scale: np.ndarray | None = None) -> None:
    """Lower ``relief`` (m) along the rut pairs: cos² grooves that wander and vary in depth.

    ``depth_scale``: (H, W) factor on the groove depth per cell (the site's ruggedness), 1 if None.
    """
    xs, ys = raster.axes()
    for r in ruts.itertuples(index=False):
        c, s = np.float32(np.cos(r.yaw_rad)), np.float32(np.sin(r.yaw_rad))
        v = -(xs - np.float32(r.x)) * s + (ys - np.float32(r.y)) * c
        # only the band the grooves can reach is evaluated: a rut pair covers ~10 % of a site
        band = np.nonzero(np.abs(v) < 0.5 * r.length_m + r.width_m + 0.2)
        v = v[band]
        u = (xs[0, band[1]] - np.float32(r.x)) * c + (ys[band[0], 0] - np.float32(r.y)) * s
        phase = rng.uniform(0, 2 * np.pi, 3)
        wander = 0.15 * np.sin(2 * np.pi * u / 11.0 + phase[0])
        depth = np.float32(-r.height_m) * (0.75 + 0.25 * np.sin(2 * np.pi * u / 4.3 + phase[1])
                                           * np.sin(2 * np.pi * u / 1.7 + phase[2]))
        if depth_scale is not None:
            depth = depth * depth_scale[band]
        cut = np.zeros_like(v)
        for offset in (-0.5 * r.length_m, 0.5 * r.length_m):
            d = np.abs(v - wander - np.float32(offset)) / np.float32(0.5 * r.width_m)
            d = np.minimum(d, 1.0)
            np.minimum(cut, -depth * np.cos(0.5 * np.pi * d) ** 2, out=cut)
        relief[band] = np.minimum(relief[band], cut)
