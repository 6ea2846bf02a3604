"""A braided forest-trail network and the roots that cross it.

Trails are gently meandering paths in two rough families (about east–west and north–south), so
that they cross and a straight run of the robot spends about half its length on a trail. Roots
are Poisson along each trail's centreline, lying across the track (docs/simulator.md: 3–10 cm thick,
0.2–1 per metre travelled).
"""

from __future__ import annotations

import cv2
import numpy as np
import pandas as pd

from uavterrain.sim.world.objects import ObjectError, Raster, object_frame


def _chord_length(cx: float, cy: float, yaw: float, raster: Raster) -> float:
    """Length (m) of the straight line through ``(cx, cy)`` along ``yaw`` inside the raster."""
    x_min, y_min = raster.origin_xy_m
    x_max = x_min + (raster.shape[1] - 1) * raster.resolution_m
    y_max = y_min + (raster.shape[0] - 1) * raster.resolution_m
    lo, hi = -np.inf, np.inf
    for c, d, a, b in ((cx, np.cos(yaw), x_min, x_max), (cy, np.sin(yaw), y_min, y_max)):
        if abs(d) < 1e-12:
            if not a <= c <= b:
                return 0.0
            continue
        s0, s1 = sorted(((a - c) / d, (b - c) / d))
        lo, hi = max(lo, s0), min(hi, s1)
    return float(max(hi - lo, 0.0))


def draw_trails(raster: Raster, rng: np.random.Generator, coverage: float = 0.5,
                width_range_m: tuple[float, float] = (2.5, 4.5),
                ) -> tuple[pd.DataFrame, list[np.ndarray]]:
    """Trail rows (``kind='trail'``: centre, yaw, chord length, mean width) and their centrelines.

    The number of trails is set so that, ignoring crossings, they cover about ``coverage`` of the
    area. Centrelines are ``(N, 2)`` ENU points (m) extending past the raster edges; they meander
    by at most 0.5 m about the recorded straight chord.
    """
    if not 0 < coverage < 1:
        raise ObjectError(f"trail coverage must be in (0, 1), got {coverage}")
    x0, y0 = raster.origin_xy_m
    size = max(raster.shape) * raster.resolution_m
    centre = np.array([x0 + 0.5 * (raster.shape[1] - 1) * raster.resolution_m,
                       y0 + 0.5 * (raster.shape[0] - 1) * raster.resolution_m])
    mean_width = float(np.mean(width_range_m))
    n_trails = max(2, int(np.ceil(coverage * size / mean_width)))
    families = [n_trails // 2 + n_trails % 2, n_trails // 2]
    rows, lines = [], []
    s = np.arange(-0.8 * size, 0.8 * size, 0.2)
    for family, count in enumerate(families):
        for k in range(count):
            yaw = family * 0.5 * np.pi + rng.uniform(-0.4, 0.4)
            normal = np.array([-np.sin(yaw), np.cos(yaw)])
            offset = size * (-0.5 + (k + rng.uniform(0.2, 0.8)) / count)
            c = centre + offset * normal
            amplitude, wavelength = rng.uniform(0.2, 0.5), rng.uniform(8.0, 16.0)
            lateral = amplitude * np.sin(2 * np.pi * s / wavelength + rng.uniform(0, 2 * np.pi))
            direction = np.array([np.cos(yaw), np.sin(yaw)])
            lines.append(c + s[:, None] * direction + lateral[:, None] * normal)
            rows.append((c[0], c[1], _chord_length(c[0], c[1], yaw, raster),
                         rng.uniform(*width_range_m), yaw))
    x, y, length, width, yaw = (np.array(v) for v in zip(*rows))
    return object_frame("trail", x, y, length, width, np.zeros(len(x)), yaw), lines


def trail_distance_m(raster: Raster, lines: list[np.ndarray]) -> np.ndarray:
    """(H, W) float32 distance (m) from each cell to the nearest trail centreline."""
    canvas = np.full(raster.shape, 255, dtype=np.uint8)
    x0, y0 = raster.origin_xy_m
    for line in lines:
        # cv2 draws in (column, row) pixels; 4 fractional bits keep sub-cell accuracy
        pts = np.round(np.column_stack([(line[:, 0] - x0), (line[:, 1] - y0)])
                       / raster.resolution_m * 16).astype(np.int32)
        cv2.polylines(canvas, [pts], isClosed=False, color=0, thickness=1, shift=4)
    dist = cv2.distanceTransform(canvas, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    return (dist * raster.resolution_m).astype(np.float32)


def draw_roots(raster: Raster, trails: pd.DataFrame, lines: list[np.ndarray],
               rate_per_m: float, rng: np.random.Generator) -> pd.DataFrame:
    """Roots across the trails: Poisson at ``rate_per_m`` along each centreline inside the raster.

    Each root is 3–10 cm thick at its base, shows 40–70 % of its thickness above the ground,
    spans 0.6–1.2 trail widths (at most 4 m), bows by up to 12 % of its length (``bend_m``) and
    lies within ±20° of perpendicular to the trail.
    """
    if rate_per_m < 0:
        raise ObjectError(f"root rate must be >= 0 per m, got {rate_per_m}")
    parts = []
    for trail, line in zip(trails.itertuples(index=False), lines):
        seg = np.diff(line, axis=0)
        seg_len = np.hypot(seg[:, 0], seg[:, 1])
        mid = 0.5 * (line[1:] + line[:-1])
        inside = raster.inside(mid[:, 0], mid[:, 1])
        arc = np.concatenate([[0.0], np.cumsum(seg_len * inside)])
        n = rng.poisson(rate_per_m * arc[-1])
        at = rng.uniform(0.0, arc[-1], n)
        k = np.clip(np.searchsorted(arc, at, side="right") - 1, 0, len(seg) - 1)
        frac = ((at - arc[k]) / np.maximum(seg_len[k], 1e-9))[:, None]
        pos = line[k] + frac * seg[k]
        tangent_yaw = np.arctan2(seg[k, 1], seg[k, 0])
        yaw = tangent_yaw + 0.5 * np.pi + np.deg2rad(rng.uniform(-20, 20, n))
        lateral = trail.width_m * rng.uniform(-0.25, 0.25, n)
        x = pos[:, 0] - lateral * np.sin(tangent_yaw)
        y = pos[:, 1] + lateral * np.cos(tangent_yaw)
        thickness = rng.uniform(0.03, 0.10, n)
        length = np.minimum(trail.width_m * rng.uniform(0.6, 1.2, n), 4.0)
        roots = object_frame("root", x, y, length, thickness, thickness * rng.uniform(0.4, 0.7, n),
                             yaw)
        roots["bend_m"] = length * rng.uniform(-0.12, 0.12, n)
        parts.append(roots)
    if not parts:
        return object_frame("root", [], [], [], [], [], [])
    return pd.concat(parts, ignore_index=True)
