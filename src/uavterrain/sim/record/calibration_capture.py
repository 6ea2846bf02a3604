"""The calibration captures: a chessboard on flat ground, seen by the ground camera at its mount.

Paper Sec. III-B: the camera→robot extrinsic ``^R_C T`` comes from a chessboard laid on flat
ground in front of the robot. The robot stands at rest at the origin of a small flat area
(base_link = world frame, level); the board is printed into the ground albedo (it has no
thickness) and moved to several placements; each is rendered with the same renderer, robot body
and sensor model as the session frames. What a person in the field would bring back is written
to ``folder``::

    images/capture_NN.png   lossless RGB frames of the ZED X left camera
    camera_info.yaml        ROS camera_info layout (camera_calibration_parsers)
    capture.yaml            board geometry, frame definitions and the taped placements

The placements in ``capture.yaml`` are measured with a tape (truth + Gaussian error), as
docs/simulator.md asks; the true ones, and the true ``T_base_cam``, are returned (and written to sim
truth by :func:`write_calibration_truth`), never put into ``folder``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from uavterrain.core.geometry import OPTICAL_FROM_BODY, rpy_from_rotation
from uavterrain.sim.errors import SimError
from uavterrain.sim.record.capture import GroundCameraMount, render_frame
from uavterrain.sim.render.camera import PinholeCamera, SensorModel, apply_sensor, zed_x_left
from uavterrain.sim.render.renderer import prepare_world
from uavterrain.sim.world.materials import MATERIAL_INDEX
from uavterrain.sim.world.random_fields import smooth_uniform
from uavterrain.sim.world.surface import paint_ground
from uavterrain.sim.world.world import World

#: key of the calibration stream in the campaign's seed sequence (independent of the sites')
CALIBRATION_STREAM = 0xCA11
TRUTH_FOLDER = "calibration"
#: not ``truth.yaml``: a folder of sim truth holding that file is taken for a session
TRUTH_FILE = "capture_truth.yaml"
BOARD_FRAME_TEXT = (
    "corner (i, j), i = 0..cols-1, j = 0..rows-1, is detection index k = j*cols + i and sits at "
    "((i - (cols-1)/2)*square_m, (j - (rows-1)/2)*square_m, 0) in the board frame: origin at the "
    "centre of the inner-corner grid, x along increasing i, y along increasing j, z = x cross y "
    "up out of the printed face. The square whose lowest corner is (i, j), i in -1..cols-1, "
    "j in -1..rows-1, is black where i + j is even: the outer square at corner 0 is black, the "
    "one at the opposite end white (cols + rows is odd), so the board's orientation is "
    "unambiguous.")
PLACEMENT_TEXT = (
    "x_m, y_m: the board frame's origin in base_link (REP 103: x forward, y left, on the ground "
    "plane under the robot's centre); yaw_deg: angle of the board's x axis from base_link x, "
    "counter-clockwise seen from above. The board lies flat on the ground, face up, its printed "
    "face thickness_m above the ground plane. Measured with a tape: see `measurement`.")


class CalibrationCaptureError(SimError, ValueError):
    """A calibration capture cannot be made: bad board, placement out of the area or out of view."""


@dataclass(frozen=True)
class Chessboard:
    """A printed chessboard: ``cols x rows`` inner corners, ``square_m`` squares, white margin."""

    cols: int = 4
    rows: int = 7
    square_m: float = 0.20
    margin_m: float = 0.10
    black: float = 0.04      # linear reflectance of the print (matte laser toner, white paper)
    white: float = 0.80

    def __post_init__(self) -> None:
        if self.cols < 2 or self.rows < 2 or (self.cols + self.rows) % 2 == 0:
            raise CalibrationCaptureError(
                f"a {self.cols} x {self.rows} board is ambiguous under a 180° turn; "
                "use inner-corner counts of which one is odd and one even")
        if not (self.square_m > 0 and self.margin_m >= 0 and 0 <= self.black < self.white <= 1):
            raise CalibrationCaptureError(f"bad board geometry or print: {self}")

    @property
    def half_extent_m(self) -> tuple[float, float]:
        """Half size (x, y) of the printed sheet, margin included, m."""
        return ((self.cols + 1) * self.square_m / 2 + self.margin_m,
                (self.rows + 1) * self.square_m / 2 + self.margin_m)

    def corners_board(self) -> np.ndarray:
        """(cols*rows, 3) inner corners in the board frame (m), in detection order."""
        i, j = np.meshgrid(np.arange(self.cols), np.arange(self.rows))
        x = (i.ravel() - (self.cols - 1) / 2) * self.square_m
        y = (j.ravel() - (self.rows - 1) / 2) * self.square_m
        return np.column_stack([x, y, np.zeros_like(x)])

    def reflectance(self, bx: np.ndarray, by: np.ndarray) -> np.ndarray:
        """Reflectance at board-frame points ``(bx, by)`` (m); NaN outside the sheet."""
        s = self.square_m
        i = np.floor(bx / s + (self.cols - 1) / 2)
        j = np.floor(by / s + (self.rows - 1) / 2)
        inside_squares = (i >= -1) & (i <= self.cols - 1) & (j >= -1) & (j <= self.rows - 1)
        value = np.where(inside_squares & ((i + j) % 2 == 0), self.black, self.white)
        hx, hy = self.half_extent_m
        return np.where((np.abs(bx) <= hx) & (np.abs(by) <= hy), value, np.nan)

    def describe(self) -> dict[str, Any]:
        return {"inner_corners": {"cols": self.cols, "rows": self.rows},
                "square_m": self.square_m, "margin_m": self.margin_m, "thickness_m": 0.0,
                "origin": "centre of the inner-corner grid", "frame": BOARD_FRAME_TEXT}


@dataclass(frozen=True)
class Placement:
    """Where the board lies: its frame's origin ``(x_m, y_m)`` in base_link and ``yaw_deg``."""

    x_m: float
    y_m: float
    yaw_deg: float

    def transform(self) -> np.ndarray:
        """(4, 4) ``T_base_board``."""
        c, s = np.cos(np.radians(self.yaw_deg)), np.sin(np.radians(self.yaw_deg))
        T = np.eye(4)
        T[:2, :2] = [[c, -s], [s, c]]
        T[:2, 3] = self.x_m, self.y_m
        return T


