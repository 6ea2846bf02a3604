"""Terrain patches of the points of interest, seen from the robot and from the drone: the
``patches`` stage (paper Sec. III-B).

A patch is the ``size_m`` × ``size_m`` (1.5 m) square of ground centred on a POI and aligned with
its heading: the travel direction points up (row 0 is the far edge), the robot's right is to the
right. Its pixel ``(c, r)`` (centres at integers) lies at ``forward = ((P − 1)/2 − r)·g``,
``right = (c − (P − 1)/2)·g`` metres from the POI, ``g = size_m / P``. Both views map the
patch's pixels into their image through one 3 × 3 matrix (a plane homography: the ground is
locally flat) and resample it the same way (:func:`warp_patch`): the patch is warped at an integer
multiple of its size so that no image pixel is skipped, then area-averaged down to ``P``, so a
patch pixel is the mean of its ground square whatever the view's resolution (plain bilinear
sampling would alias where the image is finer than the patch).

The per-view geometry is in :mod:`uavterrain.dataset.ugv` (ground camera: calibrated extrinsics
and the instant's roll and pitch, flat ground) and :mod:`uavterrain.dataset.uav` (drone: the
roof marker's scale and orientation, corrected for its height above the ground).

Output ``data/patches/``: ``ugv.npy`` and ``uav.npy`` ((N, P, P, 3) RGB uint8), ``index.parquet``
(one row per view: ``view_id``, ``poi_id``, ``view``, ``session``, ``t_frame``, ``distance_m``,
``row`` into that view's array, and quality fields: :data:`INDEX_COLUMNS`, then
:data:`QUALITY_COLUMNS` of each view), ``summary.json`` (per
session: counts of frames and views used and skipped, with reasons; the paper-vs-corrected drone
scale difference). The folder is written whole, as a hidden sibling renamed into place.

Index fields. ``t_frame``: robot-clock time of the frame (s); ``frame``: its key (ground: header
stamp in ns; drone: the video's frame number); ``distance_m``: ground, horizontal camera centre
-> patch centre; drone, camera centre -> patch centre; ``in_view``: fraction of the patch inside
the image (drone: always 1); ``u_px, v_px``: the patch centre in the image (ground: NaN when
outside); ``supersample``: the warp's factor; ``dt_poi_s``: POI time − frame time; ``straight``:
the frame lies in a straight stretch. Ground: ``footprint_long_m``, ``footprint_short_m`` (one
image pixel on the ground at the patch centre, along and across the line of sight),
``roll_rad, pitch_rad`` (the attitude used). Drone: ``robot_offset_m`` (robot -> POI,
horizontal), ``covered`` (share of the patch on the robot's body), ``gsd_m`` and ``gsd_paper_m``
(ground metres per pixel, corrected and the paper's), ``altitude_m`` (camera above the ground),
``marker_perimeter_px``, ``paper_shift_m`` (ground distance between the two methods' centres).

This module knows nothing of the simulator: it reads ``data/raw``, ``data/interim``,
``data/attitude``, ``data/calibration.yaml`` and ``data/sync.yaml`` only.
"""

from __future__ import annotations

import json
import shutil
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pandas as pd

from uavterrain.core.contracts import VIEWS
from uavterrain.core.params import ParamsError, read_choice, read_number, require_keys
from uavterrain.core.robot import RobotConfig
from uavterrain.dataset.errors import DatasetError
from uavterrain.dataset.pois import PoiConfig, PoiError

#: columns of index.parquet common to both views; view-specific quality fields follow
INDEX_COLUMNS = ("view_id", "poi_id", "view", "session", "t_frame", "distance_m", "row",
                 "frame", "in_view", "u_px", "v_px", "supersample", "dt_poi_s", "straight")
#: the quality fields each view adds (NaN in the other view's rows)
QUALITY_COLUMNS = {
    "ugv": ("footprint_long_m", "footprint_short_m", "roll_rad", "pitch_rad"),
    "uav": ("robot_offset_m", "covered", "gsd_m", "gsd_paper_m", "altitude_m",
            "marker_perimeter_px", "paper_shift_m"),
}
INDEX_FILE, SUMMARY_FILE = "index.parquet", "summary.json"


class PatchError(DatasetError, ValueError):
    """Patches cannot be extracted: bad parameters, missing or malformed inputs."""


@dataclass(frozen=True)
class PatchGeometry:
    """``patches.patch``: the square cut around every POI."""

    size_m: float         # side on the ground
    size_px: int          # side in the arrays (256 / sim.scale on the simulated data)
    max_supersample: int  # warp at most this many times the patch size before averaging down

    @property
    def gsd_m(self) -> float:
        return self.size_m / self.size_px


