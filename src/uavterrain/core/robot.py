"""The robot as the pipeline knows it: ``params.yaml`` ``robot`` (one home for its geometry).

The sync, patches and labels stages read the same section: the roof marker the drone tracks, the
body the drone patches must not show, the length a label window spans, the IMU's place on the
deck. The simulator keeps its own vehicle (``uavterrain.sim``); a test checks that the two agree
for the simulated Warthog, and a lab with another robot edits only this section.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import cv2

from uavterrain.core import paths
from uavterrain.core.params import ParamsError, read_number, read_vector, require_keys

WHERE = "robot"


@dataclass(frozen=True)
class RoofMarker:
    """The ArUco marker lying flat on the robot's roof, as the drone sees it."""

    dictionary: str                 # a cv2.aruco predefined name (DICT_4X4_50), or a dictionary
                                    # file (OpenCV's format) relative to the project root
    id: int
    side_m: float                   # black square, border included
    height_m: float                 # marker plane above the ground with the robot at rest
    xy_m: tuple[float, float]       # marker centre in base_link
    yaw_rad: float                  # direction of the marker's top edge in base_link

    @classmethod
    def from_params(cls, section: Any, where: str = f"{WHERE}.marker") -> RoofMarker:
        m = require_keys(section, ("dictionary", "id", "side_m", "height_m", "xy_m", "yaw_deg"),
                         where)
        name = str(m["dictionary"])
        # a file's content is read (and checked) where markers are detected: uavterrain.sync
        if not (name.startswith("DICT_") and hasattr(cv2.aruco, name)) \
                and not paths.project_path(name).is_file():
            raise ParamsError(f"params {where}.dictionary: no ArUco dictionary {name!r}: neither "
                              f"a cv2.aruco predefined name nor a file "
                              f"({paths.project_path(name)})")
        return cls(str(m["dictionary"]),
                   read_number(m, "id", where, low=0, strict_low=False, integer=True),
                   read_number(m, "side_m", where), read_number(m, "height_m", where),
                   read_vector(m, "xy_m", where, 2),  # type: ignore[arg-type]
                   math.radians(read_number(m, "yaw_deg", where, low=None)))


@dataclass(frozen=True)
class RobotConfig:
    """``params.yaml`` ``robot``: lengths in metres in base_link (REP 103: x forward, y left)."""

    footprint_m: tuple[float, float]            # body length (x) and width (y) seen from above
    imu_position_m: tuple[float, float, float]  # the IMU's origin in base_link
    marker: RoofMarker

    @property
    def length_m(self) -> float:
        """Front to back: the ground a label window spans beyond the POI."""
        return self.footprint_m[0]

    @classmethod
    def from_params(cls, section: Any) -> RobotConfig:
        """
        >>> robot = RobotConfig.from_params({"footprint_m": [1.52, 1.38],
        ...     "imu_position_m": [0.3, 0.0, 0.55], "marker": {"dictionary": "DICT_4X4_50",
        ...     "id": 0, "side_m": 0.35, "height_m": 0.83, "xy_m": [0, 0], "yaw_deg": 0}})
        >>> robot.length_m, robot.marker.side_m
        (1.52, 0.35)
        """
        r = require_keys(section, ("footprint_m", "imu_position_m", "marker"), WHERE)
        footprint = read_vector(r, "footprint_m", WHERE, 2)
        if min(footprint) <= 0:
            raise ParamsError(f"params {WHERE}.footprint_m must be positive, got {footprint}")
        return cls(footprint, read_vector(r, "imu_position_m", WHERE, 3),  # type: ignore[arg-type]
                   RoofMarker.from_params(r["marker"]))
