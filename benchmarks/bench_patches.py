"""Benchmark: patch extraction per view against a bare ``cv2.warpPerspective`` of the same frames.

Renders, with the simulator, a straight run over a flat textured world at the default scale
(ground frames 480 × 300, drone frames 960 × 540, the robot and its marker in view), then times,
medians over --repeat runs, per view:

- extraction: everything the stage does per frame once the frame is decoded: pose, homographies,
  view selection, in-view / body tests, supersampled warps, masks, quality fields; for the drone
  also the marker's detection, edge refinement and pattern alignment;
- bare: one ``cv2.warpPerspective`` (bilinear) per patch the extraction kept, at the same patch
  size, with the same homographies (computed beforehand, untimed).

Prints frames/s and patches/s of both and the ratio extraction time / bare time (the overhead).

    .venv/bin/python benchmarks/bench_patches.py [--repeat 3] [--frames 12]
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import cv2
import numpy as np
import pandas as pd
from scipy import ndimage

from uavterrain.core.params import load_params
from uavterrain.dataset.patches import PatchesConfig, patch_to_world, world_to_robot
from uavterrain.dataset.uav import drone_ground_map, locate_marker
from uavterrain.dataset.uav import frame_views as uav_views
from uavterrain.dataset.ugv import GroundCamera, RobotPose, ground_camera_transform, ground_to_image
from uavterrain.dataset.ugv import frame_views as ugv_views
from uavterrain.sync import make_marker_detector

PARAMS = load_params()  # the default profile's sections, as the stage reads them
SECTION, MARKER, ROBOT = PARAMS["patches"], PARAMS["sync"]["marker"], PARAMS["robot"]
HEADING, SPEED = 0.6, 1.5


def render_run(frames: int, rng: np.random.Generator):
    """Ground and drone frames of a straight run, with the poses and POIs they were made at."""
    from uavterrain.sim.record.capture import GroundCameraMount
    from uavterrain.sim.render.camera import (
        apply_sensor,
        body_pose,
        camera_pose,
        decode_jpeg,
        encode_jpeg,
        mavic_3e,
        nadir_pose,
        zed_x_left,
    )
    from uavterrain.sim.render.renderer import Scene, prepare_world, render, robot_box
    from uavterrain.sim.world.world import flat_world

    world = flat_world(36.0, 0.015)
    noise = ndimage.gaussian_filter(rng.random(world.height_m.shape), 6)
    world.albedo[:] = (0.08 + 0.6 * (noise - noise.min()) / np.ptp(noise))[..., None]
    rw = prepare_world(world)
    start = np.array([-12.0, -8.0])
    direction = np.array([math.cos(HEADING), math.sin(HEADING)])
    s = np.arange(0.0, SPEED * (frames + 8), 0.3)
    pois = pd.DataFrame({"poi_id": [f"p{k}" for k in range(len(s))], "t": s / SPEED,
                         "x": start[0] + s * direction[0], "y": start[1] + s * direction[1],
                         "heading": HEADING})
    mount = GroundCameraMount().transform()
    ground_cam, drone_cam = zed_x_left(4), mavic_3e(4)
    ground, drone = [], []
    for k in range(frames):
        x, y = start + SPEED * k * direction
        T_wb = body_pose((x, y, 0.0), (0.0, 0.0, HEADING))
        scene = Scene(bodies=(robot_box(T_wb),), lighting=rw.lighting)
        for cam, T_wc, out in ((ground_cam, camera_pose(T_wb, mount), ground),
                               (drone_cam, nadir_pose((x + 0.8, y - 0.5, 10.0), 1.1), drone)):
            image, _ = apply_sensor(render(rw, cam, T_wc, scene, seed=k), rng)
            out.append((decode_jpeg(encode_jpeg(image, 90)), (x, y, float(k))))
    return ground, drone, pois, GroundCamera(ground_cam.K, ground_cam.width, ground_cam.height,
                                             mount), drone_cam.K


def time_ugv(ground, pois, camera, config) -> tuple[float, int, list[list[np.ndarray]]]:
    start, count, homographies = time.perf_counter(), 0, []
    for image, (x, y, t) in ground:
        pose = RobotPose(x, y, HEADING, 0.0, 0.0, t)
        kept = [f["poi_id"] for _, f in ugv_views(image, camera, pose, pois, config.patch,
                                                  config.ugv)]
        count += len(kept)
        homographies.append(kept)
    elapsed = time.perf_counter() - start
    # the same patches' homographies, for the bare warps (untimed)
    H_all = []
    by_id = pois.set_index("poi_id")
    for (_image, (x, y, _t)), kept in zip(ground, homographies):
        H_ig = ground_to_image(camera.K, ground_camera_transform(camera.T_base_cam, 0.0, 0.0))
        G_w = world_to_robot(x, y, HEADING)
        H_all.append([H_ig @ G_w @ patch_to_world(by_id.loc[p, "x"], by_id.loc[p, "y"], HEADING,
                                                  1.5, config.patch.size_px) for p in kept])
    return elapsed, count, H_all


def time_uav(drone, pois, K, config) -> tuple[float, int, list[list[np.ndarray]]]:
    detector = make_marker_detector(ROBOT["marker"]["dictionary"])
    start, count, kept_all = time.perf_counter(), 0, []
    fixes = []
    for image, (x, y, _) in drone:
        fix = locate_marker(cv2.cvtColor(image, cv2.COLOR_RGB2GRAY), detector, config.uav)
        kept = [f["poi_id"] for _, f in uav_views(image, fix, K, x, y, HEADING, pois,
                                                  config.patch, config.uav, {})]
        count += len(kept)
        kept_all.append(kept)
        fixes.append(fix)
    elapsed = time.perf_counter() - start
    by_id = pois.set_index("poi_id")
    H_all = []
    for fix, (_image, (x, y, _)), kept in zip(fixes, drone, kept_all):
        gmap = drone_ground_map(fix, K, ROBOT["marker"]["side_m"], ROBOT["marker"]["height_m"],
                                "corrected")
        R_w = world_to_robot(x, y, HEADING)
        H_all.append([gmap.H_img_robot @ R_w @ patch_to_world(
            by_id.loc[p, "x"], by_id.loc[p, "y"], HEADING, 1.5, config.patch.size_px)
            for p in kept])
    return elapsed, count, H_all


def time_bare(frames, homographies, size_px: int) -> float:
    start = time.perf_counter()
    for (image, _), Hs in zip(frames, homographies):
        for H in Hs:
            cv2.warpPerspective(image, H, (size_px, size_px),
                                flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--frames", type=int, default=12)
    args = parser.parse_args()
    cv2.setNumThreads(1)  # a per-frame comparison, not a test of OpenCV's thread pool
    config = PatchesConfig.from_params(SECTION, MARKER, ROBOT)
    ground, drone, pois, camera, K = render_run(args.frames, np.random.default_rng(0))
    results = {}
    for view, frames, run in (("ugv", ground, lambda: time_ugv(ground, pois, camera, config)),
                              ("uav", drone, lambda: time_uav(drone, pois, K, config))):
        runs = [run() for _ in range(args.repeat)]
        extract = statistics.median(r[0] for r in runs)
        count, H_all = runs[0][1], runs[0][2]
        bare = statistics.median(time_bare(frames, H_all, config.patch.size_px)
                                 for _ in range(args.repeat))
        results[view] = (len(frames), count, extract, bare)
    print(f"{'view':5s} {'frames':>6s} {'patches':>8s} {'extract fr/s':>13s} "
          f"{'extract p/s':>12s} {'bare fr/s':>10s} {'bare p/s':>9s} {'ratio':>7s}")
    for view, (n, count, extract, bare) in results.items():
        print(f"{view:5s} {n:6d} {count:8d} {n / extract:13.1f} {count / extract:12.0f} "
              f"{n / bare:10.1f} {count / bare:9.0f} {extract / bare:7.1f}")
    print("ratio: extraction time / bare warpPerspective time for the same patches")


if __name__ == "__main__":
    main()
