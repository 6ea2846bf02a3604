"""ENU <-> WGS84 against independent computations: pyproj's geodesic and closed-form ECEF."""

from __future__ import annotations

import numpy as np
import pytest
from pyproj import Geod

from uavterrain.core.geodesy import (
    EnuFrame,
    GeodesyError,
    GeodeticPoint,
    ecef_to_geodetic,
    enu_offset_origin,
    enu_to_geodetic,
    geodetic_to_ecef,
    geodetic_to_enu,
)
from uavterrain.sim.config import GeodeticOrigin

ORIGIN = GeodeticOrigin(47.3216, -71.1473, 670.0)
WGS84 = Geod(ellps="WGS84")
A_M, F = 6378137.0, 1 / 298.257223563


def closed_form_ecef(lat_deg: np.ndarray, lon_deg: np.ndarray, alt_m: np.ndarray) -> np.ndarray:
    """Textbook geodetic -> ECEF (prime-vertical radius), independent of PROJ."""
    lat, lon = np.radians(lat_deg), np.radians(lon_deg)
    e2 = F * (2 - F)
    n = A_M / np.sqrt(1 - e2 * np.sin(lat) ** 2)
    return np.stack([(n + alt_m) * np.cos(lat) * np.cos(lon),
                     (n + alt_m) * np.cos(lat) * np.sin(lon),
                     (n * (1 - e2) + alt_m) * np.sin(lat)], axis=-1)


def test_ecef_of_known_points() -> None:
    b_m = A_M * (1 - F)
    got = geodetic_to_ecef([0.0, 0.0, 90.0, 0.0], [0.0, 90.0, 0.0, 180.0], [0.0, 0.0, 0.0, 100.0])
    expected = [[A_M, 0, 0], [0, A_M, 0], [0, 0, b_m], [-(A_M + 100), 0, 0]]
    np.testing.assert_allclose(got, expected, atol=1e-6)
    lat, lon, alt = ORIGIN.latitude_deg, ORIGIN.longitude_deg, ORIGIN.altitude_m
    np.testing.assert_allclose(geodetic_to_ecef(lat, lon, alt), closed_form_ecef(lat, lon, alt),
                               atol=1e-6)
    back = ecef_to_geodetic(closed_form_ecef(lat, lon, alt))
    np.testing.assert_allclose([float(v) for v in back], [lat, lon, alt], atol=1e-9)


def radii_of_curvature_m(lat_deg: float) -> tuple[float, float]:
    """(meridian M, prime vertical N) radii of the WGS84 ellipsoid."""
    e2, s2 = F * (2 - F), np.sin(np.radians(lat_deg)) ** 2
    return A_M * (1 - e2) / (1 - e2 * s2) ** 1.5, A_M / np.sqrt(1 - e2 * s2)


@pytest.mark.parametrize("east_m, north_m, azimuth_deg", [(100.0, 0.0, 90.0), (0.0, 100.0, 0.0),
                                                          (-70.0, -70.0, -135.0)])
def test_enu_offsets_are_geodesic_distances_and_azimuths(east_m: float, north_m: float,
                                                         azimuth_deg: float) -> None:
    on_ellipsoid = (ORIGIN.latitude_deg, ORIGIN.longitude_deg, 0.0)  # Geod measures at h = 0
    lat, lon, alt = enu_to_geodetic([[east_m, north_m, 0.0]], on_ellipsoid)
    azimuth, _, distance = WGS84.inv(ORIGIN.longitude_deg, ORIGIN.latitude_deg, lon[0], lat[0])
    assert distance == pytest.approx(np.hypot(east_m, north_m), abs=1e-3)
    assert azimuth == pytest.approx(azimuth_deg, abs=1e-4)
    # a tangent-plane point rises above the curved ellipsoid by about d^2 / 2R
    assert alt[0] == pytest.approx(np.hypot(east_m, north_m) ** 2 / 2 / 6.37e6, rel=0.01)