#: board centres 2.35-2.9 m ahead of base_link (1.55-2.1 m ahead of the camera), ±0.7 m
#: lateral, yaw ±25°: the printed squares stay in view and >= 5 px deep at scale 4
DEFAULT_PLACEMENTS: tuple[Placement, ...] = (
    Placement(2.35, 0.00, 0.0), Placement(2.45, 0.45, 8.0), Placement(2.45, -0.45, -10.0),
    Placement(2.65, 0.70, 20.0), Placement(2.65, 0.25, 25.0), Placement(2.65, -0.30, -25.0),
    Placement(2.65, -0.70, -15.0), Placement(2.90, 0.05, 5.0),
)


@dataclass(frozen=True)
class TapeModel:
    """Field measurement error of a placement: σ of each position coordinate and of the yaw."""

    position_sigma_m: float = 0.005
    yaw_sigma_deg: float = 0.5


def calibration_stream(seed: int) -> np.random.Generator:
    """The calibration captures' random generator, derived from the campaign ``seed``."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), CALIBRATION_STREAM]))


def build_calibration_area(resolution_m: float, rng: np.random.Generator,
                           extent_m: tuple[float, float, float, float] = (-1.0, 7.0, -4.0, 4.0),
                           ) -> World:
    """A flat, bare packed-gravel area around the robot, ``extent_m`` = (x0, x1, y0, y1) m."""
    x0, x1, y0, y1 = extent_m
    shape = (int(round((y1 - y0) / resolution_m)) + 1, int(round((x1 - x0) / resolution_m)) + 1)
    material = np.full(shape, MATERIAL_INDEX["packed_gravel"], np.uint8)
    variant = smooth_uniform(shape, resolution_m, 1.5, rng)
    zeros = np.zeros(shape, np.float32)
    return World(site="calibration", resolution_m=resolution_m, origin_xy_m=(x0, y0),
                 height_m=zeros, hidden_relief_m=zeros.copy(), material=material,
                 crr=np.full(shape, 0.015, np.float32), damping_scale=np.ones(shape, np.float32),
                 canopy_height_m=zeros.copy(), leaf_area_density=zeros.copy(),
                 albedo=paint_ground(material, variant, resolution_m, rng),
                 canopy_albedo=np.zeros(shape + (3,), np.float32))


def paint_board(world: World, board: Chessboard, placement: Placement,
                supersample: int = 6) -> World:
    """A copy of ``world`` with ``board`` printed into its albedo at ``placement``.

    Each cell takes the mean of ``supersample²`` point samples of the print (box filter), so the
    square edges are anti-aliased at sub-cell accuracy rather than snapped to cells.
    """
    T = placement.transform()
    hx, hy = board.half_extent_m
    reach = np.hypot(hx, hy)
    i0, j0 = (int(np.floor(v)) for v in world.xy_to_ij(T[0, 3] - reach, T[1, 3] - reach))
    i1, j1 = (int(np.ceil(v)) + 1 for v in world.xy_to_ij(T[0, 3] + reach, T[1, 3] + reach))
    if i0 < 0 or j0 < 0 or i1 > world.shape[0] or j1 > world.shape[1]:
        raise CalibrationCaptureError(f"board at {placement} leaves the calibration area "
                                      f"{tuple(round(v, 2) for v in world.extent_m)}")
    res = world.resolution_m
    offsets = ((np.arange(supersample) + 0.5) / supersample - 0.5) * res
    ii, jj = np.mgrid[i0:i1, j0:j1]
    x = world.origin_xy_m[0] + jj * res
    y = world.origin_xy_m[1] + ii * res
    c, s = T[0, 0], T[1, 0]
    cover = np.zeros(ii.shape, np.float32)
    value = np.zeros(ii.shape, np.float32)
    for dy in offsets:
        for dx in offsets:
            px, py = x + dx - T[0, 3], y + dy - T[1, 3]
            r = board.reflectance(c * px + s * py, -s * px + c * py)
            inside = np.isfinite(r)
            cover += inside
            value += np.where(inside, r, 0.0).astype(np.float32)
    n = float(supersample * supersample)
    cover /= n
    printed = np.divide(value, cover * n, out=np.zeros_like(value), where=cover > 0)
    albedo = world.albedo.copy()
    patch = albedo[i0:i1, j0:j1]
    patch[:] = patch * (1 - cover[..., None]) + (printed * cover)[..., None]
    layers = {name: getattr(world, name) for name in ("height_m", "hidden_relief_m", "material",
                                                      "crr", "damping_scale", "canopy_height_m",
                                                      "leaf_area_density", "canopy_albedo")}
    return World(site=world.site, resolution_m=res, origin_xy_m=world.origin_xy_m, albedo=albedo,
                 seed=world.seed, leaf_voxel_m=world.leaf_voxel_m, **layers)


def camera_info_document(camera: PinholeCamera) -> dict[str, Any]:
    """ROS camera_info YAML (camera_calibration_parsers layout) of an ideal pinhole."""
    K = np.asarray(camera.K, dtype=np.float64)
    P = np.column_stack([K, np.zeros(3)])
    return {"image_width": int(camera.width), "image_height": int(camera.height),
            "camera_name": camera.name,
            "camera_matrix": {"rows": 3, "cols": 3, "data": K.ravel().tolist()},
            "distortion_model": "plumb_bob",
            "distortion_coefficients": {"rows": 1, "cols": 5, "data": [0.0] * 5},
            "rectification_matrix": {"rows": 3, "cols": 3, "data": np.eye(3).ravel().tolist()},
            "projection_matrix": {"rows": 3, "cols": 4, "data": P.ravel().tolist()}}


def measure_placement(true: Placement, tape: TapeModel, rng: np.random.Generator) -> Placement:
    """The placement as read off a tape: truth plus independent Gaussian errors."""
    dx, dy = rng.normal(0.0, tape.position_sigma_m, 2)
    # a tape reads to the millimetre and a protractor to a tenth of a degree
    return Placement(round(float(true.x_m + dx), 3), round(float(true.y_m + dy), 3),
                     round(float(true.yaw_deg + rng.normal(0.0, tape.yaw_sigma_deg)), 1))


def _check_in_view(board: Chessboard, placement: Placement, camera: PinholeCamera,
                   T_base_cam: np.ndarray,
                   margin_px: float = 2.0) -> None:
    # the squares and half the white margin: the sheet's outer edge may touch the image border
    hx, hy = (h - board.margin_m / 2 for h in board.half_extent_m)
    sheet = np.array([[sx * hx, sy * hy, 0.0, 1.0] for sx in (-1, 1) for sy in (-1, 1)])
    pc = (np.linalg.inv(T_base_cam) @ placement.transform() @ sheet.T)[:3]
    uv = (camera.K @ pc)[:2] / pc[2]
    ok = (np.all(pc[2] > 0) and np.all(uv[0] >= margin_px) and np.all(uv[1] >= margin_px)
          and np.all(uv[0] <= camera.width - 1 - margin_px)
          and np.all(uv[1] <= camera.height - 1 - margin_px))
    if not ok:
        raise CalibrationCaptureError(f"board sheet at {placement} is not wholly in view")


def _yaml_dump(path: Path, doc: dict[str, Any]) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    # flow style for the innermost lists: matrices read as rows of numbers, as ROS writes them
    tmp.write_text(yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=100),
                   encoding="utf-8")
    os.replace(tmp, path)


def record_calibration(folder: Path, scale: int, mount: GroundCameraMount, rng: np.random.Generator,
                       board: Chessboard = Chessboard(),
                       placements: tuple[Placement, ...] = DEFAULT_PLACEMENTS,
                       tape: TapeModel = TapeModel(), resolution_m: float | None = None,
                       sensor: SensorModel = SensorModel(), require_in_view: bool = True,
                       truth_dir: Path | None = None) -> dict[str, Any]:
    """Render and write the calibration captures into ``folder``; return the truth.

    ``resolution_m`` of the area's raster defaults to 5 mm (2.5 mm at scale 1), finer than the
    camera's ground footprint on the board. ``require_in_view`` False allows a placement off the
    image (a capture the pipeline has to skip). With ``truth_dir`` the truth is also written to
    ``truth_dir/calibration/capture_truth.yaml``.
    """
    if not placements:
        raise CalibrationCaptureError("no board placements to capture")
    folder = Path(folder)
    camera = zed_x_left(scale)
    T_base_cam = mount.transform()
    res = resolution_m if resolution_m is not None else (0.0025 if scale < 2 else 0.005)
    area = build_calibration_area(res, rng)
    if require_in_view:
        for placement in placements:
            _check_in_view(board, placement, camera, T_base_cam)
    (folder / "images").mkdir(parents=True, exist_ok=True)
    for stale in (folder / "images").glob("capture_*.png"):
        stale.unlink()  # a rerun with fewer placements must not leave unlisted frames behind
    captures, truth_placements = [], []
    bare = prepare_world(area)
    for k, placement in enumerate(placements):
        # the board changes only the albedo: geometry and light are baked once for all captures
        rw = bare.with_albedo(paint_board(area, board, placement))
        # base_link is the world frame: the robot stands level at the origin
        radiance = render_frame(rw, camera, T_base_cam, np.eye(4), seed=k)
        image, _ = apply_sensor(radiance, rng, sensor)
        name = f"images/capture_{k:02d}.png"
        if not cv2.imwrite(str(folder / name), cv2.cvtColor(image, cv2.COLOR_RGB2BGR)):
            raise CalibrationCaptureError(f"OpenCV could not write {folder / name}")
        measured = measure_placement(placement, tape, rng)
        captures.append({"image": name, "x_m": measured.x_m, "y_m": measured.y_m,
                         "yaw_deg": measured.yaw_deg})
        truth_placements.append({"image": name, "x_m": placement.x_m, "y_m": placement.y_m,
                                 "yaw_deg": placement.yaw_deg})
    _yaml_dump(folder / "camera_info.yaml", camera_info_document(camera))
    _yaml_dump(folder / "capture.yaml", {
        "description": "chessboard lying on flat ground in front of the robot at rest; one "
                       "image per placement (paper Sec. III-B)",
        "camera_info": "camera_info.yaml", "camera_frame": "zed_x_left_optical_frame",
        "base_frame": "base_link", "board": board.describe(),
        "placement": PLACEMENT_TEXT,
        "measurement": {"tool": "tape", "position_sigma_m": tape.position_sigma_m,
                        "yaw_sigma_deg": tape.yaw_sigma_deg},
        "captures": captures,
    })
    rpy = rpy_from_rotation(T_base_cam[:3, :3] @ OPTICAL_FROM_BODY)
    truth = {"T_base_cam": T_base_cam.tolist(), "height_m": float(T_base_cam[2, 3]),
             "roll_deg": float(np.degrees(rpy[0])), "pitch_deg": float(np.degrees(rpy[1])),
             "yaw_deg": float(np.degrees(rpy[2])),
             "mount": {"xyz_m": list(mount.xyz_m), "rpy_rad": list(mount.rpy_rad)},
             "scale": int(scale), "area_resolution_m": float(res),
             "board": board.describe(), "placements": truth_placements,
             "measured_placements": captures}
    if truth_dir is not None:
        write_calibration_truth(truth_dir, truth)
    return truth


def write_calibration_truth(truth_dir: Path, truth: dict[str, Any]) -> Path:
    """Write ``truth_dir/calibration/capture_truth.yaml`` (atomically); return its path."""
    target = Path(truth_dir) / TRUTH_FOLDER
    target.mkdir(parents=True, exist_ok=True)
    doc = {"what": "true extrinsics and board placements behind data/raw/calibration; "
                   "T_base_cam maps zed_x_left_optical_frame points into base_link", **truth}
    _yaml_dump(target / TRUTH_FILE, doc)
    return target / TRUTH_FILE
