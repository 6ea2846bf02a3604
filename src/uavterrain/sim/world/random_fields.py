"""Smooth random fields for world synthesis: filtered noise, region partitions, soft masks.

Large-scale fields are drawn on a coarse grid (a few cells per correlation length), filtered
there and upsampled with bicubic interpolation: a 36 m site at 1.5 cm has 5.8 M cells, and a
2 m-scale field needs none of them to be drawn individually. Every field is float32 ``(H, W)``
over the same raster as :class:`~uavterrain.sim.world.world.World`.
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy import special

from uavterrain.sim.errors import SimError


class FieldError(SimError, ValueError):
    """A random-field request is malformed (shape, scale, fractions)."""


def _blur(field: np.ndarray, sigma_cells: float) -> np.ndarray:
    if sigma_cells <= 0:
        return field
    return cv2.GaussianBlur(field, (0, 0), sigmaX=sigma_cells, sigmaY=sigma_cells,
                            borderType=cv2.BORDER_REFLECT)


def upsample(coarse: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Bicubic resize of a coarse float32 field to ``shape`` (the two span the same extent)."""
    if coarse.shape == tuple(shape):
        return coarse.astype(np.float32, copy=False)
    return cv2.resize(coarse.astype(np.float32, copy=False), (shape[1], shape[0]),
                      interpolation=cv2.INTER_CUBIC)


def coarse_shape(shape: tuple[int, int], resolution_m: float, cell_m: float) -> tuple[int, int]:
    """Cells of a grid with cells of about ``cell_m`` over the extent of ``shape``."""
    return tuple(max(4, int(round(n * resolution_m / cell_m))) for n in shape)


def _coarse_gaussian(shape: tuple[int, int], resolution_m: float, scale_m: float,
                     rng: np.random.Generator) -> np.ndarray:
    if len(shape) != 2 or min(shape) < 1 or not resolution_m > 0 or not scale_m > 0:
        raise FieldError(f"need (H, W), resolution_m > 0, scale_m > 0; got {shape}, "
                         f"{resolution_m}, {scale_m}")
    cell_m = max(resolution_m, scale_m / 6.0)
    small = coarse_shape(shape, resolution_m, cell_m) if cell_m > resolution_m else tuple(shape)
    noise = rng.standard_normal(small, dtype=np.float32)
    field = _blur(noise, 0.5 * scale_m / (shape[1] * resolution_m / small[1]))
    return (field - field.mean()) / max(float(field.std()), 1e-12)


def smooth_noise(shape: tuple[int, int], resolution_m: float, scale_m: float,
                 rng: np.random.Generator) -> np.ndarray:
    """Gaussian random field, zero mean, unit std, correlation length about ``scale_m`` (m).

    White noise filtered by a Gaussian of σ = ``scale_m``/2; blobs are about ``scale_m`` across.

    >>> f = smooth_noise((200, 300), 0.05, 1.0, np.random.default_rng(0))
    >>> f.shape, f.dtype.name, round(float(f.std()), 1)
    ((200, 300), 'float32', 1.0)
    """
    return upsample(_coarse_gaussian(shape, resolution_m, scale_m, rng), shape)


def smooth_uniform(shape: tuple[int, int], resolution_m: float, scale_m: float,
                   rng: np.random.Generator) -> np.ndarray:
    """Smooth field with a uniform marginal on [0, 1] (a :func:`smooth_noise` through its CDF)."""
    coarse = _coarse_gaussian(shape, resolution_m, scale_m, rng)
    # the CDF is applied on the coarse grid: cheaper, and bicubic overshoot is clipped after
    return np.clip(upsample(special.ndtr(coarse).astype(np.float32), shape), 0.0, 1.0)


def correlated_uniforms(shape: tuple[int, int], resolution_m: float, scale_m: float,
                        correlation: float, rng: np.random.Generator,
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Two smooth uniform [0, 1] fields whose Gaussian parents correlate by ``correlation``."""
    if not -1.0 <= correlation <= 1.0:
        raise FieldError(f"correlation must be in [-1, 1], got {correlation}")
    a = _coarse_gaussian(shape, resolution_m, scale_m, rng)
    b = correlation * a + np.sqrt(1.0 - correlation**2) * _coarse_gaussian(shape, resolution_m,
                                                                            scale_m, rng)
    return tuple(np.clip(upsample(special.ndtr(f).astype(np.float32), shape), 0.0, 1.0)
                 for f in (a, b))


def blur_m(field: np.ndarray, sigma_m: float, resolution_m: float) -> np.ndarray:
    """Gaussian low-pass of a float32 ``(H, W)`` field with σ in metres (reflecting edges)."""
    return _blur(np.asarray(field, dtype=np.float32), sigma_m / resolution_m)


def smoothstep(x: np.ndarray) -> np.ndarray:
    """``3x² − 2x³`` on ``clip(x, 0, 1)``: a soft 0→1 ramp."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def quantile_threshold(field: np.ndarray, fraction_above: float,
                       where: np.ndarray | None = None) -> float:
    """Level above which ``fraction_above`` of ``field`` (restricted to ``where``) lies.

    Estimated on every 3rd row and column: the fields are smooth, and this keeps a 5.8 M-cell
    quantile in milliseconds.
    """
    sub = field[::3, ::3]
    if where is not None:
        sub = sub[where[::3, ::3]]
    if sub.size == 0:
        return float("inf")
    return float(np.quantile(sub, 1.0 - float(np.clip(fraction_above, 0.0, 1.0))))


def partition_regions(fields: list[np.ndarray], fractions: list[float]) -> np.ndarray:
    """Split the raster into ``len(fractions)`` regions by thresholding smooth fields.

    Region ``k < K−1`` takes the cells where ``fields[k]`` is highest among those not yet taken,
    so that it covers ``fractions[k]`` of the area; the last region takes the rest (its entry in
    ``fields`` is ignored, ``len(fields) >= K − 1``). Returns ``(H, W)`` uint8 region numbers.

    >>> rng = np.random.default_rng(1)
    >>> f = [smooth_noise((300, 300), 0.05, 2.0, rng) for _ in range(2)]
    >>> r = partition_regions(f, [0.5, 0.3, 0.2])
    >>> [round(float(np.mean(r == k)), 1) for k in range(3)]
    [0.5, 0.3, 0.2]
    """
    fractions = [float(f) for f in fractions]
    if not fractions or min(fractions) < 0 or abs(sum(fractions) - 1.0) > 1e-6:
        raise FieldError(f"region fractions must be >= 0 and sum to 1, got {fractions}")
    if len(fields) < len(fractions) - 1:
        raise FieldError(f"{len(fractions)} regions need {len(fractions) - 1} fields, "
                         f"got {len(fields)}")
    shape = fields[0].shape if fields else None
    if shape is None:
        raise FieldError("partition_regions needs at least one field for its shape")
    labels = np.full(shape, len(fractions) - 1, dtype=np.uint8)
    free = np.ones(shape, dtype=bool)
    left = 1.0
    for k, fraction in enumerate(fractions[:-1]):
        if fraction <= 0:
            continue
        level = quantile_threshold(fields[k], fraction / max(left, 1e-9), where=free)
        take = free & (fields[k] > level)
        labels[take] = k
        free &= ~take
        left -= fraction
    return labels
