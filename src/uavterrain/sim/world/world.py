"""The simulated world of one site: co-registered raster layers in a local ENU frame.

Raster convention: layer ``[i, j]`` is the cell centred at ``x = x0 + j·res`` (east) and
``y = y0 + i·res`` (north), metres in the site's local ENU frame; ``(x0, y0) = origin_xy_m``.
Every layer has the same ``(H, W)`` shape. Appearance layers (``albedo``, ``canopy_albedo``) and
physics layers (``crr``, ``height_m``) are both derived from the material and geometry, so what a
camera sees correlates with what the robot feels without encoding it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import ndimage

from uavterrain.sim.errors import SimError

#: Raster layers of a :class:`World`, with their dtype and unit.
LAYERS: dict[str, tuple[str, str]] = {
    "height_m": ("float32", "m, visible ground surface incl. rocks, roots, logs, holes"),
    "hidden_relief_m": ("float32", "m, felt by the wheels but not seen (stones under moss), "
                        "added to height_m for the wheel surface"),
    "material": ("uint8", "index into uavterrain.sim.world.materials.MATERIALS"),
    "crr": ("float32", "rolling-resistance coefficient incl. hidden moisture/compaction"),
    "damping_scale": ("float32", "hidden factor on tyre damping (moisture/compaction), ~1"),
    "canopy_height_m": ("float32", "m, vegetation height above the ground; 0 where bare"),
    "leaf_area_density": ("float32", "m^2/m^3 of leaf area inside the canopy (LAI = LAD·height)"),
    "albedo": ("float32", "(H, W, 3) linear RGB reflectance of the ground, 0..1"),
    "canopy_albedo": ("float32", "(H, W, 3) linear RGB reflectance of the vegetation, 0..1"),
}


class WorldError(SimError, ValueError):
    """A world's layers are inconsistent, or a query falls outside it."""


