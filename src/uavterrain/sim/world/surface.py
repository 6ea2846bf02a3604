"""Per-cell surface layers from the material map: roughness, rolling resistance, colour.

Three independent random fields keep what is seen apart from what is hidden:
- ``variant`` (visible): blends each material's two colours and places Crr inside its range;
- ``moisture``/compaction (hidden): multiplies Crr by 0.7–1.3 and sets ``damping_scale``;
  it never enters the albedo (docs/simulator.md: wet and dry soil can look alike);
- texture noise (visible): luminance at three scales and flecks; carries no physics.
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy import special

from uavterrain.sim.world.materials import lookup, material_table
from uavterrain.sim.world.objects import Raster
from uavterrain.sim.world.random_fields import blur_m, correlated_uniforms, smooth_noise
from uavterrain.sim.world.roughness import synthesize_iso8608

#: hidden moisture/compaction: Crr and tyre damping vary by this fraction about the nominal
HIDDEN_SPAN = 0.30
#: correlation of the hidden Crr factor with the hidden damping factor (wet soil: both rise)
HIDDEN_CORRELATION = 0.8
#: ISO 8608 fields keep wavelengths below 20 m; longer ones belong to the topography
ROUGHNESS_MIN_FREQUENCY = 0.05


def roughness_layer(shape: tuple[int, int], resolution_m: float, gd_n0_m3: np.ndarray,
                    compliant: np.ndarray, lowpass_m: float, rng: np.random.Generator,
                    ) -> np.ndarray:
    """(H, W) float32 ISO 8608 roughness (m) whose class varies per cell.

    ``gd_n0_m3`` is the per-cell Gd(n0) (m³); where ``compliant`` (moss, litter) the field is
    low-passed so that, along any transect, the PSD is halved at n = 1/``lowpass_m`` and falls
    steeply above. One unit field
    is scaled by √Gd; the scale map is blurred over 5 cm so class borders leave no steps.
    """
    unit = synthesize_iso8608(shape, resolution_m, 1.0, rng,
                              min_frequency_cycle_per_m=ROUGHNESS_MIN_FREQUENCY).astype(np.float32)
    amplitude = np.sqrt(np.asarray(gd_n0_m3, dtype=np.float32))
    if not compliant.any() or lowpass_m <= 0:
        return blur_m(amplitude, 0.05, resolution_m) * unit
    # a 2-D Gaussian of sigma s also filters the transverse wavenumbers a transect integrates
    # over: along a line it halves the ISO power at n = 1/lowpass when s = 0.0998 x lowpass
    # (a 1-D filter would need 0.1325 x); the robot feels the field along lines
    soft = blur_m(unit, 0.0998 * lowpass_m, resolution_m)
    amp_soft = blur_m(np.where(compliant, amplitude, 0.0).astype(np.float32), 0.05, resolution_m)
    amp_hard = blur_m(np.where(compliant, 0.0, amplitude).astype(np.float32), 0.05, resolution_m)
    return amp_hard * unit + amp_soft * soft


def hidden_factors(shape: tuple[int, int], resolution_m: float, rng: np.random.Generator,
                   scale_m: float = 2.5) -> tuple[np.ndarray, np.ndarray]:
    """Hidden ``(crr_factor, damping_scale)``: (H, W) float32 in [0.7, 1.3], ~``scale_m`` blobs."""
    wet, damp = correlated_uniforms(shape, resolution_m, scale_m, HIDDEN_CORRELATION, rng)
    return 1.0 + HIDDEN_SPAN * (2.0 * wet - 1.0), 1.0 + HIDDEN_SPAN * (2.0 * damp - 1.0)


def crr_layer(material: np.ndarray, variant: np.ndarray, hidden: np.ndarray) -> np.ndarray:
    """(H, W) float32 Crr: the material's range placed by ``variant`` (0..1), times ``hidden``."""
    lo = lookup(material_table("crr_low"), material)
    span = lookup(material_table("crr_high") - material_table("crr_low"), material)
    return ((lo + span * variant) * hidden).astype(np.float32)


def paint_ground(material: np.ndarray, variant: np.ndarray, resolution_m: float,
                 rng: np.random.Generator) -> np.ndarray:
    """(H, W, 3) float32 linear-RGB ground albedo: colour, texture and flecks, no shading."""
    shape = material.shape
    def contrast(name: str) -> np.ndarray:
        return lookup(material_table(name), material)

    luminance = contrast("coarse") * smooth_noise(shape, resolution_m, 2.0, rng)
    luminance += contrast("mid") * smooth_noise(shape, resolution_m, 0.2, rng)
    luminance += contrast("grain") * rng.standard_normal(shape, dtype=np.float32)
    luminance += 1.0
    # flecks (pebbles, leaves) cover each material's fleck fraction of its area
    level = special.ndtri(1.0 - np.clip(material_table("fleck_fraction"), 1e-6, 1 - 1e-6))
    fleck = smooth_noise(shape, resolution_m, 0.04, rng) > lookup(level, material)
    # flecked cells index a second copy of the table whose colour is the fleck's, with no variant
    n = len(material_table("crr_low"))
    index = (material + np.uint8(n) * fleck).astype(np.uint8)
    base = np.concatenate([material_table("albedo_rgb"), material_table("fleck_rgb")])
    step = np.concatenate([material_table("variant_rgb") - material_table("albedo_rgb"),
                           np.zeros((n, 3), np.float32)])
    channels = []
    for c in range(3):
        colour = lookup(step[:, c], index)
        colour *= variant
        colour += lookup(base[:, c], index)
        colour *= luminance
        channels.append(np.clip(colour, 0.0, 1.0, out=colour))
    return cv2.merge(channels)


def topography_m(raster: Raster, rng: np.random.Generator,
                 grade_range: tuple[float, float] = (0.01, 0.04), undulation_slope: float = 0.015,
                 scale_m: float = 10.0) -> np.ndarray:
    """(H, W) float32 low-frequency ground height (m): a tilted plane plus gentle undulation.

    The plane's grade is uniform in ``grade_range`` (rise over run) in a random direction; the
    undulation (blobs ~``scale_m`` across) has an RMS slope of ``undulation_slope``.
    """
    grade = rng.uniform(*grade_range)
    azimuth = rng.uniform(-np.pi, np.pi)
    xs, ys = raster.axes()
    bumps = smooth_noise(raster.shape, raster.resolution_m, scale_m, rng)
    gy, gx = np.gradient(bumps[::8, ::8], 8 * raster.resolution_m)
    rms_slope = float(np.sqrt(np.mean(gx**2 + gy**2)))
    plane = grade * (np.float32(np.cos(azimuth)) * xs + np.float32(np.sin(azimuth)) * ys)
    return (plane + (undulation_slope / max(rms_slope, 1e-9)) * bumps).astype(np.float32)