@dataclass(frozen=True)
class UgvConfig:
    """``patches.ugv``: which ground-camera views are kept."""

    max_distance_m: float   # camera centre -> patch centre, horizontal
    min_in_view: float      # fraction of the patch inside the image
    upcoming_only: bool = True  # only POIs the robot reaches after the frame (path ahead)


@dataclass(frozen=True)
class UavConfig:
    """``patches.uav`` plus the marker of ``sync.marker`` (one source for the marker)."""

    scale_method: str                    # corrected | paper: which patches are cut
    marker_dictionary: str
    marker_id: int
    marker_side_m: float
    marker_height_m: float               # marker plane above the ground
    upsample: int                        # detection retry factor
    marker_yaw_rad: float                # the marker's top edge direction in base_link
    marker_xy_m: tuple[float, float]     # marker centre in base_link
    body_size_m: tuple[float, float]     # the robot's footprint (length, width)
    body_margin_m: float                 # grown by this before testing a patch against it
    max_covered: float                   # fraction of a patch the body may cover


@dataclass(frozen=True)
class PatchesConfig:
    """The ``patches`` section of params.yaml (and ``sync.marker``)."""

    pois: PoiConfig
    patch: PatchGeometry
    ugv: UgvConfig
    uav: UavConfig

    @classmethod
    def from_params(cls, section: Mapping[str, Any], marker: Mapping[str, Any],
                    robot: Mapping[str, Any]) -> PatchesConfig:
        """``section``: params ``patches``; ``marker``: params ``sync.marker`` (how the marker is
        detected); ``robot``: params ``robot`` (the marker and the body the drone sees)."""
        top = require_keys(section, ("pois", "patch", "ugv", "uav"), "patches", PatchError)
        try:
            pois = PoiConfig.from_params(top["pois"])
            body = RobotConfig.from_params(robot)
        except (PoiError, ParamsError) as err:
            raise PatchError(str(err)) from err
        where = "patches.patch"
        p = require_keys(top["patch"], ("size_m", "size_px", "max_supersample"), where,
                         PatchError)
        patch = PatchGeometry(read_number(p, "size_m", where, error=PatchError),
                              read_number(p, "size_px", where, low=1, integer=True,
                                          error=PatchError),
                              read_number(p, "max_supersample", where, integer=True,
                                          error=PatchError))
        where = "patches.ugv"
        g = require_keys(top["ugv"], ("max_distance_m", "min_in_view", "upcoming_only"), where,
                         PatchError)
        if not isinstance(g["upcoming_only"], bool):
            raise PatchError(f"params {where}.upcoming_only must be true or false, got "
                             f"{g['upcoming_only']!r}")
        ugv = UgvConfig(read_number(g, "max_distance_m", where, error=PatchError),
                        read_number(g, "min_in_view", where, high=1.0, error=PatchError),
                        g["upcoming_only"])
        where = "patches.uav"
        a = require_keys(top["uav"], ("scale_method", "body_margin_m", "max_covered"), where,
                         PatchError)
        detection = require_keys(marker, ("upsample",), "sync.marker", PatchError)
        uav = UavConfig(read_choice(a, "scale_method", where, ("corrected", "paper"), PatchError),
                        body.marker.dictionary, body.marker.id, body.marker.side_m,
                        body.marker.height_m,
                        read_number(detection, "upsample", "sync.marker", integer=True,
                                    error=PatchError),
                        body.marker.yaw_rad, body.marker.xy_m, body.footprint_m,
                        read_number(a, "body_margin_m", where, low=None, error=PatchError),
                        read_number(a, "max_covered", where, low=None, error=PatchError))
        return cls(pois, patch, ugv, uav)


# -- patch geometry shared by both views -------------------------------------------------------

def patch_to_world(x_m: float, y_m: float, heading_rad: float, size_m: float,
                   size_px: int) -> np.ndarray:
    """(3, 3) affine map of patch pixels ``(c, r, 1)`` to ENU ground points ``(x, y, 1)`` (m).

    >>> A = patch_to_world(2.0, 1.0, np.pi / 2, 1.5, 3)   # heading north: up is north
    >>> np.round(A @ [1, 0, 1], 6).tolist(), np.round(A @ [2, 1, 1], 6).tolist()
    ([2.0, 1.5, 1.0], [2.5, 1.0, 1.0])
    """
    g, m = size_m / size_px, (size_px - 1) / 2
    c, s = np.cos(heading_rad), np.sin(heading_rad)
    # forward = (m - r)·g along (c, s); right = (col - m)·g along (s, -c)
    return np.array([[g * s, -g * c, x_m + g * m * (c - s)],
                     [-g * c, -g * s, y_m + g * m * (s + c)],
                     [0.0, 0.0, 1.0]])


