"""The Gaussian kernels, the patch blur and the aerial blur σ of the distance ablation."""

from __future__ import annotations

import numpy as np
import pytest

from uavterrain.ablation import (
    KernelError,
    aerial_blur_sigma_px,
    blur_patches,
    gaussian_kernel_1d,
)
from uavterrain.core.footprint import pinhole_ground_footprint_m

# the simulated ZED X left (docs/simulator.md, sim/render/camera.py) at the default sim.scale 4,
# 0.80 m above the ground, and the default 1.5 m patches of 256 / 4 px
SCALE = 4
F_PX = 741.6 / SCALE
H_M = 0.80
PATCH_M, PATCH_PX = 1.5, 256 // SCALE


@pytest.mark.parametrize("sigma", [2.0, 5.0])
def test_kernel_is_normalised_with_variance_sigma_squared(sigma: float) -> None:
    k = gaussian_kernel_1d(sigma)
    x = np.arange(len(k)) - len(k) // 2
    assert len(k) % 2 == 1 and np.allclose(k, k[::-1])
    assert k.sum() == pytest.approx(1.0, abs=1e-12)
    assert (k * x).sum() == pytest.approx(0.0, abs=1e-12)
    assert (k * x ** 2).sum() == pytest.approx(sigma ** 2, rel=0.01)


def test_zero_sigma_kernel_is_the_identity() -> None:
    assert gaussian_kernel_1d(0.0).tolist() == [1.0]


def test_flat_patches_stay_flat() -> None:
    flat = np.full((3, 64, 64, 3), 173, np.uint8)
    assert np.array_equal(blur_patches(flat, 29.0, 2.0), flat)     # bit-identical
    flat_f = np.full((2, 16, 16, 3), 0.25, np.float32)
    out = blur_patches(flat_f, 4.0, 4.0)
    assert out.dtype == np.float32 and np.allclose(out, 0.25, atol=1e-6)


@pytest.mark.parametrize(("sv", "sh"), [(3.0, 0.0), (0.0, 5.0), (29.0, 2.0)])
def test_mean_intensity_is_conserved(sv: float, sh: float) -> None:
    rng = np.random.default_rng(0)
    patches = rng.integers(0, 256, (4, 64, 64, 3), dtype=np.uint8)
    out = blur_patches(patches, sv, sh)
    assert out.dtype == np.uint8 and out.shape == patches.shape
    mean_in = patches.astype(np.float64).mean(axis=(1, 2))
    assert np.abs(out.astype(np.float64).mean(axis=(1, 2)) - mean_in).max() < 0.5
    assert out.std() < patches.std()


def _edge_width_px(profile: np.ndarray) -> float:
    """The 16-84 % rise distance of a monotone step profile (linear interpolation)."""
    lo, hi = profile.min(), profile.max()
    p = (profile - lo) / (hi - lo)
    x = np.arange(len(p), dtype=np.float64)
    return float(np.interp(0.84, p, x) - np.interp(0.16, p, x))


