"""How much of the ground's rendered contrast is relief? (sim side, measured on the full world)

A camera sees relief only through shading: the radiance of a ground cell is its albedo times the
irradiance its surface normal receives (:func:`~uavterrain.sim.render.renderer.ground_irradiance`).
In log units the two add, ``log L = log albedo + log E``, so their contrasts compare directly. Over
the band of wavelengths a wheel feels and a patch resolves (default 0.1–1 m: above two cells of
the stored truth raster, below a wheelbase), the standard deviation of each term per material is
what decides whether the relief that drives M_z reaches the pixels, or is buried under texture
painted at the same scales. ``shading_share`` is the shading's part of the summed variance: 1
would be a uniformly coloured ground, 0 a flat one.

Measured at simulation time, on the full-resolution world the cameras were rendered from (the
truth keeps a decimated copy, whose aliased per-cell grain would overstate the texture), and
stored in the session's sim truth for ``sim_check`` to report.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy import ndimage

from uavterrain.sim.errors import SimError
from uavterrain.sim.render.renderer import Lighting, ground_irradiance
from uavterrain.sim.world.materials import MATERIALS
from uavterrain.sim.world.world import World

__all__ = ["RELIEF_BAND_M", "AppearanceError", "appearance_contrast", "band_log_std"]

#: wavelengths (m) of the relief that matters: a wheel's bumps, within one 1.5 m patch
RELIEF_BAND_M = (0.1, 1.0)
#: a material must cover this share of the open ground to get a row
MIN_AREA_SHARE = 0.02


class AppearanceError(SimError, ValueError):
    """A band or layer the contrast measurement cannot use."""


def band_log_std(values: np.ndarray, resolution_m: float, band_m: tuple[float, float],
                 mask: np.ndarray | None = None) -> float:
    """Standard deviation of ``log(values)`` band-passed to wavelengths ``band_m`` (m).

    ``values``: (H, W) positive; the band pass is the difference of two Gaussian low passes
    with σ = wavelength / 4 (cells: ``/ resolution_m``), over the ``mask`` cells (all if None).

    >>> x = np.arange(2000) * 0.01
    >>> wave = np.exp(0.1 * np.sin(2 * np.pi * x / 0.4))[None].repeat(8, 0)

    A 0.4 m wave passes with the short cut-off's Gaussian gain exp(-(kσ)²/2) = 0.981 (k = 2π/0.4,
    σ = 0.0125 m); below a 1 m cut-off only the raster's two ends keep a trace of it:

    >>> round(float(band_log_std(wave, 0.01, (0.05, 4.0)) / (0.1 / np.sqrt(2))), 2)
    0.98
    >>> round(float(band_log_std(wave, 0.01, (1.0, 4.0)) / (0.1 / np.sqrt(2))), 2)
    0.03
    """
    band = _band_log(values, resolution_m, band_m)
    chosen = band if mask is None else band[mask]
    return float(chosen.std()) if chosen.size else float("nan")


def _band_log(values: np.ndarray, resolution_m: float, band_m: tuple[float, float]) -> np.ndarray:
    short, long = band_m
    if not 0 < short < long:
        raise AppearanceError(f"band must be 0 < short < long metres, got {band_m}")
    log = np.log(np.maximum(np.asarray(values, dtype=np.float32), 1e-9))
    sigma = (short / 4 / resolution_m, long / 4 / resolution_m)
    return (ndimage.gaussian_filter(log, sigma[0], mode="reflect")
            - ndimage.gaussian_filter(log, sigma[1], mode="reflect"))


def appearance_contrast(world: World, lighting: Lighting | None = None,
                        band_m: tuple[float, float] = RELIEF_BAND_M,
                        irradiance: np.ndarray | None = None) -> list[dict[str, Any]]:
    """Rows ``material, area_share, shading_std, albedo_std, shading_share`` of the open ground.

    Open ground: no canopy over the cell (under leaves the camera mostly sees leaves), and half
    a long wavelength away from another material (a border is a colour step). Standard
    deviations are of natural logs (≈ relative contrast), band-passed with :func:`band_log_std`
    over the whole raster, then taken over the material's cells. ``lighting``: the renderer's
    default daylight when None. ``irradiance``: the (H, W) :func:`ground_irradiance` of
    ``world`` under ``lighting`` when already computed (a prepared world keeps it).
    """
    lighting = Lighting() if lighting is None else lighting
    open_ground = np.asarray(world.canopy_height_m) <= 0
    if not open_ground.any():
        return []
    res = float(world.resolution_m)
    if band_m[0] < 2 * res:
        raise AppearanceError(f"{world.site}: band {band_m} m starts below two raster cells "
                              f"({res} m)")
    if irradiance is None:
        irradiance = ground_irradiance(world, lighting)
    elif np.shape(irradiance) != world.shape:
        raise AppearanceError(f"{world.site}: irradiance of shape {np.shape(irradiance)} for a "
                              f"world of shape {world.shape}")
    shading = _band_log(irradiance, res, band_m)
    albedo = _band_log(np.asarray(world.albedo, dtype=np.float32).mean(axis=-1), res, band_m)
    rows = []
    material = np.asarray(world.material)
    # a material border is a step in albedo, not texture: keep cells a long wavelength from one
    reach = 2 * int(np.ceil(band_m[1] / 2 / res)) + 1
    inside = (ndimage.maximum_filter(material, size=reach)
              == ndimage.minimum_filter(material, size=reach))
    for m in MATERIALS:
        cells = open_ground & inside & (material == m.index)
        share = float((open_ground & (material == m.index)).sum() / open_ground.sum())
        if share < MIN_AREA_SHARE or not cells.any():
            continue
        s, a = float(shading[cells].std()), float(albedo[cells].std())
        total = s * s + a * a
        rows.append({"material": m.name, "area_share": round(share, 4),
                     "shading_std": round(s, 4), "albedo_std": round(a, 4),
                     "shading_share": round(s * s / total, 4) if total > 0 else float("nan")})
    return rows
