"""Ground materials of the simulated sites: rolling resistance and appearance.

A material fixes a *range* of rolling resistance (docs/simulator.md "World"); where a cell falls
inside the range follows a visible "variant" field that also blends the material's two colours (e.g.
dry, pale gravel vs coarse, dark gravel), so appearance correlates with Crr without encoding it. The
hidden moisture/compaction factor (±30 %) multiplies Crr on top and never touches the colours.

Colours are linear-RGB reflectances (0..1), not sRGB: a renderer applies shading, exposure and the
sRGB transfer itself. ``World.material`` holds :attr:`Material.index`, an index into
:data:`MATERIALS`.

>>> MATERIALS[MATERIAL_INDEX["road"]].crr_range
(0.013, 0.017)
>>> material_named("loose_gravel").index == MATERIAL_INDEX["loose_gravel"]
True
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from uavterrain.sim.errors import SimError


class MaterialError(SimError, KeyError):
    """An unknown material name or index."""


@dataclass(frozen=True)
class Texture:
    """How a material's albedo varies around its colour (relative luminance contrasts).

    ``coarse``/``mid``/``grain``: std of the luminance factor at ~2 m, ~0.2 m and one-cell scale;
    ``fleck_fraction`` of the surface is covered by small flecks (pebbles, leaves, needles) of
    ``fleck_rgb``, about 3–5 cm across. The mid and per-cell noise and the flecks are kept small
    (a half, a quarter and 40 % of what a texture painter would use): painted at the scales a wheel
    feels, they would hide the relief, whose shading and shadows carry the texture instead. On
    stony ground (gravel, crushed rock, road, bare soil) the grain and flecks are cut further still:
    its pebbles are relief (``Material.pebbles_per_m2``), and their shading is the texture.
    """

    coarse: float
    mid: float
    grain: float
    fleck_fraction: float
    fleck_rgb: tuple[float, float, float]
    character: str


@dataclass(frozen=True)
class Material:
    name: str
    index: int
    crr_range: tuple[float, float]          # rolling resistance, before the hidden factor
    albedo_rgb: tuple[float, float, float]  # linear RGB at variant 0
    variant_rgb: tuple[float, float, float]  # linear RGB at variant 1 (Crr at the top of its range)
    texture: Texture
    pebbles_per_m2: float = 0.0             # pebbles as relief (sim.world.stamping), at w = 1
    pebble_height_m: float = 0.01           # their median protrusion


def _m(index: int, name: str, crr: tuple[float, float], rgb: tuple[float, float, float],
       variant: tuple[float, float, float], texture: Texture,
       pebbles: tuple[float, float] = (0.0, 0.01)) -> Material:
    return Material(name, index, crr, rgb, variant, texture, *pebbles)


#: every material, ``MATERIALS[i].index == i``
MATERIALS: tuple[Material, ...] = (
    _m(0, "packed_gravel", (0.012, 0.020), (0.30, 0.28, 0.25), (0.25, 0.24, 0.22),
       Texture(0.05, 0.035, 0.008, 0.008, (0.44, 0.42, 0.39), "compacted fine gravel, pebbles"),
       pebbles=(40.0, 0.005)),
    _m(1, "loose_gravel", (0.040, 0.060), (0.27, 0.26, 0.24), (0.21, 0.20, 0.19),
       Texture(0.06, 0.05, 0.012, 0.012, (0.11, 0.11, 0.11), "coarse loose stones, strong grain"),
       pebbles=(70.0, 0.009)),
    _m(2, "packed_trail", (0.040, 0.080), (0.20, 0.16, 0.11), (0.15, 0.11, 0.075),
       Texture(0.08, 0.05, 0.02, 0.02, (0.23, 0.15, 0.08), "compacted brown soil, needles"),
       pebbles=(4.0, 0.005)),
    _m(3, "crushed_rock", (0.050, 0.080), (0.37, 0.36, 0.34), (0.30, 0.29, 0.28),
       Texture(0.07, 0.045, 0.012, 0.01, (0.16, 0.16, 0.16), "angular light-grey crushed stone"),
       pebbles=(90.0, 0.008)),
    _m(4, "moss", (0.070, 0.120), (0.10, 0.14, 0.04), (0.055, 0.105, 0.03),
       Texture(0.1, 0.075, 0.025, 0.024, (0.03, 0.05, 0.02), "green moss cushions, dark hollows")),
    _m(5, "forest_floor", (0.070, 0.120), (0.15, 0.11, 0.06), (0.11, 0.08, 0.05),
       Texture(0.08, 0.06, 0.037, 0.06, (0.26, 0.13, 0.05), "needle and leaf litter")),
    _m(6, "tall_grass", (0.080, 0.200), (0.15, 0.14, 0.08), (0.10, 0.11, 0.05),
       Texture(0.08, 0.05, 0.03, 0.08, (0.06, 0.12, 0.04), "dead-grass thatch, green shoots")),
    _m(7, "shrub", (0.080, 0.160), (0.11, 0.09, 0.055), (0.08, 0.07, 0.045),
       Texture(0.08, 0.06, 0.03, 0.06, (0.18, 0.10, 0.05), "litter under shrubs")),
    _m(8, "road", (0.013, 0.017), (0.29, 0.27, 0.24), (0.26, 0.25, 0.23),
       Texture(0.04, 0.025, 0.008, 0.008, (0.40, 0.38, 0.35), "graded gravel road"),
       pebbles=(25.0, 0.004)),
    _m(9, "lawn", (0.045, 0.075), (0.09, 0.14, 0.05), (0.07, 0.12, 0.04),
       Texture(0.06, 0.04, 0.025, 0.032, (0.13, 0.15, 0.06), "mown grass over soil")),
    _m(10, "bare_soil", (0.040, 0.080), (0.18, 0.14, 0.09), (0.13, 0.10, 0.07),
       Texture(0.08, 0.05, 0.015, 0.01, (0.24, 0.21, 0.17), "bare mineral soil, small stones"),
       pebbles=(12.0, 0.006)),
    _m(11, "water", (0.100, 0.200), (0.025, 0.03, 0.035), (0.02, 0.025, 0.03),
       Texture(0.02, 0.01, 0.005, 0.0, (0.02, 0.025, 0.03), "still muddy water (puddle)")),
    _m(12, "wood", (0.030, 0.050), (0.14, 0.10, 0.07), (0.10, 0.07, 0.05),
       Texture(0.06, 0.05, 0.03, 0.02, (0.20, 0.22, 0.17), "bark of logs and roots, lichen")),
    _m(13, "rock", (0.020, 0.040), (0.38, 0.35, 0.33), (0.23, 0.23, 0.24),
       Texture(0.05, 0.04, 0.025, 0.024, (0.18, 0.20, 0.15), "grey boulder, lichen spots")),
)

MATERIAL_INDEX: dict[str, int] = {m.name: m.index for m in MATERIALS}


def material_named(name: str) -> Material:
    """The material called ``name``; raises :class:`MaterialError` naming the known ones."""
    try:
        return MATERIALS[MATERIAL_INDEX[name]]
    except KeyError as err:
        raise MaterialError(f"unknown material {name!r}; known: {sorted(MATERIAL_INDEX)}") from err


def material_table(attribute: str) -> np.ndarray:
    """A lookup table over material indices, ``(N,)`` or ``(N, k)`` float32.

    ``attribute`` is ``crr_low``, ``crr_high``, ``albedo_rgb``, ``variant_rgb``, ``fleck_rgb``,
    a :class:`Texture` contrast (``coarse``, ``mid``, ``grain``, ``fleck_fraction``) or a pebble
    field (``pebbles_per_m2``, ``pebble_height_m``). Index a
    ``(H, W)`` material raster with it: ``material_table("crr_low")[world.material]``.

    >>> material_table("albedo_rgb").shape == (len(MATERIALS), 3)
    True
    """
    if attribute == "crr_low":
        values = [m.crr_range[0] for m in MATERIALS]
    elif attribute == "crr_high":
        values = [m.crr_range[1] for m in MATERIALS]
    elif attribute in ("albedo_rgb", "variant_rgb"):
        values = [getattr(m, attribute) for m in MATERIALS]
    elif attribute in ("coarse", "mid", "grain", "fleck_fraction", "fleck_rgb"):
        values = [getattr(m.texture, attribute) for m in MATERIALS]
    elif attribute in ("pebbles_per_m2", "pebble_height_m"):
        values = [getattr(m, attribute) for m in MATERIALS]
    else:
        raise MaterialError(f"no material attribute {attribute!r}")
    return np.asarray(values, dtype=np.float32)


def lookup(table: np.ndarray, index: np.ndarray) -> np.ndarray:
    """``table[index]`` for a 1-D float32 table and an integer raster (cv2.LUT if uint8).

    >>> lookup(np.array([0.5, 2.0], np.float32), np.array([[1, 0]], np.uint8)).tolist()
    [[2.0, 0.5]]
    """
    table = np.asarray(table, dtype=np.float32)
    if index.dtype == np.uint8 and table.ndim == 1 and len(table) <= 256 and index.ndim == 2:
        padded = np.zeros((256, 1), np.float32)
        padded[: len(table), 0] = table
        return cv2.LUT(index, padded)
    return table[index]


def _check_table() -> None:
    # an index mismatch would silently paint the wrong colour or Crr on a whole region
    for i, m in enumerate(MATERIALS):
        if m.index != i or not 0 < m.crr_range[0] <= m.crr_range[1]:
            raise MaterialError(f"MATERIALS[{i}] ({m.name}) has index {m.index}, Crr {m.crr_range}")


_check_table()
