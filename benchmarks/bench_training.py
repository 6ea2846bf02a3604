"""Benchmark: training throughput of the real data pipeline against the bare network.

*pipeline*: :class:`uavterrain.learn.PatchDataset` over the patch store (one random view per POI,
min-max normalisation, resize when asked), the project's DataLoader and
:func:`uavterrain.learn.training.run_epoch` with Adam, exactly as the `train` stage runs it.
*bare*: the same model, optimiser, precision and batch size on random tensors already in memory.
Both in the same process, alternated, medians over --repeat epochs of --batches batches. The
ratio pipeline / bare must be ≥ 0.8: data loading may cost at most a fifth.

    .venv/bin/python benchmarks/bench_training.py [--repeat 5] [--batches 12] [--source data]

``synthetic`` (default) builds a uint8 store of the default profile's size in memory; ``data``
memory-maps ``data/patches`` (run the pipeline first). Precision, batch size and patch size come
from params.yaml (``train.crossval``, ``patches.patch.size_px``).
"""

from __future__ import annotations

import argparse

import numpy as np
import pandas as pd
import torch
from torch import nn

from uavterrain.core import paths
from uavterrain.core.params import load_params
from uavterrain.learn import LabelScaler, PatchDataset
from uavterrain.learn.model import TerrainPredictor, select_device
from uavterrain.learn.training import autocast, make_loader, run_epoch, to_device

from timing import median_time


def synthetic_store(n_pois: int, views: int, px: int, rng: np.random.Generator):
    ids = [f"p{i:05d}" for i in range(n_pois)]
    index = pd.DataFrame({"poi_id": np.repeat(ids, views), "view": "uav", "distance_m": np.nan,
                          "row": np.arange(n_pois * views)})
    array = rng.integers(0, 256, size=(n_pois * views, px, px, 3), dtype=np.uint8)
    labels = pd.DataFrame({"poi_id": ids, "m_z": rng.uniform(0, 2, n_pois),
                           "m_omega": rng.uniform(0, 0.3, n_pois),
                           "m_p": rng.uniform(100, 900, n_pois)})
    return index, array, labels


def data_store():
    root = paths.data_dir()
    index = pd.read_parquet(root / "patches" / "index.parquet")
    array = np.load(root / "patches" / "uav.npy", mmap_mode="r")
    labels = pd.read_parquet(root / "labels.parquet")
    return index, array, labels


def bare_epoch(model: nn.Module, optimizer, images: torch.Tensor, targets: torch.Tensor,
               batches: int, device: torch.device, precision: str) -> None:
    """``batches`` optimiser steps on one batch, as :func:`run_epoch` takes them, without the
    loader: the network's own cost."""
    model.train()
    loss_fn = nn.MSELoss()
    for _ in range(batches):
        x = to_device(images, device, precision)
        with autocast(device, precision):
            out = model(x)
        loss = loss_fn(out.float(), targets.to(device))
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--batches", type=int, default=12)
    parser.add_argument("--source", choices=("synthetic", "data"), default="synthetic")
    args = parser.parse_args()
    params = load_params()
    crossval = params["train"]["crossval"]
    batch, precision = int(crossval["batch_size"]), crossval["precision"]
    px = int(crossval["size_px"] or params["patches"]["patch"]["size_px"])
    device = select_device()
    rng = np.random.default_rng(0)
    n_pois = batch * args.batches
    if args.source == "data":
        index, array, labels = data_store()
        ids = sorted(set(index.loc[index["view"] == "uav", "poi_id"]) & set(labels["poi_id"]))
        ids = ids[:n_pois]
    else:
        index, array, labels = synthetic_store(n_pois, 7, int(px), rng)
        ids = sorted(labels["poi_id"])
    if len(ids) < n_pois:
        raise SystemExit(f"only {len(ids)} POIs for {args.batches} batches of {batch}")
    scaler = LabelScaler.fit(labels, ids)
    dataset = PatchDataset(index, array, labels, ids, "uav", scaler, px, rng_seed=0)
    loader = make_loader(dataset, batch, shuffle=True, seed=0)

    torch.manual_seed(0)
    model = TerrainPredictor(outputs=3).to(device)
    if precision == "bf16":
        model = model.to(memory_format=torch.channels_last)
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-4)
    images = torch.rand(batch, 3, px, px)
    targets = torch.rand(batch, 3)

    bare_epoch(model, optimizer, images, targets, 2, device, precision)  # warm-up
    pipeline_times, bare_times = [], []
    for epoch in range(args.repeat):  # alternate, so drifts in machine load hit both
        dataset.set_epoch(epoch)
        t, _ = median_time(lambda: run_epoch(model, loader, device, optimizer, precision), 1)
        pipeline_times.append(t)
        t, _ = median_time(lambda: bare_epoch(model, optimizer, images, targets, args.batches,
                                              device, precision), 1)
        bare_times.append(t)
    n = batch * args.batches
    pipeline, bare = float(np.median(pipeline_times)), float(np.median(bare_times))
    print(f"device {device.type}, {px} px, batch {batch}, {precision}, {args.source} store, "
          f"{args.batches} batches, median of {args.repeat}")
    print(f"pipeline  {n / pipeline:8.1f} images/s  ({pipeline:.2f} s per epoch)")
    print(f"bare      {n / bare:8.1f} images/s  ({bare:.2f} s per epoch)")
    ratio = bare / pipeline
    print(f"ratio pipeline / bare throughput: {ratio:.2f} (target ≥ 0.80) "
          f"{'OK' if ratio >= 0.8 else 'BELOW TARGET'}")
    if ratio < 0.8:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
