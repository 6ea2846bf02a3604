"""Where the sun is: the daylight of a recording follows from its clock and its place.

A session recorded at 08:53 local time in late August has a low sun in the east-south-east; one at
solar noon has it due south, 52° up. Relief shows in an image through that light (hillshade and
cast shadows), so the simulated sun stands where the real one stood for the recording's
timestamp and GNSS origin, not at a fixed angle.

Solar position from NOAA's "General Solar Position Calculations" (fractional-year series for the
declination and the equation of time, accurate to about 0.1° in the visible sky): ample for
shading, which varies as the cosine of the incidence angle. No refraction (it lifts the sun by
< 0.1° above 20° of elevation).
"""

from __future__ import annotations

import math
from datetime import UTC, datetime

import numpy as np

from uavterrain.sim.errors import SimError
from uavterrain.sim.render.renderer import Lighting

__all__ = ["MIN_DAYLIGHT_ELEVATION_DEG", "SolarError", "daylight", "sun_direction_enu"]

#: below this the "daylight" of the renderer (sun + uniform sky) no longer describes the scene
MIN_DAYLIGHT_ELEVATION_DEG = 10.0


class SolarError(SimError, ValueError):
    """A time and place where the sun cannot light a daylight recording."""


def sun_direction_enu(unix_s: float, latitude_deg: float, longitude_deg: float) -> np.ndarray:
    """(3,) unit vector towards the sun in the local ENU frame at a UTC time (Unix seconds).

    ``longitude_deg`` is east-positive. The hour angle comes from the true solar time (UTC, the
    equation of time, 4 min per degree of longitude).

    At solar noon the sun is due south of a northern site, ``90° − (φ − δ)`` up: on the June
    solstice (δ = 23.44°) at 47.32° N, 66.12°:

    >>> s = sun_direction_enu(1687348800.0, 47.3216, 0.0)   # 2023-06-21 12:00 UTC, Greenwich
    >>> round(float(np.degrees(np.arcsin(s[2]))), 1), bool(s[1] < 0 and abs(s[0]) < 0.01)
    (66.1, True)
    """
    when = datetime.fromtimestamp(float(unix_s), tz=UTC)
    leap = when.year % 4 == 0 and (when.year % 100 != 0 or when.year % 400 == 0)
    year_days = 366 if leap else 365
    hours = when.hour + when.minute / 60 + (when.second + when.microsecond / 1e6) / 3600
    gamma = 2 * math.pi / year_days * (when.timetuple().tm_yday - 1 + (hours - 12) / 24)
    equation_of_time_min = 229.18 * (0.000075 + 0.001868 * math.cos(gamma)
                                     - 0.032077 * math.sin(gamma)
                                     - 0.014615 * math.cos(2 * gamma)
                                     - 0.040849 * math.sin(2 * gamma))
    declination = (0.006918 - 0.399912 * math.cos(gamma) + 0.070257 * math.sin(gamma)
                   - 0.006758 * math.cos(2 * gamma) + 0.000907 * math.sin(2 * gamma)
                   - 0.002697 * math.cos(3 * gamma) + 0.00148 * math.sin(3 * gamma))
    solar_minutes = hours * 60 + equation_of_time_min + 4 * longitude_deg
    hour_angle = math.radians(solar_minutes / 4 - 180)
    lat = math.radians(latitude_deg)
    east = -math.cos(declination) * math.sin(hour_angle)
    north = (math.sin(declination) * math.cos(lat)
             - math.cos(declination) * math.cos(hour_angle) * math.sin(lat))
    up = (math.sin(declination) * math.sin(lat)
          + math.cos(declination) * math.cos(hour_angle) * math.cos(lat))
    return np.array([east, north, up])


def daylight(unix_s: float, latitude_deg: float, longitude_deg: float,
             base: Lighting | None = None) -> Lighting:
    """The renderer's :class:`Lighting` with the sun where it stands at that time and place.

    ``base`` supplies the irradiances and the sky colour (the renderer's defaults when None).
    Raises :class:`SolarError` when the sun is below :data:`MIN_DAYLIGHT_ELEVATION_DEG`.
    """
    s = sun_direction_enu(unix_s, latitude_deg, longitude_deg)
    elevation = math.degrees(math.asin(float(np.clip(s[2], -1.0, 1.0))))
    if elevation < MIN_DAYLIGHT_ELEVATION_DEG:
        when = datetime.fromtimestamp(float(unix_s), tz=UTC).isoformat()
        raise SolarError(f"the sun is {elevation:.1f}° up at {when} at "
                         f"({latitude_deg:.4f}, {longitude_deg:.4f}); a daylight recording needs "
                         f"at least {MIN_DAYLIGHT_ELEVATION_DEG}° (move sim.robot_start_unix_s)")
    azimuth = math.degrees(math.atan2(s[1], s[0]))
    base = Lighting() if base is None else base
    return Lighting(sun_elevation_deg=elevation, sun_azimuth_deg=azimuth,
                    sun_irradiance=base.sun_irradiance, sky_irradiance=base.sky_irradiance,
                    sky_radiance_rgb=base.sky_radiance_rgb)
