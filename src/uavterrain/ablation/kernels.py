"""Gaussian kernels and the blur that makes an aerial patch look as far away as the ground
camera's (paper Sec. IV-B, Fig. 4).

Patches are ``(N, H, W, C)`` with the travel direction up: image rows (y, "vertical") run along
the direction of travel, the radial direction of the ground camera; columns (x, "horizontal")
run across it.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import convolve1d

from uavterrain.ablation.errors import AblationError
from uavterrain.core.footprint import pinhole_ground_footprint_m, pinhole_lateral_footprint_m


class KernelError(AblationError):
    """A blur input is out of range: a negative or non-finite σ, a bad truncation, patches of
    the wrong shape or dtype, or a non-positive patch size."""


def _sigma(value: float, name: str) -> float:
    value = float(value)
    if not (np.isfinite(value) and value >= 0):
        raise KernelError(f"{name} must be finite and >= 0, got {value}")
    return value


def gaussian_kernel_1d(sigma_px: float, truncate: float = 4.0) -> np.ndarray:
    """(2r + 1,) normalised sampled Gaussian of standard deviation ``sigma_px`` (px), cut at
    radius ``r = int(truncate·σ + 0.5)`` (SciPy's rule); ``σ = 0`` gives ``[1.0]``.

    >>> gaussian_kernel_1d(0.0).tolist()
    [1.0]
    >>> k = gaussian_kernel_1d(1.0); len(k), round(float(k.sum()), 12)
    (9, 1.0)
    """
    sigma = _sigma(sigma_px, "sigma_px")
    truncate = float(truncate)
    if not (np.isfinite(truncate) and truncate > 0):
        raise KernelError(f"truncate must be finite and > 0, got {truncate}")
    radius = int(truncate * sigma + 0.5)
    if radius == 0:
        return np.ones(1)
    x = np.arange(-radius, radius + 1, dtype=np.float64)
    kernel = np.exp(-0.5 * (x / sigma) ** 2)
    return kernel / kernel.sum()


def blur_patches(patches: np.ndarray, sigma_vertical_px: float,
                 sigma_horizontal_px: float) -> np.ndarray:
    """Separable Gaussian blur of ``(N, H, W, C)`` patches, the same shape and dtype back.

    ``sigma_vertical_px`` blurs along the rows' axis (image y, the travel direction),
    ``sigma_horizontal_px`` along the columns' (image x); a σ of 0 leaves that direction
    untouched. Borders are reflected (``d c b a | a b c d``, OpenCV's ``BORDER_REFLECT``), which
    conserves each patch's mean. ``uint8`` input is filtered in float64, then rounded and
    clipped to 0..255; floating input keeps its dtype.

    >>> flat = np.full((1, 8, 8, 3), 117, np.uint8)
    >>> bool(np.array_equal(blur_patches(flat, 3.0, 1.0), flat))
    True
    """
    x = np.asarray(patches)
    if x.ndim != 4:
        raise KernelError(f"patches must be (N, H, W, C), got shape {x.shape}")
    if not (x.dtype == np.uint8 or np.issubdtype(x.dtype, np.floating)):
        raise KernelError(f"patches must be uint8 or floating, got {x.dtype}")
    sv, sh = _sigma(sigma_vertical_px, "sigma_vertical_px"), _sigma(sigma_horizontal_px,
                                                                     "sigma_horizontal_px")
    out = x.astype(np.float64)
    for axis, sigma in ((1, sv), (2, sh)):
        if sigma > 0:
            out = convolve1d(out, gaussian_kernel_1d(sigma), axis=axis, mode="reflect")
    if x.dtype == np.uint8:
        return np.clip(np.rint(out), 0, 255).astype(np.uint8)
    return out.astype(x.dtype)


def aerial_blur_sigma_px(distance_m: float | np.ndarray, patch_size_m: float,
                         patch_size_px: int, height_m: float, focal_px: float,
                         aerial_gsd_m: float = 0.0, pitch_rad: float | None = None,
                         ) -> tuple[float | np.ndarray, float | np.ndarray]:
    """(vertical, horizontal) σ in aerial patch pixels that blur an aerial patch as much as the
    ground camera blurs ground ``distance_m`` (m, scalar or array) away.

    ``patch_size_m`` / ``patch_size_px``: the patch's side (m) and its pixels; ``height_m``,
    ``focal_px`` and ``pitch_rad``: the ground camera, as in
    :func:`uavterrain.core.footprint.pinhole_ground_footprint_m` (default: optical axis on the
    point); ``aerial_gsd_m``: the drone's ground sampling distance (m/px).

    Following the paper ("the vertical σ equals the pixel footprint"), a footprint F (in patch
    pixels) is used as the Gaussian σ itself, not the σ = F / √12 of a box of width F (that
    would blur about 3.5 times less). The aerial patch already carries its own footprint,
    ``max(aerial GSD, patch pixel)`` (at least one patch pixel), which is taken off in
    quadrature: ``σ = sqrt(max(F² - F_own², 0))``. So σ is 0 wherever the ground camera
    resolves the ground at least as finely as the patch does.

    The vertical σ comes from the along-ground footprint ``≈ (d² + h²) / (f·h)``, the horizontal
    from the lateral one ``≈ sqrt(d² + h²) / f``: a ground camera looks at the ground at a
    grazing angle, so its footprint is stretched along the ray by ``1 / sin θ = range / h``
    while across it grows only with range. Hence σ_h is far smaller than σ_v (over 10 times at
    10 m for a camera 0.8 m up). σ in patch pixels is about unchanged when the focal length
    and the patch pixels are both divided by the same ``sim.scale`` (0.1 % at s = 4, 1.8 % at
    10 m for s = 16, where one pixel's angle is no longer small against the ray's).

    >>> sv, sh = aerial_blur_sigma_px(10.0, 1.5, 64, 0.80, 741.6 / 4)
    >>> round(sv, 1), round(sh, 2)
    (29.0, 2.08)
    >>> aerial_blur_sigma_px(1.0, 1.5, 64, 0.80, 741.6 / 4)
    (0.0, 0.0)
    """
    size_m = float(patch_size_m)
    if not (np.isfinite(size_m) and size_m > 0):
        raise KernelError(f"patch_size_m must be finite and > 0, got {patch_size_m}")
    if isinstance(patch_size_px, bool) or int(patch_size_px) != patch_size_px \
            or patch_size_px < 1:
        raise KernelError(f"patch_size_px must be a positive integer, got {patch_size_px}")
    pixel_m = size_m / int(patch_size_px)
    own_px = max(_sigma(aerial_gsd_m, "aerial_gsd_m"), pixel_m) / pixel_m
    along = np.asarray(pinhole_ground_footprint_m(distance_m, height_m, focal_px, pitch_rad))
    across = np.asarray(pinhole_lateral_footprint_m(distance_m, height_m, focal_px, pitch_rad))
    sigmas = [np.sqrt(np.clip((f / pixel_m) ** 2 - own_px ** 2, 0.0, None))
              for f in (along, across)]
    if np.ndim(distance_m) == 0:
        return float(sigmas[0]), float(sigmas[1])
    return sigmas[0], sigmas[1]
