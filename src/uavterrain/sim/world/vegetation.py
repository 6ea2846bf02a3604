"""Vegetation canopy fields: height, leaf-area density and leaf colour per cell.

The renderer turns ``leaf_area_density`` into seeded leaf voxels; here we only set the fields.
LAI = LAD × height. Clumping comes from a lognormal LAD factor at 0.1–0.3 m scale (tufts and
gaps between them): for a lognormal factor of log-std σ the nadir clumping index
Ω = −ln E[exp(−G·LAI)] / (G·E[LAI]) falls from 1 as σ grows; σ = 0.55 gives Ω ≈ 0.87, 0.80 and
0.75 at LAI 2, 3.5 and 5 (G = 0.5), inside the 0.7–0.9 that docs/simulator.md asks for.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from uavterrain.sim.world.random_fields import FieldError, smooth_noise, smooth_uniform, smoothstep

#: mean leaf projection G of a spherical leaf-angle distribution
G_SPHERICAL = 0.5


@dataclass(frozen=True)
class CanopyKind:
    """One kind of vegetation; heights in m, LAI in m²/m², colours linear RGB."""

    name: str
    height_range_m: tuple[float, float]
    lai_range: tuple[float, float]
    clump_sigma: float        # log-std of the LAD clumping factor
    clump_scale_m: float      # size of the clumps
    patch_scale_m: float      # scale over which height and LAI drift across their range
    edge_m: float             # the canopy ramps up over this distance inside its region
    rgb_a: tuple[float, float, float]
    rgb_b: tuple[float, float, float]


# the stand LAI drifts over 2.2-4.8 so that, with the clumps, 1 m boxes stay within
# docs/simulator.md's 2-5
TALL_GRASS = CanopyKind("tall_grass", (0.5, 1.5), (2.2, 4.8), 0.55, 0.2, 3.0, 0.4,
                        (0.05, 0.11, 0.03), (0.11, 0.13, 0.045))
SHRUB = CanopyKind("shrub", (0.3, 1.0), (2.0, 4.0), 0.6, 0.3, 1.2, 0.6,
                   (0.035, 0.075, 0.025), (0.055, 0.09, 0.035))
LAWN = CanopyKind("lawn", (0.05, 0.15), (1.5, 3.0), 0.4, 0.1, 4.0, 0.2,
                  (0.06, 0.12, 0.035), (0.085, 0.14, 0.05))
MEADOW = CanopyKind("meadow", (0.4, 0.9), (2.0, 4.0), 0.55, 0.2, 3.0, 0.5,
                    (0.07, 0.12, 0.04), (0.13, 0.14, 0.05))


def grow_canopy(shape: tuple[int, int], resolution_m: float,
                regions: list[tuple[CanopyKind, np.ndarray]], rng: np.random.Generator,
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Canopy fields over ``(H, W)`` cells for disjoint boolean region masks of each kind.

    Returns ``(canopy_height_m (H, W), leaf_area_density (H, W) m²/m³, canopy_albedo (H, W, 3))``,
    float32; height and LAD are 0 outside every region. Inside a region, height and LAI drift
    smoothly across the kind's ranges and taper to 0 over ``edge_m`` at its border.
    """
    if len(shape) != 2:
        raise FieldError(f"canopy shape must be (H, W), got {shape}")
    height = np.zeros(shape, np.float32)
    lai = np.zeros(shape, np.float32)
    shade = smooth_uniform(shape, resolution_m, 1.5, rng)
    albedo = np.empty(shape + (3,), np.float32)
    albedo[:] = np.asarray(TALL_GRASS.rgb_a, np.float32)
    leaf_grain = 1.0 + 0.12 * smooth_noise(shape, resolution_m, 0.05, rng)
    for kind, mask in regions:
        if not mask.any():
            continue
        # distance to the region's border gives the soft edge (grass thins out at its margin)
        inside_m = cv2.distanceTransform(mask.astype(np.uint8), cv2.DIST_L2, 3) * resolution_m
        ramp = smoothstep(inside_m / kind.edge_m)
        h0, h1 = kind.height_range_m
        l0, l1 = kind.lai_range
        tufts = 1.0 + 0.15 * smooth_noise(shape, resolution_m, kind.clump_scale_m, rng)
        h = np.clip((h0 + (h1 - h0) * smooth_uniform(shape, resolution_m, kind.patch_scale_m, rng))
                    * tufts, h0, h1)
        z = smooth_noise(shape, resolution_m, kind.clump_scale_m, rng)
        clump = np.exp(kind.clump_sigma * z - 0.5 * kind.clump_sigma**2)
        leaf_area = (l0 + (l1 - l0) * smooth_uniform(shape, resolution_m, kind.patch_scale_m, rng))
        height[mask] = (h * np.sqrt(ramp))[mask]
        lai[mask] = (leaf_area * clump * ramp)[mask]
        a, b = np.asarray(kind.rgb_a, np.float32), np.asarray(kind.rgb_b, np.float32)
        albedo[mask] = (a + (b - a) * shade[mask][:, None]) * leaf_grain[mask][:, None]
    lad = np.where(height > 0.01, lai / np.maximum(height, 0.01), 0.0).astype(np.float32)
    height = np.where(lad > 0, height, 0.0).astype(np.float32)
    return height, lad, np.clip(albedo, 0.0, 1.0)


def clumping_index(lai: np.ndarray, g: float = G_SPHERICAL) -> float:
    """Nadir clumping index Ω of LAI samples: the Ω with exp(−G·Ω·mean LAI) = mean gap fraction.

    >>> round(clumping_index(np.full(100, 3.0)), 6)
    1.0
    >>> clumping_index(np.array([0.0, 6.0])) < 0.5
    True
    """
    lai = np.asarray(lai, dtype=np.float64)
    mean = float(lai.mean()) if lai.size else 0.0
    if mean <= 0:
        return float("nan")
    return float(-np.log(np.mean(np.exp(-g * lai))) / (g * mean))


def block_clumping_index(lai: np.ndarray, mask: np.ndarray, block_cells: int,
                         g: float = G_SPHERICAL) -> float:
    """Median Ω over square blocks of ``block_cells`` lying wholly inside ``mask``.

    Ω over a whole site also counts patch-to-patch changes of LAI; per block (~1 m, the scale of
    a camera patch) it measures the clumping within the canopy that Beer–Lambert's Ω stands for.
    """
    h, w = (np.asarray(lai.shape) // block_cells) * block_cells
    if h == 0 or w == 0:
        return float("nan")
    shape = (h // block_cells, block_cells, w // block_cells, block_cells)
    blocks = np.asarray(lai[:h, :w], np.float64).reshape(shape)
    full = np.asarray(mask[:h, :w]).reshape(shape).all(axis=(1, 3))
    mean = blocks.mean(axis=(1, 3))
    gap = np.exp(-g * blocks).mean(axis=(1, 3))
    keep = full & (mean > 0)
    if not keep.any():
        return float("nan")
    return float(np.median(-np.log(gap[keep]) / (g * mean[keep])))