def world_to_robot(x_m: float, y_m: float, heading_rad: float) -> np.ndarray:
    """(3, 3) rigid map of ENU points ``(x, y, 1)`` into the level robot frame (x forward,
    y left)."""
    c, s = np.cos(heading_rad), np.sin(heading_rad)
    return np.array([[c, s, -(c * x_m + s * y_m)], [-s, c, s * x_m - c * y_m], [0.0, 0.0, 1.0]])


def patch_grid(size_px: int, points: int = 16) -> np.ndarray:
    """(points², 2) patch coordinates ``(c, r)`` of a regular grid of sample points."""
    step = size_px / points
    v = (np.arange(points) + 0.5) * step - 0.5
    c, r = np.meshgrid(v, v)
    return np.column_stack([c.ravel(), r.ravel()])


def patch_outline(size_px: int) -> np.ndarray:
    """(4, 2) outer corners ``(c, r)`` of the patch, clockwise on screen from the top left."""
    e = size_px - 0.5
    return np.array([[-0.5, -0.5], [e, -0.5], [e, e], [-0.5, e]])


def map_points(H: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(xy (N, 2), w (N,))``: (N, 2) points through the (3, 3) ``H``; w <= 0 means behind."""
    q = np.column_stack([points, np.ones(len(points))]) @ np.asarray(H).T
    with np.errstate(divide="ignore", invalid="ignore"):
        return q[:, :2] / q[:, 2:3], q[:, 2]


def fraction_inside(H_img_patch: np.ndarray, size_px: int, width: int, height: int,
                    points: int = 16) -> float:
    """Fraction of a ``points`` × ``points`` grid of the patch that lands in front of the camera
    and inside the ``width`` × ``height`` image."""
    xy, w = map_points(H_img_patch, patch_grid(size_px, points))
    inside = ((w > 0) & (xy[:, 0] >= -0.5) & (xy[:, 0] <= width - 0.5)
              & (xy[:, 1] >= -0.5) & (xy[:, 1] <= height - 0.5))
    return float(inside.mean())


def supersample_factor(H_img_patch: np.ndarray, size_px: int, max_factor: int) -> int:
    """Smallest integer k (<= ``max_factor``) such that a patch warped at k × its size steps at
    most one image pixel anywhere on the patch (the Jacobian's largest singular value at the
    corners and the centre)."""
    H = np.asarray(H_img_patch, dtype=np.float64)
    probes = np.vstack([patch_outline(size_px), [[(size_px - 1) / 2] * 2]])
    q = np.column_stack([probes, np.ones(len(probes))]) @ H.T
    q = q[q[:, 2] > 0]
    if not len(q):
        return 1
    # d(u, v)/d(c, r) = (H[:2, :2] - x ⊗ H[2, :2]) / w at each probe, as (N, 2, 2)
    J = (H[None, :2, :2] - (q[:, :2, None] / q[:, 2, None, None]) * H[None, 2, None, :2]) \
        / q[:, 2, None, None]
    frob = np.sum(J**2, axis=(1, 2))
    det = J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0]
    largest = np.sqrt(0.5 * (frob + np.sqrt(np.maximum(frob**2 - 4 * det**2, 0.0))))
    return int(np.clip(np.ceil(largest.max() - 1e-9), 1, max_factor))


def warp_patch(image: np.ndarray, H_img_patch: np.ndarray, size_px: int,
               supersample: int = 1) -> np.ndarray:
    """(P, P, C) patch of an (H, W, C) image: ``H_img_patch`` (3, 3) maps patch pixels into it.

    Warped bilinearly at ``supersample`` × the size, then averaged over k × k blocks
    (``cv2.INTER_AREA`` at an integer factor): block centres fall on the patch's pixel centres.
    Pixels whose source lies outside the image are 0.
    """
    k = int(supersample)
    if k < 1:
        raise PatchError(f"supersample must be >= 1, got {supersample}")
    # fine pixel c' sits at patch coordinate (c' + 0.5) / k - 0.5
    S = np.array([[1.0 / k, 0.0, 0.5 / k - 0.5], [0.0, 1.0 / k, 0.5 / k - 0.5], [0, 0, 1.0]])
    fine = cv2.warpPerspective(image, np.asarray(H_img_patch, np.float64) @ S,
                               (size_px * k, size_px * k),
                               flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                               borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    if k == 1:
        return fine
    return cv2.resize(fine, (size_px, size_px), interpolation=cv2.INTER_AREA)


def mask_behind(patch: np.ndarray, H_img_patch: np.ndarray, width: int,
                height: int) -> tuple[np.ndarray, float]:
    """Zero the pixels of a partly visible patch whose source is behind the camera or outside
    the image (a homography maps points behind onto mirrored pixels); return it and the exact
    visible fraction."""
    P = patch.shape[0]
    c, r = np.meshgrid(np.arange(P, dtype=np.float64), np.arange(P, dtype=np.float64))
    xy, w = map_points(H_img_patch, np.column_stack([c.ravel(), r.ravel()]))
    ok = ((w > 0) & (xy[:, 0] >= -0.5) & (xy[:, 0] <= width - 0.5)
          & (xy[:, 1] >= -0.5) & (xy[:, 1] <= height - 0.5)).reshape(P, P)
    out = patch.copy()
    out[~ok] = 0
    return out, float(ok.mean())


# -- storage -----------------------------------------------------------------------------------

@dataclass
class PatchStore:
    """Patches and their index rows, accumulated per view, written as one folder."""

    size_px: int
    patches: dict[str, list[np.ndarray]] = field(default_factory=lambda: {v: [] for v in VIEWS})
    rows: list[dict[str, Any]] = field(default_factory=list)

    def add(self, view: str, patch: np.ndarray, row: Mapping[str, Any]) -> None:
        if patch.shape != (self.size_px, self.size_px, 3) or patch.dtype != np.uint8:
            raise PatchError(f"a {view} patch must be ({self.size_px}, {self.size_px}, 3) uint8, "
                             f"got {patch.dtype} {patch.shape}")
        index = len(self.patches[view])
        self.patches[view].append(patch)
        key = f"{row['session']}-{view}-{row['frame']}-{row['poi_id']}"
        self.rows.append({"view_id": key, "view": view, "row": index, **row})

    def count(self, view: str) -> int:
        return len(self.patches[view])

    def index(self) -> pd.DataFrame:
        """Every view's row: :data:`INDEX_COLUMNS`, then both views' quality fields."""
        columns = [*INDEX_COLUMNS, *(c for v in VIEWS for c in QUALITY_COLUMNS[v])]
        table = pd.DataFrame(self.rows)
        extra = [c for c in table.columns if c not in columns]
        return table.reindex(columns=columns + extra).reset_index(drop=True)

    def write(self, folder: Path, summary: Mapping[str, Any]) -> Path:
        """``folder`` whole: ``ugv.npy``, ``uav.npy``, ``index.parquet``, ``summary.json``."""
        folder = Path(folder)
        folder.parent.mkdir(parents=True, exist_ok=True)
        scratch = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", suffix=".partial",
                                        dir=folder.parent))
        try:
            for view in VIEWS:
                data = self.patches[view]
                out = np.lib.format.open_memmap(scratch / f"{view}.npy", mode="w+", dtype=np.uint8,
                                                shape=(len(data), self.size_px, self.size_px, 3))
                for k, patch in enumerate(data):
                    out[k] = patch
                out.flush()
                del out
            self.index().to_parquet(scratch / INDEX_FILE, index=False)
            (scratch / SUMMARY_FILE).write_text(json.dumps(summary, indent=2, default=_jsonable),
                                                encoding="utf-8")
            if folder.exists():
                shutil.rmtree(folder)
            scratch.rename(folder)
        except BaseException:
            shutil.rmtree(scratch, ignore_errors=True)
            raise
        return folder


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def read_patch_index(folder: Path) -> pd.DataFrame:
    """``data/patches/index.parquet``."""
    path = Path(folder) / INDEX_FILE
    if not path.is_file():
        raise PatchError(f"no patch index at {path}; run the patches stage")
    return pd.read_parquet(path)


def read_patch_array(folder: Path, view: str) -> np.ndarray:
    """(N, P, P, 3) uint8 patches of one view, memory-mapped (rows: the index's ``row``)."""
    if view not in VIEWS:
        raise PatchError(f"view must be one of {VIEWS}, got {view!r}")
    path = Path(folder) / f"{view}.npy"
    if not path.is_file():
        raise PatchError(f"no {view} patches at {path}; run the patches stage")
    return np.load(path, mmap_mode="r")
