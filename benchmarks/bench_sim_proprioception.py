"""Benchmark: world synthesis and the proprioceptive drive of the default profile, per site.

Prints, for each forest site of params.yaml, the world-synthesis time beside that of the same site
with homogeneous ruggedness (w = 1) and the part of it that draws and stamps the pebbles (the
world before issue 16's world had neither: subtract both), the sky-view factor the renderer now
computes once per session (new with that world), the drive (plan + 1 kHz dynamics + sensors) time
per simulated minute, and the bag-writing time; then the total of the proprioception part of the
`simulate` stage against its 60 s budget. Medians over --repeat runs.

    .venv/bin/python benchmarks/bench_sim_proprioception.py [--repeat 3] [--profile default]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from uavterrain.core.geodesy import enu_offset_origin
from uavterrain.core.profiles import profile_params
from uavterrain.sim.config import SimConfig
from uavterrain.sim.record.bag import write_session
from uavterrain.sim.record.campaign import site_streams
from uavterrain.sim.render.renderer import sky_view_factor
from uavterrain.sim.vehicle.proprioception import simulate_proprioception
from uavterrain.sim.world.ruggedness import ruggedness_field
from uavterrain.sim.world.stamping import PEBBLE_EXPONENT, draw_pebbles, stamp_stones
from uavterrain.sim.world.terrain import build_site_world, site_raster

from timing import median_time

BUDGET_S = 60.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--profile", default="default")
    args = parser.parse_args()
    config = SimConfig.from_params(profile_params(args.profile)["sim"])
    print(f"profile {args.profile}: {len(config.sites)} sites, {config.world.size_m} m at "
          f"{config.world.resolution_m} m, {config.drive.straight_s} s straight driving each")
    print(f"{'site':<11}{'world s':>9}{'w=1 s':>7}{'ratio':>7}{'pebbles s':>10}{'sky s':>7}"
          f"{'drive s':>9}{'sim min':>9}{'drive s/min':>12}{'bag s':>7}")
    homogeneous = np.ones(site_raster(config.world).shape, np.float32)
    total = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        for site in config.sites:
            world_t, world = median_time(
                lambda site=site: build_site_world(site, config.world,
                                                   site_streams(config.seed, site)[0]),
                args.repeat)
            flat_t, _ = median_time(
                lambda site=site: build_site_world(site, config.world,
                                                   site_streams(config.seed, site)[0],
                                                   ruggedness=homogeneous),
                args.repeat)
            raster = site_raster(config.world)
            w = ruggedness_field(raster.shape, raster.resolution_m, np.random.default_rng(0))

            def pebbles(world=world, raster=raster, w=w) -> None:
                relief = np.zeros(raster.shape, np.float32)
                stamp_stones(relief, raster, **draw_pebbles(raster, world.material, w,
                                                            np.random.default_rng(0)),
                             exponent=PEBBLE_EXPONENT)

            pebble_t, _ = median_time(pebbles, args.repeat)
            sky_t, _ = median_time(lambda world=world: sky_view_factor(world.height_m,
                                                                       world.resolution_m),
                                   args.repeat)
            drive_t, proprio = median_time(
                lambda site=site, world=world: simulate_proprioception(
                    world, config.drive, site_streams(config.seed, site)[1], t0_s=0.0),
                args.repeat)
            minutes = (proprio.truth.t[-1] - proprio.truth.t[0]) / 60.0
            origin = enu_offset_origin(config.site_origin, east_m=0.0, north_m=0.0)
            meta = {"session": site, "terrain": site, "site": site, "robot": "bench"}
            bag_t, _ = median_time(
                lambda site=site, meta=meta, proprio=proprio, origin=origin: write_session(
                    Path(tmp) / f"{site}_{time.perf_counter_ns()}", meta, proprio, origin),
                args.repeat)
            total += world_t + drive_t + bag_t
            print(f"{site:<11}{world_t:9.2f}{flat_t:7.2f}{world_t / flat_t:7.2f}{pebble_t:10.2f}"
                  f"{sky_t:7.2f}{drive_t:9.2f}{minutes:9.2f}{drive_t / minutes:12.2f}"
                  f"{bag_t:7.2f}")
    print(f"proprioception part of simulate: {total:.1f} s (budget {BUDGET_S:.0f} s, "
          f"ratio {total / BUDGET_S:.2f})")


if __name__ == "__main__":
    main()
