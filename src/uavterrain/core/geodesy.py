"""Local ENU <-> WGS84 geodetic coordinates, exact through ECEF (no flat-earth approximation).

A site's local frame is East-North-Up with its origin at a WGS84 point (latitude, longitude in
degrees, height in metres above the ellipsoid, as ``sensor_msgs/NavSatFix`` reports it). Geodetic
and geocentric (ECEF) coordinates convert with PROJ (EPSG:4979 <-> EPSG:4978); ECEF and ENU differ
by the translation to the origin and the standard rotation::

    e = -sin(lon)          x + cos(lon)          y
    n = -sin(lat) cos(lon) x - sin(lat) sin(lon) y + cos(lat) z
    u =  cos(lat) cos(lon) x + cos(lat) sin(lon) y + sin(lat) z

so a point far from the origin keeps its curvature drop (about 8 cm at 1 km) instead of being
flattened. Used by the simulator's recorder and by the ingest stage alike, so it knows nothing of
``uavterrain.sim``: an origin is any ``(lat_deg, lon_deg, alt_m)`` triple or any object with
``latitude_deg``, ``longitude_deg`` and ``altitude_m`` attributes.

>>> origin = (47.3216, -71.1473, 670.0)
>>> lat, lon, alt = enu_to_geodetic([[100.0, 0.0, 0.0]], origin)
>>> round(float(lon[0]) - origin[1], 6), round(float(alt[0]) - origin[2], 4)
(0.001323, 0.0008)
>>> geodetic_to_enu(lat, lon, alt, origin).round(6).tolist()
[[100.0, 0.0, 0.0]]
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike
from pyproj import Transformer
from pyproj.exceptions import ProjError

from uavterrain.core.errors import CoreError

#: WGS84 3-D geographic (lon/lat order with always_xy) and geocentric ECEF
GEODETIC_CRS = "EPSG:4979"
ECEF_CRS = "EPSG:4978"


class GeodesyError(CoreError, ValueError):
    """An origin or a coordinate is malformed, out of range, or PROJ cannot convert it."""


class GeodeticPoint(NamedTuple):
    """A WGS84 point; attribute names match ``uavterrain.sim.config.GeodeticOrigin``."""

    latitude_deg: float
    longitude_deg: float
    altitude_m: float  # above the WGS84 ellipsoid


def as_geodetic_point(origin: Any) -> GeodeticPoint:
    """Normalise an origin given as a triple or as an object with the three attributes.

    >>> as_geodetic_point((47.0, -71.0, 600))
    GeodeticPoint(latitude_deg=47.0, longitude_deg=-71.0, altitude_m=600.0)
    """
    try:
        if all(hasattr(origin, a) for a in GeodeticPoint._fields):
            values = [getattr(origin, a) for a in GeodeticPoint._fields]
        else:
            values = list(origin)
        lat, lon, alt = (float(v) for v in values)
    except (TypeError, ValueError) as err:
        raise GeodesyError(
            f"origin must be (lat_deg, lon_deg, alt_m) or have latitude_deg/longitude_deg/"
            f"altitude_m, got {origin!r}") from err
    if not (np.isfinite([lat, lon, alt]).all() and -90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise GeodesyError(f"origin out of range: lat {lat} deg, lon {lon} deg, alt {alt} m")
    return GeodeticPoint(lat, lon, alt)


def _forward() -> Transformer:
    return Transformer.from_crs(GEODETIC_CRS, ECEF_CRS, always_xy=True)


def _inverse() -> Transformer:
    return Transformer.from_crs(ECEF_CRS, GEODETIC_CRS, always_xy=True)


def _transform(transformer: Transformer, a: np.ndarray, b: np.ndarray,
               c: np.ndarray) -> np.ndarray:
    try:
        out = np.stack(transformer.transform(a, b, c, errcheck=True), axis=-1)
    except ProjError as err:
        raise GeodesyError(f"PROJ could not convert ({transformer.description}): {err}") from err
    if not np.isfinite(out).all():
        raise GeodesyError(f"PROJ returned non-finite coordinates ({transformer.description})")
    return out


def _geodetic_arrays(lat_deg: ArrayLike, lon_deg: ArrayLike,
                     alt_m: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    lat, lon, alt = np.broadcast_arrays(*(np.asarray(v, dtype=np.float64)
                                          for v in (lat_deg, lon_deg, alt_m)))
    if not (np.isfinite(lat).all() and np.isfinite(lon).all() and np.isfinite(alt).all()):
        raise GeodesyError("latitude, longitude and altitude must be finite")
    if np.any(np.abs(lat) > 90.0):
        raise GeodesyError(f"latitude outside [-90, 90] deg: {lat[np.abs(lat) > 90.0][:3]}")
    return lat, lon, alt


def geodetic_to_ecef(lat_deg: ArrayLike, lon_deg: ArrayLike, alt_m: ArrayLike) -> np.ndarray:
    """WGS84 geodetic (deg, deg, m above the ellipsoid) -> ECEF, ``(..., 3)`` metres.

    >>> geodetic_to_ecef(0.0, 0.0, 0.0).round(6).tolist()  # on the equator: the semi-major axis
    [6378137.0, 0.0, 0.0]
    """
    lat, lon, alt = _geodetic_arrays(lat_deg, lon_deg, alt_m)
    return _transform(_forward(), lon, lat, alt)


def ecef_to_geodetic(ecef_m: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ECEF ``(..., 3)`` metres -> ``(lat_deg, lon_deg, alt_m)``, each of shape ``(...)``."""
    xyz = _points(ecef_m, "ecef_m")
    lon, lat, alt = np.moveaxis(_transform(_inverse(), xyz[..., 0], xyz[..., 1], xyz[..., 2]),
                                -1, 0)
    return lat, lon, alt


