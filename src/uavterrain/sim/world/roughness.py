"""ISO 8608 road-roughness fields: synthesis by Fourier filtering and PSD estimation.

ISO 8608 gives the one-sided displacement PSD along a line, ``Gd(n) = Gd(n0)·(n/n0)^-2`` with
``n0 = 0.1`` cycle/m. An isotropic 2-D field whose two-sided spectrum is

    S2(k) = Gd(n0)·n0² / (4·|k|³)          (k in cycle/m)

has exactly that PSD along any straight transect: integrating S2 over the transverse wavenumber
gives ``Gd(n0)·n0² / (2·n²)`` two-sided, i.e. ``Gd(n0)·(n/n0)^-2`` one-sided.
"""

from __future__ import annotations

import numpy as np
from scipy import signal

from uavterrain.sim.errors import SimError

N0_CYCLE_PER_M = 0.1
#: Gd(n0) of the ISO 8608 classes, m^3 (geometric mean of each class's range)
ISO8608_CLASSES: dict[str, float] = {
    "A": 16e-6, "B": 64e-6, "C": 256e-6, "D": 1024e-6,
    "E": 4096e-6, "F": 16384e-6, "G": 65536e-6, "H": 262144e-6,
}


class RoughnessError(SimError, ValueError):
    """A roughness request is malformed (shape, resolution, PSD level)."""


def iso8608_psd(n_cycle_per_m: np.ndarray, gd_n0_m3: float) -> np.ndarray:
    """One-sided displacement PSD ``Gd(n)`` (m^3) of ISO 8608 at spatial frequency ``n``.

    >>> float(iso8608_psd(np.array(0.1), 256e-6))
    0.000256
    """
    return gd_n0_m3 * (np.asarray(n_cycle_per_m, dtype=np.float64) / N0_CYCLE_PER_M) ** -2


def synthesize_iso8608(shape: tuple[int, int], resolution_m: float, gd_n0_m3: float,
                       rng: np.random.Generator, min_frequency_cycle_per_m: float = 0.02,
                       ) -> np.ndarray:
    """Synthesise an isotropic height field (m) with the ISO 8608 PSD ``gd_n0_m3`` along lines.

    White Gaussian noise is filtered in the Fourier domain by ``sqrt(S2(k))/resolution``, which
    makes the field's variance equal ``Σ S2(k)·Δk²`` on the grid. Wavelengths longer than
    ``1 / min_frequency_cycle_per_m`` are cut (the low-frequency topography is modelled apart).

    Parameters
    ----------
    shape : (H, W) cells
    resolution_m : cell size, m
    gd_n0_m3 : Gd(n0) of the class, m^3 (``ISO8608_CLASSES``)
    rng : source of the white noise

    Returns
    -------
    (H, W) float64 heights, m, zero mean.
    """
    if len(shape) != 2 or min(shape) < 2:
        raise RoughnessError(f"shape must be (H, W) with H, W >= 2, got {shape}")
    if not resolution_m > 0 or not gd_n0_m3 >= 0:
        raise RoughnessError(f"need resolution_m > 0 and gd_n0_m3 >= 0, "
                             f"got {resolution_m}, {gd_n0_m3}")
    h, w = shape
    ky = np.fft.fftfreq(h, d=resolution_m)
    kx = np.fft.rfftfreq(w, d=resolution_m)
    k = np.hypot(ky[:, None], kx[None, :])
    amplitude = np.zeros_like(k)
    keep = k >= min_frequency_cycle_per_m
    amplitude[keep] = np.sqrt(gd_n0_m3 * N0_CYCLE_PER_M**2 / (4.0 * k[keep] ** 3)) / resolution_m
    noise = rng.standard_normal(shape)
    return np.fft.irfft2(np.fft.rfft2(noise) * amplitude, s=shape)


def transect_psd(field_m: np.ndarray, resolution_m: float, axis: int = 1,
                 nperseg: int = 256) -> tuple[np.ndarray, np.ndarray]:
    """Mean one-sided Welch PSD of the straight transects of ``field_m`` along ``axis``.

    Returns ``(n, Gd)``: spatial frequency (cycle/m) and PSD (m^3), for comparing against
    :func:`iso8608_psd`.
    """
    lines = np.moveaxis(np.asarray(field_m, dtype=np.float64), axis, -1)
    n, pxx = signal.welch(lines, fs=1.0 / resolution_m, nperseg=min(nperseg, lines.shape[-1]),
                          detrend="linear", axis=-1)
    return n, pxx.reshape(-1, len(n)).mean(axis=0)