@dataclass
class World:
    """One site's raster world. See the module docstring for the raster convention."""

    site: str
    resolution_m: float
    origin_xy_m: tuple[float, float]
    height_m: np.ndarray
    hidden_relief_m: np.ndarray
    material: np.ndarray
    crr: np.ndarray
    damping_scale: np.ndarray
    canopy_height_m: np.ndarray
    leaf_area_density: np.ndarray
    albedo: np.ndarray
    canopy_albedo: np.ndarray
    #: discrete objects (rocks, roots, logs, holes, puddles…): one row each, columns at least
    #: ``kind, x, y`` (m, ENU) plus kind-specific sizes; ground truth for tests and sim_check.
    objects: pd.DataFrame = field(default_factory=lambda: pd.DataFrame(columns=["kind", "x", "y"]))
    #: seed of the procedural detail below the raster scale (leaf voxels, micro-texture)
    seed: int = 0
    #: edge of the procedural leaf voxels, m
    leaf_voxel_m: float = 0.02

    def __post_init__(self) -> None:
        shape = self.height_m.shape
        if len(shape) != 2:
            raise WorldError(f"{self.site}: height_m must be (H, W), got {shape}")
        for name in LAYERS:
            layer = getattr(self, name)
            expected = shape + ((3,) if name in ("albedo", "canopy_albedo") else ())
            if layer.shape != expected:
                raise WorldError(f"{self.site}: layer {name} has shape {layer.shape}, "
                                 f"expected {expected}")
        if not self.resolution_m > 0:
            raise WorldError(f"{self.site}: resolution_m must be > 0, got {self.resolution_m}")

    @property
    def shape(self) -> tuple[int, int]:
        return self.height_m.shape

    @property
    def extent_m(self) -> tuple[float, float, float, float]:
        """``(x_min, x_max, y_min, y_max)`` of the cell centres, m."""
        x0, y0 = self.origin_xy_m
        h, w = self.shape
        return x0, x0 + (w - 1) * self.resolution_m, y0, y0 + (h - 1) * self.resolution_m

    def xy_to_ij(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fractional raster indices ``(i, j)`` of ENU points ``(x, y)`` in metres."""
        x0, y0 = self.origin_xy_m
        return (np.asarray(y) - y0) / self.resolution_m, (np.asarray(x) - x0) / self.resolution_m

    def contains(self, x: np.ndarray, y: np.ndarray, margin_m: float = 0.0) -> np.ndarray:
        x_min, x_max, y_min, y_max = self.extent_m
        x, y = np.asarray(x), np.asarray(y)
        return ((x >= x_min + margin_m) & (x <= x_max - margin_m)
                & (y >= y_min + margin_m) & (y <= y_max - margin_m))

    def sample(self, layer: str, x: np.ndarray, y: np.ndarray, order: int = 1) -> np.ndarray:
        """Interpolate a 2-D ``layer`` at ENU points (bilinear by default, nearest with 0).

        Raises :class:`WorldError` when a point lies outside the raster: a trajectory that leaves
        its site is a planning bug, not something to clamp silently.
        """
        data = getattr(self, layer)
        if data.ndim != 2:
            raise WorldError(f"sample() takes a 2-D layer; {layer} is {data.shape}")
        x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
        inside = self.contains(x, y)
        if not np.all(inside):
            bad = np.flatnonzero(~np.ravel(inside))[0]
            raise WorldError(
                f"{self.site}: point ({np.ravel(x)[bad]:.2f}, {np.ravel(y)[bad]:.2f}) m is outside "
                f"the world extent {tuple(round(v, 2) for v in self.extent_m)}"
            )
        i, j = self.xy_to_ij(x, y)
        coords = np.stack([np.ravel(i), np.ravel(j)])
        values = ndimage.map_coordinates(data, coords, order=order, mode="nearest")
        return values.reshape(np.shape(x))

    def height_at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Ground height (m) at ENU points, bilinear."""
        return self.sample("height_m", x, y)

    def wheel_surface_at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Height (m) of the surface the tyres ride on: ``height_m + hidden_relief_m``."""
        return self.sample("height_m", x, y) + self.sample("hidden_relief_m", x, y)

    def normals(self) -> np.ndarray:
        """(H, W, 3) unit surface normals of ``height_m`` in ENU (central differences)."""
        dz_dy, dz_dx = np.gradient(self.height_m.astype(np.float64), self.resolution_m)
        n = np.stack([-dz_dx, -dz_dy, np.ones_like(dz_dx)], axis=-1)
        return n / np.linalg.norm(n, axis=-1, keepdims=True)

    def leaf_area_index(self) -> np.ndarray:
        """(H, W) leaf-area index, m^2 of leaves per m^2 of ground."""
        return self.leaf_area_density * self.canopy_height_m

    def downsampled(self, step: int) -> World:
        """Every ``step``-th cell of every layer (same origin, ``step``× the cell size)."""
        if step < 1:
            raise WorldError(f"downsampling step must be >= 1, got {step}")
        if step == 1:
            return self
        layers = {name: np.ascontiguousarray(getattr(self, name)[::step, ::step])
                  for name in LAYERS}
        return World(site=self.site, resolution_m=self.resolution_m * step,
                     origin_xy_m=self.origin_xy_m, objects=self.objects, seed=self.seed,
                     leaf_voxel_m=self.leaf_voxel_m, **layers)

    # -- persistence (sim truth) -------------------------------------------------------------

    def save(self, folder: Path) -> None:
        """Write the layers (``layers.npz``), objects (``objects.parquet``) and ``world.json``."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        # uncompressed: noise-like float rasters barely compress, and zlib costs ~10 s per site
        np.savez(folder / "layers.npz", **{name: getattr(self, name) for name in LAYERS})
        self.objects.to_parquet(folder / "objects.parquet", index=False)
        meta = {"site": self.site, "resolution_m": self.resolution_m,
                "origin_xy_m": list(self.origin_xy_m), "seed": self.seed,
                "leaf_voxel_m": self.leaf_voxel_m, "shape": list(self.shape),
                "layers": {name: {"dtype": d, "unit": u} for name, (d, u) in LAYERS.items()}}
        (folder / "world.json").write_text(json.dumps(meta, indent=2), encoding="utf-8")

    @classmethod
    def load(cls, folder: Path) -> World:
        folder = Path(folder)
        meta = json.loads((folder / "world.json").read_text(encoding="utf-8"))
        with np.load(folder / "layers.npz") as layers:
            arrays = {name: layers[name] for name in LAYERS}
        objects = pd.read_parquet(folder / "objects.parquet")
        return cls(site=meta["site"], resolution_m=meta["resolution_m"],
                   origin_xy_m=tuple(meta["origin_xy_m"]), objects=objects, seed=meta["seed"],
                   leaf_voxel_m=meta["leaf_voxel_m"], **arrays)


def flat_world(size_m: float = 10.0, resolution_m: float = 0.02, site: str = "flat",
               albedo: float = 0.3, crr: float = 0.02) -> World:
    """A flat, bare, uniform world centred on the origin: the reference for geometry tests."""
    n = int(round(size_m / resolution_m)) + 1
    half = (n - 1) * resolution_m / 2
    zeros = np.zeros((n, n), np.float32)
    return World(site=site, resolution_m=resolution_m, origin_xy_m=(-half, -half),
                 height_m=zeros.copy(), hidden_relief_m=zeros.copy(),
                 material=np.zeros((n, n), np.uint8),
                 crr=np.full((n, n), crr, np.float32), damping_scale=np.ones((n, n), np.float32),
                 canopy_height_m=zeros.copy(), leaf_area_density=zeros.copy(),
                 albedo=np.full((n, n, 3), albedo, np.float32),
                 canopy_albedo=np.full((n, n, 3), 0.1, np.float32))