def _points(values: ArrayLike, name: str) -> np.ndarray:
    xyz = np.asarray(values, dtype=np.float64)
    if xyz.ndim == 0 or xyz.shape[-1] != 3:
        raise GeodesyError(f"{name} must have shape (..., 3), got {xyz.shape}")
    if not np.isfinite(xyz).all():
        raise GeodesyError(f"{name} holds non-finite values")
    return xyz


def enu_rotation(origin: Any) -> np.ndarray:
    """The ``(3, 3)`` rotation taking ECEF vectors to ENU at ``origin`` (rows: e, n, u).

    >>> (enu_rotation((0.0, 0.0, 0.0)).round(12) + 0.0).tolist()  # lat 0, lon 0: e=y, n=z, u=x
    [[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]
    """
    o = as_geodetic_point(origin)
    lat, lon = np.radians(o.latitude_deg), np.radians(o.longitude_deg)
    sl, cl, sp, cp = np.sin(lon), np.cos(lon), np.sin(lat), np.cos(lat)
    return np.array([[-sl, cl, 0.0],
                     [-sp * cl, -sp * sl, cp],
                     [cp * cl, cp * sl, sp]])


class EnuFrame:
    """A local ENU frame at one origin; holds its PROJ transformers for repeated conversions."""

    def __init__(self, origin: Any) -> None:
        self.origin = as_geodetic_point(origin)
        self._forward = _forward()
        self._inverse = _inverse()
        self._rotation = enu_rotation(self.origin)
        o = self.origin
        self._origin_ecef = _transform(self._forward, np.asarray(o.longitude_deg),
                                       np.asarray(o.latitude_deg), np.asarray(o.altitude_m))

    def to_geodetic(self, enu_m: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """ENU ``(..., 3)`` m -> ``(lat_deg, lon_deg, alt_m)``, each ``(...)``."""
        ecef = self._origin_ecef + _points(enu_m, "enu_m") @ self._rotation
        lon, lat, alt = np.moveaxis(
            _transform(self._inverse, ecef[..., 0], ecef[..., 1], ecef[..., 2]), -1, 0)
        return lat, lon, alt

    def from_geodetic(self, lat_deg: ArrayLike, lon_deg: ArrayLike,
                      alt_m: ArrayLike) -> np.ndarray:
        """``(lat_deg, lon_deg, alt_m)`` -> ENU ``(..., 3)`` m."""
        lat, lon, alt = _geodetic_arrays(lat_deg, lon_deg, alt_m)
        ecef = _transform(self._forward, lon, lat, alt)
        # subtract before rotating: the difference is small and exact where the ECEF values are not
        return (ecef - self._origin_ecef) @ self._rotation.T


def enu_to_geodetic(enu_m: ArrayLike, origin: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Local ENU points ``(N, 3)`` metres -> ``(lat_deg, lon_deg, alt_m)``, each ``(N,)``.

    >>> lat, lon, alt = enu_to_geodetic([0.0, 0.0, 10.0], (47.0, -71.0, 600.0))
    >>> round(float(lat), 9), round(float(lon), 9), round(float(alt), 6)
    (47.0, -71.0, 610.0)
    """
    return EnuFrame(origin).to_geodetic(enu_m)


def geodetic_to_enu(lat_deg: ArrayLike, lon_deg: ArrayLike, alt_m: ArrayLike,
                    origin: Any) -> np.ndarray:
    """WGS84 points (deg, deg, m above the ellipsoid) -> local ENU ``(N, 3)`` metres."""
    return EnuFrame(origin).from_geodetic(lat_deg, lon_deg, alt_m)


def enu_offset_origin(origin: Any, east_m: float, north_m: float) -> GeodeticPoint:
    """The origin of a site that lies ``east_m``, ``north_m`` away in ``origin``'s ENU frame.

    The new origin sits under the tangent-plane point ``(east_m, north_m, 0)``, at the same
    height above the ellipsoid as ``origin`` (sites of one campaign share a nominal altitude;
    following the tangent plane would lift a site 1.6 km away by 0.2 m).

    >>> o = enu_offset_origin((47.3216, -71.1473, 670.0), 400.0, 0.0)
    >>> round(o.latitude_deg, 6), round(o.longitude_deg, 6), o.altitude_m
    (47.3216, -71.142009, 670.0)
    """
    o = as_geodetic_point(origin)
    lat, lon, _ = EnuFrame(o).to_geodetic([float(east_m), float(north_m), 0.0])
    return GeodeticPoint(float(lat), float(lon), o.altitude_m)