@pytest.mark.parametrize("east_m, north_m", [(100.0, 0.0), (0.0, 100.0)])
def test_enu_metres_at_altitude_shrink_on_the_ellipsoid(east_m: float, north_m: float) -> None:
    # the ENU frame lies at the origin's height h: its metres map to R / (R + h) on the ellipsoid
    lat, lon, _ = enu_to_geodetic([[east_m, north_m, 0.0]], ORIGIN)
    _, _, distance = WGS84.inv(ORIGIN.longitude_deg, ORIGIN.latitude_deg, lon[0], lat[0])
    m, n = radii_of_curvature_m(ORIGIN.latitude_deg)
    radius = n if east_m else m
    assert distance == pytest.approx(100.0 * radius / (radius + ORIGIN.altitude_m), abs=1e-3)


def test_up_is_the_ellipsoid_normal() -> None:
    lat, lon, alt = enu_to_geodetic([[0.0, 0.0, 25.0]], ORIGIN)
    assert (lat[0], lon[0]) == pytest.approx((ORIGIN.latitude_deg, ORIGIN.longitude_deg), abs=1e-10)
    assert alt[0] == pytest.approx(ORIGIN.altitude_m + 25.0, abs=1e-6)


def test_round_trip_enu_geodetic_enu_below_a_micrometre() -> None:
    rng = np.random.default_rng(0)
    enu = rng.uniform([-2000, -2000, -50], [2000, 2000, 50], (10_000, 3))
    lat, lon, alt = enu_to_geodetic(enu, ORIGIN)
    assert lat.shape == (10_000,)
    assert np.abs(geodetic_to_enu(lat, lon, alt, ORIGIN) - enu).max() < 1e-6
    # and against the closed form: ECEF difference rotated into ENU by hand
    ecef = closed_form_ecef(lat, lon, alt) - closed_form_ecef(ORIGIN.latitude_deg,
                                                              ORIGIN.longitude_deg,
                                                              ORIGIN.altitude_m)
    la, lo = np.radians(ORIGIN.latitude_deg), np.radians(ORIGIN.longitude_deg)
    east = -np.sin(lo) * ecef[:, 0] + np.cos(lo) * ecef[:, 1]
    north = (-np.sin(la) * np.cos(lo) * ecef[:, 0] - np.sin(la) * np.sin(lo) * ecef[:, 1]
             + np.cos(la) * ecef[:, 2])
    np.testing.assert_allclose(np.stack([east, north], 1), enu[:, :2], atol=1e-6)


def test_origins_in_any_form_and_offset_sites() -> None:
    frame = EnuFrame((ORIGIN.latitude_deg, ORIGIN.longitude_deg, ORIGIN.altitude_m))
    assert frame.origin == GeodeticPoint(*ORIGIN.__dict__.values())
    site = enu_offset_origin(ORIGIN, 400.0, 0.0)
    assert site.altitude_m == ORIGIN.altitude_m
    azimuth, _, distance = WGS84.inv(ORIGIN.longitude_deg, ORIGIN.latitude_deg, site.longitude_deg,
                                     site.latitude_deg)
    _, n = radii_of_curvature_m(ORIGIN.latitude_deg)
    assert distance == pytest.approx(400.0 * n / (n + ORIGIN.altitude_m), abs=1e-3)
    assert azimuth == pytest.approx(90.0, abs=1e-4)
    # seen from the first site: 400 m east, on the ellipsoid-parallel surface d^2 / 2R below
    np.testing.assert_allclose(geodetic_to_enu(*site, ORIGIN), [400.0, 0.0, -400.0**2 / 2 / n],
                               atol=1e-3)
    # a point of the second site's frame is where the first frame says it is (up to curvature)
    p = geodetic_to_enu(*enu_to_geodetic([[10.0, 5.0, 0.0]], site), ORIGIN)[0]
    np.testing.assert_allclose(p[:2], [410.0, 5.0], atol=2e-3)


def test_bad_input_is_named() -> None:
    with pytest.raises(GeodesyError, match="origin"):
        enu_to_geodetic([[0, 0, 0]], (47.0, -71.0))
    with pytest.raises(GeodesyError, match="out of range"):
        enu_to_geodetic([[0, 0, 0]], (95.0, -71.0, 0.0))
    with pytest.raises(GeodesyError, match=r"\(\.\.\., 3\)"):
        enu_to_geodetic([[0, 0]], ORIGIN)
    with pytest.raises(GeodesyError, match="finite"):
        geodetic_to_enu([np.nan], [0.0], [0.0], ORIGIN)
