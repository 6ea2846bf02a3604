"""Compiled stamping of rounded stones, and the pebbles that give gravel its texture as relief.

A stone is a half-buried ellipsoid-like bump ``z = h·(1 − ρ²)^p`` with
``ρ² = (u/a)² + (v/b)²`` in its own axes (``a``, ``b`` the half-length and half-width, m): the
exponent ``p`` < 1 makes steep flanks and a rounded top. Its volume is ``π·a·b·h / (1 + p)``.
Stones overlap by the maximum of their heights (the higher one shows), never by a sum.

Pebbles are stones of 0.2–2.5 cm protrusion drawn per cell as an inhomogeneous Poisson process whose
intensity is the material's pebble density times the site's ruggedness ``w``: a gravel road's
grain, a crushed-rock pad's angular chips. They carry the fine texture of stony ground as relief,
so what a camera sees there comes from shading and sky occlusion of real bumps, not from painted
per-cell noise. Pebbles change no material and no albedo: a pebble of gravel is gravel. They are
too many to list (10⁵ per site): ``World.objects`` keeps the rocks, and the pebbles are part of
``height_m`` only.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from uavterrain.sim.errors import SimError
from uavterrain.sim.world.materials import material_table

if TYPE_CHECKING:  # objects.py stamps its rocks with this module's kernel
    from uavterrain.sim.world.objects import Raster

__all__ = ["PEBBLE_EXPONENT", "StampError", "draw_pebbles", "stamp_stones"]

#: profile exponent of a pebble: rounder than a rock (0.6), a plain half-ellipsoid at 0.5
PEBBLE_EXPONENT = 0.5
#: pebble heights: lognormal about the material's median, clipped to this range (m)
PEBBLE_HEIGHT_RANGE_M = (0.002, 0.025)


class StampError(SimError, ValueError):
    """Stone arrays of unequal length, a non-positive size, or a raster/field mismatch."""


@njit(cache=True)
def _stamp(relief, cover, mark, x0, y0, res, x, y, half_l, half_w, height, yaw, exponent,
           cover_rho2):
    rows, cols = relief.shape
    for k in range(x.shape[0]):
        a, b = half_l[k], half_w[k]
        reach = max(a, b)
        j0 = max(int(math.floor((x[k] - reach - x0) / res)), 0)
        j1 = min(int(math.ceil((x[k] + reach - x0) / res)) + 1, cols)
        i0 = max(int(math.floor((y[k] - reach - y0) / res)), 0)
        i1 = min(int(math.ceil((y[k] + reach - y0) / res)) + 1, rows)
        c, s = math.cos(yaw[k]), math.sin(yaw[k])
        for i in range(i0, i1):
            dy = y0 + res * i - y[k]
            for j in range(j0, j1):
                dx = x0 + res * j - x[k]
                u = (dx * c + dy * s) / a
                v = (-dx * s + dy * c) / b
                rho2 = u * u + v * v
                if rho2 >= 1.0:
                    continue
                z = height[k] * (1.0 - rho2) ** exponent
                if z > relief[i, j]:
                    relief[i, j] = z
                if mark and rho2 < cover_rho2:
                    cover[i, j] = True


def stamp_stones(relief: np.ndarray, raster: Raster, x: np.ndarray, y: np.ndarray,
                 length_m: np.ndarray, width_m: np.ndarray, height_m: np.ndarray,
                 yaw_rad: np.ndarray, *, exponent: float = 0.6, cover: np.ndarray | None = None,
                 cover_rho2: float = 0.9) -> None:
    """Raise ``relief`` (H, W) float32 m in place by N stones; mark ``cover`` where ρ² < cover_rho2.

    ``x, y`` (N,) ENU centres (m); ``length_m ≥ width_m`` (N,) full extents along/across ``yaw_rad``
    (N,) (ENU, counter-clockwise from east); ``height_m`` (N,) protrusion (m).

    >>> from uavterrain.sim.world.objects import Raster
    >>> r = Raster((5, 5), 0.1, (-0.2, -0.2))
    >>> relief = np.zeros(r.shape, np.float32)
    >>> stamp_stones(relief, r, *(np.array([v]) for v in (0.0, 0.0, 0.4, 0.4, 0.05, 0.0)))
    >>> round(float(relief[2, 2]), 4), float(relief[0, 2])   # top; the rim at 0.2 m is ground
    (0.05, 0.0)
    """
    arrays = [np.ascontiguousarray(a, dtype=np.float64).ravel()
              for a in (x, y, length_m, width_m, height_m, yaw_rad)]
    if len({len(a) for a in arrays}) != 1:
        raise StampError(f"stone arrays differ in length: {[len(a) for a in arrays]}")
    if len(arrays[0]) and not (np.all(arrays[2] > 0) and np.all(arrays[3] > 0)):
        raise StampError("stone length_m and width_m must be > 0")
    if relief.shape != raster.shape or relief.dtype != np.float32:
        raise StampError(f"relief must be float32 of the raster's shape {raster.shape}, got "
                         f"{relief.dtype} {relief.shape}")
    mark = cover is not None
    if mark and cover.shape != relief.shape:
        raise StampError(f"cover of shape {cover.shape} for relief of shape {relief.shape}")
    x, y, length, width, height, yaw = arrays
    x0, y0 = raster.origin_xy_m
    _stamp(relief, cover if mark else np.zeros((1, 1), np.bool_), mark, float(x0), float(y0),
           float(raster.resolution_m), x, y, 0.5 * length, 0.5 * width, height, yaw,
           float(exponent), float(cover_rho2))


def draw_pebbles(raster: Raster, material: np.ndarray, ruggedness: np.ndarray,
                 rng: np.random.Generator, sigma_ln: float = 0.3,
                 ) -> dict[str, np.ndarray]:
    """Pebble centres and sizes: Poisson per cell at density ``pebbles_per_m2[material] · w``.

    ``material`` (H, W) material indices, ``ruggedness`` (H, W) w > 0. Returns arrays ``x, y,
    length_m, width_m, height_m, yaw_rad`` (N,), for :func:`stamp_stones`. Heights are lognormal
    about the material's ``pebble_height_m`` (log-std ``sigma_ln``), footprints 2.2–3.5× the
    height, slightly elongated. The draws depend on w only through the counts.
    """
    if material.shape != raster.shape or np.shape(ruggedness) != raster.shape:
        raise StampError(f"material {material.shape} and ruggedness {np.shape(ruggedness)} must "
                         f"both have the raster's shape {raster.shape}")
    res = raster.resolution_m
    density = material_table("pebbles_per_m2")[material]
    if not density.any():
        return {k: np.zeros(0) for k in ("x", "y", "length_m", "width_m", "height_m", "yaw_rad")}
    counts = rng.poisson(density * np.asarray(ruggedness, np.float32) * np.float32(res * res))
    cells = np.flatnonzero(counts)
    cells = np.repeat(cells, counts.ravel()[cells])
    i, j = np.divmod(cells, raster.shape[1])
    n = len(cells)
    x0, y0 = raster.origin_xy_m
    x = x0 + res * (j + rng.random(n) - 0.5)
    y = y0 + res * (i + rng.random(n) - 0.5)
    median = material_table("pebble_height_m")[material.ravel()[cells]]
    height = np.clip(median * np.exp(sigma_ln * rng.standard_normal(n)), *PEBBLE_HEIGHT_RANGE_M)
    diameter = height * rng.uniform(2.2, 3.5, n)
    elongation = np.sqrt(rng.uniform(1.0, 1.5, n))
    return {"x": x, "y": y, "length_m": diameter * elongation, "width_m": diameter / elongation,
            "height_m": height, "yaw_rad": rng.uniform(-np.pi, np.pi, n)}
