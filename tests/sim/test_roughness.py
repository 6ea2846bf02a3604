"""ISO 8608 synthesis against the standard's PSD and the spectrum's own integral."""

import numpy as np
import pytest

from uavterrain.sim.world.roughness import (
    ISO8608_CLASSES,
    N0_CYCLE_PER_M,
    RoughnessError,
    iso8608_psd,
    synthesize_iso8608,
    transect_psd,
)

RES_M = 0.02
BANDS = [(0.5, 1.0), (1.0, 2.0), (2.0, 5.0)]


def band_ratio(n, psd, gd, lo, hi):
    """Mean of measured / ISO PSD over the bins in [lo, hi] cycle/m."""
    band = (n >= lo) & (n <= hi)
    return float(np.mean(psd[band] / iso8608_psd(n[band], gd)))


def test_class_table_is_geometric_from_a():
    levels = [ISO8608_CLASSES[c] for c in "ABCDEFGH"]
    assert levels[0] == pytest.approx(16e-6)
    assert np.allclose(np.diff(np.log2(levels)), 2.0)


def test_iso_psd_is_inverse_square_with_n0_reference():
    gd = 1024e-6
    assert float(iso8608_psd(np.array(N0_CYCLE_PER_M), gd)) == pytest.approx(gd)
    assert float(iso8608_psd(np.array(1.0), gd)) == pytest.approx(gd / 100)
    ratio = iso8608_psd(np.array(2.0), gd) / iso8608_psd(np.array(4.0), gd)
    assert float(ratio) == pytest.approx(4.0)


def test_transect_psd_of_white_noise_is_flat_two_sigma2_dx():
    # independent of ISO: white noise of variance s^2 sampled every dx has one-sided PSD 2 s^2 dx
    rng = np.random.default_rng(0)
    sigma, dx = 0.01, 0.05
    lines = sigma * rng.standard_normal((400, 2048))
    n, psd = transect_psd(lines, dx, axis=1, nperseg=256)
    inner = (n > n[1]) & (n < n[-2])
    assert np.mean(psd[inner]) == pytest.approx(2 * sigma**2 * dx, rel=0.03)
    assert np.std(psd[inner]) / np.mean(psd[inner]) < 0.1


@pytest.mark.parametrize("iso_class, seed", [("B", 1), ("D", 2), ("F", 3)])
def test_transects_follow_iso_psd_within_25_percent(iso_class, seed):
    gd = ISO8608_CLASSES[iso_class]
    field = synthesize_iso8608((2048, 2048), RES_M, gd, np.random.default_rng(seed))
    for axis in (0, 1):
        # 20 m segments: 0.5 cycle/m is bin 10, far from the window's leakage of lower bins
        n, psd = transect_psd(field, RES_M, axis=axis, nperseg=1024)
        for lo, hi in BANDS:
            ratio = band_ratio(n, psd, gd, lo, hi)
            assert 0.75 <= ratio <= 1.25, (iso_class, axis, lo, hi, ratio)


def test_psd_level_scales_linearly_with_gd():
    rng_a, rng_b = np.random.default_rng(5), np.random.default_rng(5)
    low = synthesize_iso8608((256, 256), RES_M, 64e-6, rng_a)
    high = synthesize_iso8608((256, 256), RES_M, 4096e-6, rng_b)
    assert np.allclose(high, 8.0 * low)


def test_variance_equals_integral_of_two_dimensional_spectrum():
    # var = integral of S2 over the annulus kmin..Nyquist = (pi/2) Gd n0^2 (1/kmin - 1/kN)
    gd, kmin = 1024e-6, 1.0
    field = synthesize_iso8608((1024, 1024), RES_M, gd, np.random.default_rng(11),
                               min_frequency_cycle_per_m=kmin)
    nyquist = 0.5 / RES_M
    expected = 0.5 * np.pi * gd * N0_CYCLE_PER_M**2 * (1.0 / kmin - 1.0 / nyquist)
    assert field.var() == pytest.approx(expected, rel=0.12)


def test_field_is_zero_mean_and_cut_below_min_frequency():
    field = synthesize_iso8608((512, 512), RES_M, 256e-6, np.random.default_rng(4),
                               min_frequency_cycle_per_m=2.0)
    assert abs(field.mean()) < 1e-9 * field.std()
    spectrum = np.abs(np.fft.fft2(field)) ** 2
    k = np.hypot(*np.meshgrid(np.fft.fftfreq(512, RES_M), np.fft.fftfreq(512, RES_M)))
    assert spectrum[k < 1.9].max() < 1e-12 * spectrum[k > 2.1].max()


def test_same_seed_same_field_different_seed_different_field():
    a = synthesize_iso8608((64, 80), RES_M, 256e-6, np.random.default_rng(9))
    b = synthesize_iso8608((64, 80), RES_M, 256e-6, np.random.default_rng(9))
    c = synthesize_iso8608((64, 80), RES_M, 256e-6, np.random.default_rng(10))
    assert a.shape == (64, 80)
    assert np.array_equal(a, b)
    assert not np.allclose(a, c)


@pytest.mark.parametrize("shape, res, gd", [((1, 10), 0.02, 1e-4), ((10,), 0.02, 1e-4),
                                            ((10, 10), 0.0, 1e-4), ((10, 10), 0.02, -1e-4)])
def test_malformed_requests_raise_roughness_error(shape, res, gd):
    with pytest.raises(RoughnessError):
        synthesize_iso8608(shape, res, gd, np.random.default_rng(0))
