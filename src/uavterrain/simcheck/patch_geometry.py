"""Patch geometry against the simulator's truth: where each patch centre really lies.

For every view in ``data/patches/index.parquet`` the image point the pipeline cut the patch
around (``u_px, v_px``) is cast from the TRUE camera pose into the true height field; the distance
between that ground point and the POI it was meant to show is the patch-centre error. The
flat-ground assumption of the paper makes the ground camera's errors grow with distance on real
relief: these are findings to report as distributions, not tolerances.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from uavterrain.sim.record.capture import pose_at
from uavterrain.sim.record.truth import read_motion, read_truth, read_world
from uavterrain.sim.render.camera import mavic_3e, nadir_pose, zed_x_left
from uavterrain.sim.world.world import World

DISTANCE_BINS_M = ((0.0, 3.0), (3.0, 5.0), (5.0, 10.0))
STEP_M = 0.02


def cast_to_ground(origins: np.ndarray, directions: np.ndarray, world: World,
                   max_range_m: float = 40.0) -> np.ndarray:
    """(N, 2) ENU point where each ray ``o + s·d`` first meets ``world.height_m`` (NaN: never).

    A 2 cm march with linear refinement at the crossing; rays are handled in chunks.
    """
    d = directions / np.linalg.norm(directions, axis=1, keepdims=True)
    out = np.full((len(origins), 2), np.nan)
    steps = np.arange(0.0, max_range_m, STEP_M)
    for a in range(0, len(origins), 400):
        o, dd = origins[a:a + 400], d[a:a + 400]
        p = o[:, None, :] + steps[None, :, None] * dd[:, None, :]
        inside = world.contains(p[..., 0], p[..., 1])
        h = np.full(p.shape[:2], -np.inf)
        h[inside] = world.height_at(p[..., 0][inside], p[..., 1][inside])
        below = p[..., 2] <= h
        k = np.argmax(below, axis=1)
        ok = below[np.arange(len(k)), k] & (k > 0)
        i, kk = np.flatnonzero(ok), k[ok]
        f0, f1 = p[i, kk - 1, 2] - h[i, kk - 1], p[i, kk, 2] - h[i, kk]
        s = steps[kk - 1] + STEP_M * f0 / (f0 - f1)
        out[a + i] = (o[ok] + s[:, None] * dd[ok])[:, :2]
    return out


def _rays(K: np.ndarray, T_world_cam: np.ndarray, u: np.ndarray, v: np.ndarray):
    pixels = np.column_stack([u, v, np.ones(len(u))]) @ np.linalg.inv(K).T
    return T_world_cam[:, :3, 3], np.einsum("nij,nj->ni", T_world_cam[:, :3, :3], pixels)


def _summary(errors_m: np.ndarray) -> dict[str, float]:
    e = errors_m[np.isfinite(errors_m)]
    if len(e) == 0:
        return {"views": 0}
    return {"views": int(len(e)), "median_cm": round(float(np.median(e)) * 100, 2),
            "p95_cm": round(float(np.percentile(e, 95)) * 100, 2),
            "within_2cm": round(float(np.mean(e <= 0.02)), 4)}


def recorded_scale(raw_dir, session: str) -> int:
    """The simulator's image scale, read off the drone video's width (3840 / s)."""
    meta = yaml.safe_load((raw_dir / session / "drone" / "video.yaml").read_text(encoding="utf-8"))
    return int(round(3840 / int(meta["width"])))


def patch_geometry_report(root) -> list[dict]:
    """:func:`session_patch_errors` of every session in ``data/patches``."""
    root = Path(root)
    index = pd.read_parquet(root / "data" / "patches" / "index.parquet")
    pois = pd.read_parquet(root / "data" / "pois.parquet")
    truth_dir, raw_dir = root / "data" / "sim_truth", root / "data" / "raw"
    return [session_patch_errors(truth_dir, s, index, pois, recorded_scale(raw_dir, s))
            for s in sorted(index.session.unique())]


def session_patch_errors(truth_dir, session: str, index: pd.DataFrame, pois: pd.DataFrame,
                         scale: int) -> dict:
    """Distributions of one session's ground and drone patch-centre errors and GSD errors."""
    motion, world = read_motion(truth_dir, session), read_world(truth_dir, session)
    truth = read_truth(truth_dir, session)
    poi_xy = pois.set_index("poi_id").loc[:, ["x", "y"]]
    result: dict = {"session": session}
    ugv = index[(index.session == session) & (index.view == "ugv") & index.u_px.notna()]
    if len(ugv):
        T_base_cam = np.asarray(truth["ground_camera_extrinsics"]["T_base_cam"])
        o, d = _rays(zed_x_left(scale).K, pose_at(motion, ugv.t_frame.to_numpy()) @ T_base_cam,
                     ugv.u_px.to_numpy(), ugv.v_px.to_numpy())
        error = np.hypot(*(cast_to_ground(o, d, world) - poi_xy.loc[ugv.poi_id].to_numpy()).T)
        dist = ugv.distance_m.to_numpy()
        result["ugv"] = {f"{lo:g}-{hi:g} m": _summary(error[(dist > lo) & (dist <= hi)])
                         for lo, hi in DISTANCE_BINS_M}
    uav = index[(index.session == session) & (index.view == "uav")]
    if len(uav):
        flight = pd.read_parquet(truth_dir / session / "flight.parquet").iloc[uav.frame.to_numpy()]
        T = np.stack([nadir_pose((r.x_m, r.y_m, r.z_m), r.yaw_rad,
                                 (r.tilt_roll_rad, r.tilt_pitch_rad))
                      for r in flight.itertuples()])
        K = mavic_3e(scale).K
        o, d = _rays(K, T, uav.u_px.to_numpy(), uav.v_px.to_numpy())
        target = poi_xy.loc[uav.poi_id].to_numpy()
        error = np.hypot(*(cast_to_ground(o, d, world) - target).T)
        gsd_true = (o[:, 2] - world.height_at(target[:, 0], target[:, 1])) / K[0, 0]
        result["uav"] = {
            "corrected": _summary(error),
            # the paper's method shifts each patch centre by paper_shift_m from the corrected one
            "paper_shift_cm_median": round(float(np.nanmedian(uav.paper_shift_m)) * 100, 2),
            "gsd_error_pct_median": round(float(np.median(uav.gsd_m / gsd_true - 1)) * 100, 3),
            "gsd_paper_error_pct_median": round(float(np.median(uav.gsd_paper_m / gsd_true - 1))
                                                * 100, 3),
        }
    return result
