"""The ground footprint of one camera pixel (kornia-style verb_noun functions).

A pinhole camera sits ``height_m`` above flat ground; ``distance_m`` is the horizontal distance
from the point straight below the camera to the ground point a pixel sees. The ray to that point
is depressed below the horizon by ``θ = atan(h / d)``; with the optical axis depressed by the
camera's pitch ``p`` (positive down), the pixel's row lies ``φ = θ - p`` off the axis, at image
row ``v = f·tan(φ)`` below the principal point. Pixel centres are at integer rows (OpenCV), so
the pixel covers rows ``v ± 0.5``.

- :func:`pinhole_ground_footprint_m`: the along-ground (radial, the image's vertical direction)
  length of that pixel, exact; to first order ``(d² + h²)·cos²φ / (f·h)``.
- :func:`pinhole_lateral_footprint_m`: its across-ground (lateral) width in the centre column.
- :func:`ifov_ground_footprint_m`: the paper's constant-IFOV approximation ``IFOV·(d² + h²)/h``
  (Sec. IV-B), the first-order pinhole footprint with ``φ = 0`` and ``IFOV = 1/f``.
- :func:`nadir_gsd_m`: the ground sampling distance of a nadir camera, ``altitude / f``.

All are vectorised over ``distance_m`` (an array in gives an array of the same shape out, a
scalar gives a float); lengths in metres, angles in radians, focal lengths in pixels.
"""

from __future__ import annotations

import numpy as np

from uavterrain.core.errors import CoreError

FloatOrArray = float | np.ndarray


class FootprintError(CoreError, ValueError):
    """A footprint input is out of range: height or focal length not > 0, a negative or
    non-finite distance, a pitch outside [-π/2, π/2], or a ground point behind the camera."""


def _positive(value: float, name: str) -> float:
    value = float(value)
    if not (np.isfinite(value) and value > 0):
        raise FootprintError(f"{name} must be finite and > 0, got {value}")
    return value


def _distances(distance_m: FloatOrArray) -> np.ndarray:
    d = np.asarray(distance_m, dtype=np.float64)
    if not np.all(np.isfinite(d)) or np.any(d < 0):
        raise FootprintError(f"distance_m must be finite and >= 0, got {distance_m}")
    return d


def _out(values: np.ndarray, like: FloatOrArray) -> FloatOrArray:
    return float(values) if np.ndim(like) == 0 else values


def _off_axis_rad(d: np.ndarray, h: float, pitch_rad: float | None) -> tuple[np.ndarray, float]:
    """(θ, p): the rays' depressions below the horizon and the optical axis's, radians."""
    theta = np.arctan2(h, d)
    if pitch_rad is None:
        return theta, theta
    p = float(pitch_rad)
    if not (np.isfinite(p) and -np.pi / 2 <= p <= np.pi / 2):
        raise FootprintError(f"pitch_rad must lie in [-π/2, π/2], got {pitch_rad}")
    if np.any(np.abs(theta - p) >= np.pi / 2):
        raise FootprintError(f"a ground point at distance_m = {d} is not in front of a camera "
                             f"pitched {p} rad down")
    return theta, p