def _step(axis: int, size: int = 64) -> np.ndarray:
    """(1, size, size, 3) uint8: 0 then 200 along ``axis`` (1: rows, a horizontal edge)."""
    ramp = (np.arange(size) >= size // 2) * 200
    shape = [1, 1, 1, 1]
    shape[axis] = size
    return np.broadcast_to(ramp.reshape(shape), (1, size, size, 3)).astype(np.uint8)


@pytest.mark.parametrize("sigma", [2.0, 3.0, 5.0])
def test_vertical_sigma_blurs_horizontal_edges_only(sigma: float) -> None:
    horizontal_edge, vertical_edge = _step(axis=1), _step(axis=2)
    blurred = blur_patches(horizontal_edge, sigma, 0.0)
    assert _edge_width_px(blurred[0, :, 10, 0].astype(float)) == pytest.approx(2 * sigma,
                                                                              rel=0.05)
    assert np.array_equal(blur_patches(vertical_edge, sigma, 0.0), vertical_edge)
    # and the other way round
    blurred_h = blur_patches(vertical_edge, 0.0, sigma)
    assert _edge_width_px(blurred_h[0, 10, :, 1].astype(float)) == pytest.approx(2 * sigma,
                                                                                rel=0.05)
    assert np.array_equal(blur_patches(horizontal_edge, 0.0, sigma), horizontal_edge)


def test_aerial_sigma_is_zero_at_1_m_and_grows_with_distance() -> None:
    d = np.arange(1.0, 10.5, 0.5)
    sv, sh = aerial_blur_sigma_px(d, PATCH_M, PATCH_PX, H_M, F_PX)
    assert aerial_blur_sigma_px(1.0, PATCH_M, PATCH_PX, H_M, F_PX) == (0.0, 0.0)
    assert np.all(np.diff(sv) >= 0) and np.all(np.diff(sh) >= 0)
    assert np.all(np.diff(sv[sv > 0]) > 0) and sv[-1] > 20
    assert 0 < sh[-1] < sv[-1] / 10      # lateral footprint ∝ range, along ∝ range² / h
    assert np.all(sh <= sv)


def test_aerial_sigma_follows_the_paper_sigma_equals_footprint() -> None:
    pixel_m = PATCH_M / PATCH_PX
    footprint_px = pinhole_ground_footprint_m(10.0, H_M, F_PX) / pixel_m
    sv, _ = aerial_blur_sigma_px(10.0, PATCH_M, PATCH_PX, H_M, F_PX)
    assert sv == pytest.approx(np.sqrt(footprint_px ** 2 - 1.0), rel=1e-12)   # not F / √12


def test_aerial_sigma_is_the_same_at_every_scale() -> None:
    """docs/simulator.md "Scale", to first order in the pixel's angle: 0.1 % at s = 4, but 1.8 %
    at 10 m for s = 16, where a pixel (22 mrad) is no longer small against θ (80 mrad)."""
    d = np.array([2.0, 5.0, 10.0])
    full = aerial_blur_sigma_px(d, PATCH_M, 256, H_M, 741.6)
    for scale, rtol in ((4, 2e-3), (16, 0.025)):
        scaled = aerial_blur_sigma_px(d, PATCH_M, 256 // scale, H_M, 741.6 / scale)
        assert np.allclose(scaled, full, rtol=rtol)


def test_a_coarse_aerial_gsd_is_taken_off_in_quadrature() -> None:
    drone_gsd = 3.66e-3 * SCALE            # finer than the patch pixel: no change
    assert aerial_blur_sigma_px(8.0, PATCH_M, PATCH_PX, H_M, F_PX, aerial_gsd_m=drone_gsd) == (
        aerial_blur_sigma_px(8.0, PATCH_M, PATCH_PX, H_M, F_PX))
    pixel_m = PATCH_M / PATCH_PX
    base, _ = aerial_blur_sigma_px(8.0, PATCH_M, PATCH_PX, H_M, F_PX)
    coarse, _ = aerial_blur_sigma_px(8.0, PATCH_M, PATCH_PX, H_M, F_PX, aerial_gsd_m=3 * pixel_m)
    assert coarse == pytest.approx(np.sqrt(base ** 2 + 1.0 - 9.0))


@pytest.mark.parametrize("call", [
    lambda: gaussian_kernel_1d(-1.0),
    lambda: gaussian_kernel_1d(np.nan),
    lambda: gaussian_kernel_1d(1.0, truncate=0.0),
    lambda: blur_patches(np.zeros((8, 8, 3), np.uint8), 1.0, 1.0),
    lambda: blur_patches(np.zeros((1, 8, 8, 3), np.int32), 1.0, 1.0),
    lambda: blur_patches(np.zeros((1, 8, 8, 3), np.uint8), -1.0, 1.0),
    lambda: aerial_blur_sigma_px(5.0, 0.0, PATCH_PX, H_M, F_PX),
    lambda: aerial_blur_sigma_px(5.0, PATCH_M, 0, H_M, F_PX),
    lambda: aerial_blur_sigma_px(5.0, PATCH_M, PATCH_PX, H_M, F_PX, aerial_gsd_m=-1.0),
])
def test_bad_input_raises(call) -> None:
    with pytest.raises(KernelError):
        call()
