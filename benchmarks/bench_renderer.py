"""Rays per second of the renderer against a plain vectorised NumPy height-field march.

Run: ``.venv/bin/python benchmarks/bench_renderer.py [--scale 4] [--repeats 5]``.

The world is a default-profile forest site (36 m at 1.5 cm, ISO 8608 class D roughness, textured
albedo, a third of it under 0.8 m of grass with LAI 2). Frames are the ground camera at the
robot's front and the drone 10 m above the robot, at the given sim scale. The baseline marches
the same rays through the bare height field with 160 uniform steps and bilinear lookups, the
naive approach docs/simulator.md budgets against; it sees no leaves, bodies or texture filtering.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
from scipy import ndimage

from uavterrain.core.geometry import pixel_rays
from uavterrain.sim.render import camera as cam
from uavterrain.sim.render import renderer
from uavterrain.sim.world.roughness import synthesize_iso8608
from uavterrain.sim.world.world import flat_world


def make_site(seed: int = 0, size_m: float = 36.0, res_m: float = 0.015):
    rng = np.random.default_rng(seed)
    w = flat_world(size_m, res_m, site="bench")
    w.height_m[:] = synthesize_iso8608(w.shape, res_m, 1024e-6, rng).astype(np.float32)
    tone = ndimage.gaussian_filter(rng.standard_normal(w.shape), 3.0)
    tone = 0.25 + 0.08 * tone / tone.std()
    w.albedo[:] = np.clip(tone[..., None] * [1.0, 0.9, 0.75], 0.02, 0.9)
    n = w.shape[1]
    grass = np.zeros(w.shape, bool)
    grass[:, 2 * n // 3:] = True
    w.canopy_height_m[grass] = 0.8
    w.leaf_area_density[grass] = 2.0 / 0.8
    w.canopy_albedo[:] = [0.08, 0.16, 0.05]
    w.seed = seed
    return w


def poses():
    base = cam.body_pose((0.0, 0.0, 0.0), (0.0, 0.0, 0.3))
    ground = cam.camera_pose(base, cam.mount_transform(cam.ZED_X_MOUNT_XYZ_M))
    drone = cam.nadir_pose((0.3, -0.2, 10.0), 0.3)
    return ground, drone


def numpy_march(world, K, width, height, T_world_cam, steps: int = 160) -> np.ndarray:
    """(H, W) hit distance (m) by uniform steps over the ray's span of the height range."""
    rays = pixel_rays(K, width, height).reshape(-1, 3) @ T_world_cam[:3, :3].T
    o = T_world_cam[:3, 3]
    h = world.height_m
    zmin, zmax = float(h.min()), float(h.max())
    dz = np.where(np.abs(rays[:, 2]) > 1e-6, rays[:, 2], -1e-6)
    t_a = np.clip((zmax - o[2]) / dz, 0.0, None)
    t_b = np.where(dz < 0, (zmin - o[2]) / dz, 30.0)
    t_b = np.minimum(np.maximum(t_b, t_a), t_a + 30.0)
    x0, y0 = world.origin_xy_m
    res = world.resolution_m
    hit = np.full(len(rays), np.inf)
    for k in range(steps + 1):
        t = t_a + (t_b - t_a) * (k / steps)
        p = o + t[:, None] * rays
        u = np.clip((p[:, 0] - x0) / res, 0, h.shape[1] - 1.001)
        v = np.clip((p[:, 1] - y0) / res, 0, h.shape[0] - 1.001)
        j, i = u.astype(np.int64), v.astype(np.int64)
        fu, fv = u - j, v - i
        g = (h[i, j] * (1 - fu) * (1 - fv) + h[i, j + 1] * fu * (1 - fv)
             + h[i + 1, j] * (1 - fu) * fv + h[i + 1, j + 1] * fu * fv)
        new = (p[:, 2] <= g) & np.isinf(hit)
        hit[new] = t[new]
    return hit.reshape(height, width)


def median_time(fn, repeats: int) -> tuple[float, float]:
    """Median wall-clock and median process CPU time (s) of ``fn()``: on a shared machine the CPU
    time per ray is the steadier figure; wall time is what a run waits for."""
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return float(np.median(wall)), float(np.median(cpu))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scale", type=int, default=4)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    t0 = time.perf_counter()
    world = make_site()
    t_world = time.perf_counter() - t0
    t0 = time.perf_counter()
    rw = renderer.prepare_world(world)
    t_prep = time.perf_counter() - t0
    robot = renderer.robot_box(cam.body_pose((0.0, 0.0, 0.0), (0.0, 0.0, 0.3)))
    scene = renderer.Scene(bodies=(robot,))
    T_ground, T_drone = poses()
    T_in_grass = cam.camera_pose(cam.body_pose((10.0, 0.0, 0.0), (0.0, 0.0, 0.3)),
                                 cam.mount_transform(cam.ZED_X_MOUNT_XYZ_M))
    cams = {"ground (zed_x_left)": (cam.zed_x_left(args.scale), T_ground),
            "drone (mavic_3e)": (cam.mavic_3e(args.scale), T_drone),
            "ground in grass": (cam.zed_x_left(args.scale), T_in_grass),
            "drone over grass": (cam.mavic_3e(args.scale), cam.nadir_pose((10.0, 0.0, 10.0), 0.3))}
    print(f"numba threads: {os.environ.get('NUMBA_NUM_THREADS', 'default')}; world "
          f"{world.shape[1]}x{world.shape[0]} cells built in {t_world:.2f} s, "
          f"prepared in {t_prep:.2f} s")
    t0 = time.perf_counter()
    renderer.render(rw, *cams["ground (zed_x_left)"], scene)
    print(f"first render call (numba compile or cache load): {time.perf_counter() - t0:.2f} s")
    print("frame                  size     | renderer: wall, Mray/s, Mray per CPU-s "
          "| numpy 160-step: wall, Mray/s | wall ratio")
    for name, (camera, T) in cams.items():
        rays = camera.width * camera.height
        t_r, c_r = median_time(lambda camera=camera, T=T: renderer.render(rw, camera, T, scene),
                               args.repeats)
        t_b, _ = median_time(lambda camera=camera, T=T: numpy_march(world, camera.K, camera.width,
                                                                    camera.height, T),
                             max(1, args.repeats // 2))
        print(f"{name:22s} {camera.width}x{camera.height}: {t_r * 1e3:6.0f} ms "
              f"{rays / t_r / 1e6:5.2f} {rays / c_r / 1e6:5.2f} | {t_b * 1e3:6.0f} ms "
              f"{rays / t_b / 1e6:5.2f} | {t_b / t_r:5.1f}x")


if __name__ == "__main__":
    main()
