"""Patchy ruggedness: one slow random field per site that says where the ground is rough.

Real ground is rough in patches: an outcrop, an eroded stretch, a root zone or a rutted bend is
metres wide, and what jolts a wheel there is mostly something one can see. A homogeneous Poisson
process with one rate per site makes the opposite world, where a label means "did a wheel happen
to hit something in these 2.44 m", and two passes over the same spot disagree.

The field ``w`` multiplies, per cell, the ISO 8608 power Gd(n0) and the densities of rocks, roots,
holes and hidden stones, and the depth of ruts. It enters nothing else: not the materials, not
the vegetation, not any albedo or colour (docs/simulator.md "What the cameras can see"), so the
cameras see it only through the objects and relief it places.

``w = exp(σ·g) / mean(exp(σ·g))`` with ``g`` a unit Gaussian field of white noise filtered by a
Gaussian of standard deviation ``scale_m / 2``: its power spectrum is Gaussian,
``S(k) ∝ exp(−k² scale_m² / 4)`` (k in rad/m), so blobs are about ``scale_m`` across and the
correlation of ``g`` at a lag r is ``exp(−r² / scale_m²)``. ``scale_m`` = 8 m puts a blob well
above a patch (1.5 m) and a label window (2.44 m) and below a site (44 m), so several blobs lie
in every site and a straight run crosses one in a few metres; ``g`` keeps a correlation of 0.87 at
3 m. The lognormal keeps ``w`` positive with mean 1, so a site's mean densities and ISO level
stay those of its recipe; σ = 1.4 gives a 10–90 % range of exp(∓1.28σ − σ²/2) = 0.06–2.2.

Measured on the three seeds of docs/seeds.md (the drive of the default profile, labels as the
``labels`` stage computes them): at 6 m and σ = 1.1, two passes over the same metre agreed on M_z
(Spearman over pairs ≤ 1 m apart ≥ 0.3) on 3–5 sites of five and the worlds' M_z medians reached
1.35 on the mossy site; at 8 m and σ = 1.4 they agreed on four or five on every seed, with M_z
medians 0.15–0.9. What a window feels still mixes the field with the Poisson scatter of single
rocks and roots, so the 3 m autocorrelation of M_z varies from seed to seed (docs/seeds.md).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from uavterrain.sim.errors import SimError
from uavterrain.sim.world.objects import Raster
from uavterrain.sim.world.random_fields import smooth_noise

__all__ = ["RUGGEDNESS_SCALE_M", "RUGGEDNESS_SIGMA_LN", "RuggednessError", "ruggedness_field",
           "thin_objects"]

#: blob size of the ruggedness field (m): the correlation length of its Gaussian parent
RUGGEDNESS_SCALE_M = 8.0
#: log-standard deviation of the ruggedness field: how much rougher a rough patch is
RUGGEDNESS_SIGMA_LN = 1.4


class RuggednessError(SimError, ValueError):
    """A ruggedness field or a thinning request that cannot be built."""


def ruggedness_field(shape: tuple[int, int], resolution_m: float, rng: np.random.Generator,
                     scale_m: float = RUGGEDNESS_SCALE_M,
                     sigma_ln: float = RUGGEDNESS_SIGMA_LN) -> np.ndarray:
    """(H, W) float32 lognormal ruggedness ``w`` > 0 with mean exactly 1 over the raster.

    ``sigma_ln`` = 0 gives the homogeneous world (w = 1 everywhere, no draw from ``rng``).

    >>> w = ruggedness_field((400, 400), 0.1, np.random.default_rng(0))
    >>> w.dtype.name, round(float(w.mean()), 4), bool(w.min() > 0)
    ('float32', 1.0, True)
    >>> float(ruggedness_field((8, 8), 0.1, np.random.default_rng(0), sigma_ln=0.0).max())
    1.0
    """
    if not sigma_ln >= 0 or not scale_m > 0:
        raise RuggednessError(f"need sigma_ln >= 0 and scale_m > 0, got {sigma_ln}, {scale_m}")
    if sigma_ln == 0:
        return np.ones(shape, np.float32)
    w = np.exp(np.float32(sigma_ln) * smooth_noise(shape, resolution_m, scale_m, rng))
    return (w / w.mean(dtype=np.float64)).astype(np.float32)


def thin_objects(objects: pd.DataFrame, raster: Raster, ruggedness: np.ndarray,
                 rng: np.random.Generator) -> pd.DataFrame:
    """Keep each object with probability ``w / max(w)`` at its centre.

    Objects drawn by a homogeneous Poisson process at ``rate · max(w)`` and thinned so become an
    inhomogeneous Poisson process of intensity ``rate · w`` (Lewis and Shedler's thinning).
    Objects whose centre lies outside the raster keep the probability of the nearest cell.
    """
    if ruggedness.shape != raster.shape:
        raise RuggednessError(f"ruggedness of shape {ruggedness.shape} for a raster of shape "
                              f"{raster.shape}")
    if not len(objects):
        return objects
    i, j = raster.cell_of(objects["x"].to_numpy(), objects["y"].to_numpy())
    accept = ruggedness[i, j] / ruggedness.max()
    keep = rng.random(len(objects)) < accept
    return objects[keep].reset_index(drop=True)
