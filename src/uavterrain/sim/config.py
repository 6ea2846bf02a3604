"""The simulator's parameters (``params.yaml`` section ``sim``), validated before any work starts.

Every check names the offending key, so a typo in a profile fails in milliseconds rather than
after minutes of rendering.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from typing import TYPE_CHECKING, Any

from uavterrain.core.params import read_number, read_value
from uavterrain.sim.errors import SimError

if TYPE_CHECKING:
    from uavterrain.sim.record.robots import RobotRecording

FOREST_SITES = ("quarry", "trails", "mossy", "gravel", "vegetation")
#: terrain label of each forest site's session (the rows of Table I)
TERRAIN_OF_SITE = {site: site for site in FOREST_SITES}
#: the largest raster a site may have (cells per layer); ~8 layers of 4 bytes each
MAX_WORLD_CELLS = 200_000_000


class SimConfigError(SimError, ValueError):
    """A ``sim`` parameter is missing, of the wrong type, or physically impossible."""


# the one params reader of the package, raising this section's error
_get = partial(read_value, error=SimConfigError)
_number = partial(read_number, low=None, error=SimConfigError)


@dataclass(frozen=True)
class WorldConfig:
    size_m: float          # side of a forest site's square area
    resolution_m: float    # raster cell
    relief: bool = True    # False: the cameras film the honesty-control world (no relief)

    @classmethod
    def from_params(cls, p: dict[str, Any], path: str = "sim.world") -> WorldConfig:
        size = _number(p, "size_m", path, low=4.0, high=2000.0, strict_low=False)
        res = _number(p, "resolution_m", path, low=0.0, high=0.05)
        cells = (size / res) ** 2
        if cells > MAX_WORLD_CELLS:
            raise SimConfigError(
                f"params {path}: size_m={size} at resolution_m={res} gives {cells:.3g} cells per "
                f"layer (limit {MAX_WORLD_CELLS:.3g}); coarsen the raster or shrink the site"
            )
        relief = p.get("relief", True)
        if not isinstance(relief, bool):
            raise SimConfigError(f"params {path}.relief: expected true or false, got {relief!r}")
        return cls(size, res, relief)


@dataclass(frozen=True)
class DriveConfig:
    speed_mps: float              # commanded forward speed on straight runs
    straight_s: float             # straight driving per site
    idle_start_s: float           # at rest before the first motion (the drone already records)
    idle_end_s: float             # at rest after the last run
    turn_rate_radps: float        # spot-turn yaw rate between runs
    accel_mps2: float             # acceleration / braking at the ends of a run
    corrections_per_min: float    # supervisor course corrections during straight runs
    margin_m: float               # runs stay this far inside the site's edge

    @classmethod
    def from_params(cls, p: dict[str, Any], path: str = "sim.drive") -> DriveConfig:
        return cls(
            speed_mps=_number(p, "speed_mps", path, low=0.0, high=5.0),
            straight_s=_number(p, "straight_s", path, low=0.0, high=36000.0),
            idle_start_s=_number(p, "idle_start_s", path, low=0.0, strict_low=False),
            idle_end_s=_number(p, "idle_end_s", path, low=0.0, strict_low=False),
            turn_rate_radps=_number(p, "turn_rate_radps", path, low=0.0, high=3.0),
            accel_mps2=_number(p, "accel_mps2", path, low=0.0, high=5.0),
            corrections_per_min=_number(p, "corrections_per_min", path, low=0.0, strict_low=False),
            margin_m=_number(p, "margin_m", path, low=0.0, strict_low=False),
        )


@dataclass(frozen=True)
class GeodeticOrigin:
    latitude_deg: float
    longitude_deg: float
    altitude_m: float

    @classmethod
    def from_params(cls, p: dict[str, Any], path: str = "sim.site_origin") -> GeodeticOrigin:
        return cls(_number(p, "latitude_deg", path, low=-90.0, high=90.0, strict_low=False),
                   _number(p, "longitude_deg", path, low=-180.0, high=180.0, strict_low=False),
                   _number(p, "altitude_m", path, low=-500.0, high=9000.0, strict_low=False))


@dataclass(frozen=True)
class CameraRates:
    ground_rate_hz: float          # ZED X frames written to the bag
    jpeg_quality: int              # of the ZED X CompressedImage frames
    drone_fps: float               # of the drone's video
    drone_altitude_m: float        # hover height above the robot's ground
    drone_clock_offset_max_s: float  # |t_robot - t_drone| is drawn up to this

    @classmethod
    def from_params(cls, ground: dict[str, Any], drone: dict[str, Any]) -> CameraRates:
        quality = _get(ground, "jpeg_quality", "sim.ground_camera")
        if isinstance(quality, bool) or not isinstance(quality, int) or not 10 <= quality <= 100:
            raise SimConfigError(f"params sim.ground_camera.jpeg_quality must be an integer in "
                                 f"10..100, got {quality!r}")
        return cls(
            ground_rate_hz=_number(ground, "rate_hz", "sim.ground_camera", low=0.0, high=60.0),
            jpeg_quality=quality,
            drone_fps=_number(drone, "fps", "sim.drone", low=0.0, high=60.0),
            drone_altitude_m=_number(drone, "altitude_m", "sim.drone", low=2.0, high=120.0),
            drone_clock_offset_max_s=_number(drone, "clock_offset_max_s", "sim.drone", low=0.0,
                                             strict_low=False),
        )


@dataclass(frozen=True)
class SimConfig:
    seed: int
    scale: int                    # image resolutions divided by this (docs/simulator.md "Scale")
    sites: tuple[str, ...]        # forest sites to record, one session each
    world: WorldConfig
    drive: DriveConfig
    site_origin: GeodeticOrigin   # WGS84 origin of the first site; the others lie east of it
    site_spacing_m: float         # distance between consecutive sites' origins (east)
    robot_start_unix_s: float     # robot clock at the start of the first session
    campus_size_m: tuple[float, float]
    campus_resolution_m: float
    campus_survey_altitude_m: float
    cameras: CameraRates
    recorder: RobotRecording      # whose bag is written (topics, format, IMU mount, cameras)

    @classmethod
    def from_params(cls, p: dict[str, Any]) -> SimConfig:
        if not isinstance(p, dict):
            raise SimConfigError(f"params sim must be a mapping, got {type(p).__name__}")
        seed = _get(p, "seed", "sim")
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise SimConfigError(f"params sim.seed must be a non-negative integer, got {seed!r}")
        scale = _get(p, "scale", "sim")
        if isinstance(scale, bool) or not isinstance(scale, int) or not 1 <= scale <= 32:
            raise SimConfigError(f"params sim.scale must be an integer in 1..32, got {scale!r}")
        sites = _get(p, "sites", "sim")
        if not isinstance(sites, list) or not sites:
            raise SimConfigError(f"params sim.sites must be a non-empty list, got {sites!r}")
        unknown = [s for s in sites if s not in FOREST_SITES]
        if unknown:
            raise SimConfigError(f"params sim.sites: unknown site(s) {unknown}; "
                                 f"known: {list(FOREST_SITES)}")
        if len(set(sites)) != len(sites):
            raise SimConfigError(f"params sim.sites lists a site twice: {sites}")
        campus = _get(p, "campus", "sim")
        campus_size = _get(campus, "size_m", "sim.campus")
        if (not isinstance(campus_size, list) or len(campus_size) != 2
                or not all(isinstance(v, (int, float)) and v >= 10 for v in campus_size)):
            raise SimConfigError(f"params sim.campus.size_m must be [east_m, north_m] >= 10, "
                                 f"got {campus_size!r}")
        campus_res = _number(campus, "resolution_m", "sim.campus", low=0.0, high=0.1)
        if campus_size[0] * campus_size[1] / campus_res**2 > MAX_WORLD_CELLS:
            raise SimConfigError("params sim.campus: size_m / resolution_m gives too many cells")
        return cls(
            seed=seed, scale=scale, sites=tuple(sites),
            world=WorldConfig.from_params(_get(p, "world", "sim")),
            drive=DriveConfig.from_params(_get(p, "drive", "sim")),
            site_origin=GeodeticOrigin.from_params(_get(p, "site_origin", "sim")),
            site_spacing_m=_number(p, "site_spacing_m", "sim", low=0.0),
            robot_start_unix_s=_number(p, "robot_start_unix_s", "sim", low=0.0),
            campus_size_m=(float(campus_size[0]), float(campus_size[1])),
            campus_resolution_m=campus_res,
            campus_survey_altitude_m=_number(campus, "survey_altitude_m", "sim.campus", low=5.0,
                                             high=120.0),
            cameras=CameraRates.from_params(_get(p, "ground_camera", "sim"),
                                            _get(p, "drone", "sim")),
            recorder=_recorder(_get(p, "recorder", "sim")),
        )


def _recorder(p: Any) -> RobotRecording:
    # uavterrain.sim.record imports this module (through the world): import it when called
    from uavterrain.sim.record.robots import RobotPresetError, recording_from_params
    try:
        return recording_from_params(p)
    except RobotPresetError as err:
        raise SimConfigError(str(err)) from err
