"""Benchmark: fp32 against bf16 autocast training of the terrain predictor, and whether
``precision: auto`` picks the faster one on this machine.

:class:`uavterrain.learn.TerrainPredictor` (ResNet18), forward + backward + Adam step on random
tensors in memory, fp32 and bf16 (autocast, channels-last, as :func:`train_model` runs it) from the
same initial weights, alternated in one process so drifts in machine load hit both; --warmup steps
each first, then the median over --repeat rounds of --steps steps. auto must pick the faster one,
or one within 10 % of it (noise): else the exit status is 1.

    .venv/bin/python benchmarks/bench_precision.py [--px 64] [--batch 32] [--repeat 3]
    ONEDNN_MAX_CPU_ISA=AVX2 ATEN_CPU_CAPABILITY=avx2 .venv/bin/python benchmarks/bench_precision.py

About a minute on a 2-core AVX2 CPU, where bf16 is the slow one (10 s per step when loaded).
"""

from __future__ import annotations

import argparse
import copy
import os

import numpy as np
import torch

from uavterrain.learn.model import TerrainPredictor
from uavterrain.learn.precision import ISA_VARIABLES, choose_precision
from uavterrain.learn.training import PRECISIONS

from bench_training import bare_epoch
from timing import median_time

#: auto's pick may be this much slower than the faster precision and still count as right
TOLERANCE = 0.9


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--px", type=int, default=64, help="patch side (px)")
    parser.add_argument("--batch", type=int, default=32)
    parser.add_argument("--warmup", type=int, default=2, help="steps per precision, untimed")
    parser.add_argument("--steps", type=int, default=1, help="steps per timed round")
    parser.add_argument("--repeat", type=int, default=3, help="timed rounds per precision")
    args = parser.parse_args()
    device = torch.device("cpu")
    torch.manual_seed(0)
    base = TerrainPredictor(outputs=3)
    models = {"fp32": base, "bf16": copy.deepcopy(base).to(memory_format=torch.channels_last)}
    optimizers = {p: torch.optim.Adam(m.parameters(), lr=1e-4) for p, m in models.items()}
    images = torch.rand(args.batch, 3, args.px, args.px)
    targets = torch.rand(args.batch, 3)

    def step(precision: str, steps: int) -> None:
        bare_epoch(models[precision], optimizers[precision], images, targets, steps, device,
                    precision)

    for precision in PRECISIONS:
        step(precision, args.warmup)
    times: dict[str, list[float]] = {p: [] for p in PRECISIONS}
    for round_ in range(args.repeat):  # alternate, and swap who goes first, against drift
        for precision in PRECISIONS[:: 1 if round_ % 2 == 0 else -1]:
            t, _ = median_time(lambda p=precision: step(p, args.steps), 1)
            times[precision].append(t / args.steps)
    rate = {p: args.batch / float(np.median(times[p])) for p in PRECISIONS}

    isa = ", ".join(f"{v}={os.environ[v]}" for v in (*ISA_VARIABLES, "ATEN_CPU_CAPABILITY")
                    if os.environ.get(v)) or "no ISA caps set"
    print(f"device cpu ({torch.backends.cpu.get_cpu_capability()}, {isa}), "
          f"{torch.get_num_threads()} threads, {args.px} px, batch {args.batch}, "
          f"median of {args.repeat} x {args.steps} step(s) after {args.warmup} warm-up")
    for precision in PRECISIONS:
        print(f"{precision}  {rate[precision]:8.1f} img/s  "
              f"({1e3 * args.batch / rate[precision]:.0f} ms per step)")
    print(f"ratio bf16 / fp32 throughput: {rate['bf16'] / rate['fp32']:.2f}")
    choice = choose_precision("auto", device, size_px=args.px)
    faster = max(PRECISIONS, key=rate.__getitem__)
    right = rate[choice.precision] >= TOLERANCE * rate[faster]
    print(f"auto picks {choice.describe()}; faster here: {faster} -> "
          f"{'OK' if right else 'WRONG PICK'}")
    if not right:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
