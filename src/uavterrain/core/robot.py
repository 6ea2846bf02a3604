"""The robot as the pipeline knows it: ``params.yaml`` ``robot`` (one home for its geometry).

The sync, patches and labels stages read the same section: the roof marker the drone tracks, the
body the drone patches must not show, the length a label window spans, the IMU's place on the
deck. The simulator keeps its own vehicle (``uavterrain.sim``); a test checks that the two agree
for the simulated Warthog, and a lab with another robot edits only this section.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import cv2

from uavterrain.core.params import ParamsError, read_number, require_keys

WHERE = "robot"


def _vector(section: Mapping[str, Any], key: str, size: int, where: str) -> tuple[float, ...]:
    value = section[key]
    if (not isinstance(value, (list, tuple)) or len(value) != size
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)):
        raise ParamsError(f"params {where}.{key} must be {size} numbers, got {value!r}")
    return tuple(float(v) for v in value)


@dataclass(frozen=True)
class RoofMarker:
    """The ArUco marker lying flat on the robot's roof, as the drone sees it."""

    dictionary: str                 # a cv2.aruco predefined dictionary name, e.g. DICT_4X4_50
    id: int
    side_m: float                   # black square, border included
    height_m: float                 # marker plane above the ground with the robot at rest
    xy_m: tuple[float, float]       # marker centre in base_link
    yaw_rad: float                  # direction of the marker's top edge in base_link

    @classmethod
    def from_params(cls, section: Any, where: str = f"{WHERE}.marker") -> RoofMarker:
        m = require_keys(section, ("dictionary", "id", "side_m", "height_m", "xy_m", "yaw_deg"),
                         where)
        if not hasattr(cv2.aruco, str(m["dictionary"])):
            raise ParamsError(f"params {where}.dictionary: no ArUco dictionary "
                              f"{m['dictionary']!r}")
        return cls(str(m["dictionary"]),
                   read_number(m, "id", where, low=0, strict_low=False, integer=True),
                   read_number(m, "side_m", where), read_number(m, "height_m", where),
                   _vector(m, "xy_m", 2, where),  # type: ignore[arg-type]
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
        footprint = _vector(r, "footprint_m", 2, WHERE)
        if min(footprint) <= 0:
            raise ParamsError(f"params {WHERE}.footprint_m must be positive, got {footprint}")
        return cls(footprint, _vector(r, "imu_position_m", 3, WHERE),  # type: ignore[arg-type]
                   RoofMarker.from_params(r["marker"]))