def pinhole_ground_footprint_m(distance_m: FloatOrArray, height_m: float, focal_px: float,
                               pitch_rad: float | None = None) -> FloatOrArray:
    """Along-ground length (m) of the pixel whose centre ray meets flat ground at ``distance_m``.

    ``distance_m``: horizontal distance(s) d >= 0 (m), any shape; ``height_m``: the camera
    centre's height h > 0 above the ground (m); ``focal_px``: focal length f > 0 (px);
    ``pitch_rad``: the optical axis's depression below the horizon (positive down, in
    [-π/2, π/2]); ``None`` (default) points the axis at the ground point itself, so φ = 0.

    Exact geometry: the pixel's rows ``v ± 0.5`` (``v = f·tan φ``) are depressed by
    ``θ∓ = p + atan((f·tan φ ∓ 0.5) / f)`` and meet the ground at ``h·cot θ∓``, so the
    footprint is ``h·(cot θ- - cot θ+)``. To first order in the pixel's angular height
    ``Δθ ≈ cos²φ / f`` it is ``(d² + h²)·cos²φ / (f·h)``: ``(d² + h²) / (f·h)`` with the axis on
    the point (the paper's IFOV form), ``d² / (f·h)`` for a level camera (φ = θ). Where the
    pixel's upper edge reaches the horizon (θ- <= 0) the footprint is ``inf``.

    >>> round(pinhole_ground_footprint_m(1.0, 0.80, 876.0) * 1e3, 3)  # mm
    2.34
    >>> pinhole_ground_footprint_m(np.array([1.0, 10.0]), 0.80, 185.4, pitch_rad=0.0).round(4)
    array([0.0067, 0.675 ])
    >>> bool(np.isclose(pinhole_ground_footprint_m(0.0, 10.0, 2732.0), nadir_gsd_m(10.0, 2732.0)))
    True
    """
    h, f = _positive(height_m, "height_m"), _positive(focal_px, "focal_px")
    d = _distances(distance_m)
    theta, p = _off_axis_rad(d, h, pitch_rad)
    v = f * np.tan(theta - p)
    far = p + np.arctan((v - 0.5) / f)    # upper edge of the pixel: depressed less, farther
    near = p + np.arctan((v + 0.5) / f)
    with np.errstate(divide="ignore"):
        length = np.where(far > 0, h * (1.0 / np.tan(np.where(far > 0, far, 1.0))
                                        - 1.0 / np.tan(near)), np.inf)
    return _out(length, distance_m)


def pinhole_lateral_footprint_m(distance_m: FloatOrArray, height_m: float, focal_px: float,
                                pitch_rad: float | None = None) -> FloatOrArray:
    """Across-ground width (m) of the centre-column pixel whose ray meets the ground at
    ``distance_m`` (arguments as :func:`pinhole_ground_footprint_m`).

    A pixel column is ``z / f`` wide at optical depth ``z = sqrt(h² + d²)·cos φ``, and the
    lateral ground direction is parallel to the image rows in the centre column (no roll), so
    the width is ``sqrt(h² + d²)·cos φ / f`` exactly: ``sqrt(h² + d²) / f`` with the axis on the
    point, ``d / f`` for a level camera. It grows with the slant range, not with ``range² / h``
    as the along-ground footprint does: the ratio along / lateral is about ``1 / sin θ``.

    >>> round(pinhole_lateral_footprint_m(10.0, 0.80, 185.4) * 1e3, 2)  # mm
    54.11
    """
    h, f = _positive(height_m, "height_m"), _positive(focal_px, "focal_px")
    d = _distances(distance_m)
    theta, p = _off_axis_rad(d, h, pitch_rad)
    return _out(np.hypot(h, d) * np.cos(theta - p) / f, distance_m)


def ifov_ground_footprint_m(distance_m: FloatOrArray, height_m: float,
                            ifov_rad: float) -> FloatOrArray:
    """The paper's constant-IFOV ground footprint (m): ``IFOV·(d² + h²) / h`` (Sec. IV-B).

    ``distance_m``: horizontal distance(s) d >= 0 (m), any shape; ``height_m``: camera height
    h > 0 (m); ``ifov_rad``: the angle one pixel subtends (rad), ``1 / f`` of a pinhole.

    >>> ifov_ground_footprint_m(np.array([1.0, 10.0]), 0.80, 1.141e-3).round(5)
    array([0.00234, 0.14354])
    """
    h, ifov = _positive(height_m, "height_m"), _positive(ifov_rad, "ifov_rad")
    d = _distances(distance_m)
    return _out(ifov * (d * d + h * h) / h, distance_m)


def nadir_gsd_m(altitude_m: FloatOrArray, focal_px: float) -> FloatOrArray:
    """Ground sampling distance (m/px) of a nadir pinhole at ``altitude_m`` (m, > 0, any shape)
    above flat ground: ``altitude / f`` for a focal length ``focal_px`` (px).

    >>> round(nadir_gsd_m(10.0, 2732.0) * 1e3, 2)  # the Mavic 3E at 10 m, mm
    3.66
    """
    f = _positive(focal_px, "focal_px")
    a = np.asarray(altitude_m, dtype=np.float64)
    if not np.all(np.isfinite(a)) or np.any(a <= 0):
        raise FootprintError(f"altitude_m must be finite and > 0, got {altitude_m}")
    return _out(a / f, altitude_m)
