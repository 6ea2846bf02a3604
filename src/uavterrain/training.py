"""Training the terrain predictor: a plain loop (Adam, MSE on normalised labels), the checkpoint
with the lowest validation loss kept, and model files that load with ``weights_only=True``.

Determinism: the seed fixes torch's RNG, the DataLoader's shuffling generator and (through
:meth:`PatchDataset.set_epoch`) the views drawn; data loading stays in the main process and
deterministic algorithms are enforced for the duration of the call (on CUDA only as warnings, since
some kernels have no deterministic version). On the CPU two runs with one seed are identical.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from torch import nn
from torch.utils.data import DataLoader, Dataset

from uavterrain.data import LabelScaler
from uavterrain.model import TerrainPredictor

CHECKPOINT_FORMAT = 1


class TrainingError(ValueError):
    """Training cannot run or a checkpoint cannot be written or read."""


@contextmanager
def deterministic_algorithms(device: torch.device) -> Iterator[None]:
    """Enforce deterministic kernels inside the block, then restore the previous setting (it is
    process-wide state in torch)."""
    was_on = torch.are_deterministic_algorithms_enabled()
    was_warn = torch.is_deterministic_algorithms_warn_only_enabled()
    torch.use_deterministic_algorithms(True, warn_only=device.type != "cpu")
    try:
        yield
    finally:
        torch.use_deterministic_algorithms(was_on, warn_only=was_warn)


def make_loader(dataset: Dataset, batch_size: int, shuffle: bool, seed: int) -> DataLoader:
    generator = torch.Generator().manual_seed(seed)
    return DataLoader(dataset, batch_size=batch_size, shuffle=shuffle, num_workers=0,
                      generator=generator, drop_last=False)


def run_epoch(model: nn.Module, loader: DataLoader, device: torch.device,
              optimizer: torch.optim.Optimizer | None = None) -> float:
    """Mean MSE per sample over ``loader``; trains when ``optimizer`` is given."""
    training = optimizer is not None
    model.train(training)
    total, count = 0.0, 0
    loss_fn = nn.MSELoss()
    with torch.set_grad_enabled(training):
        for images, targets in loader:  # (B, 3, S, S), (B, M)
            images, targets = images.to(device), targets.to(device)
            loss = loss_fn(model(images), targets)
            if training:
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                optimizer.step()
            total += float(loss.detach()) * len(images)
            count += len(images)
    if count == 0:
        raise TrainingError("an epoch saw no samples")
    return total / count


def train_model(model: nn.Module, train_ds: Dataset, val_ds: Dataset, epochs: int,
                batch_size: int, lr: float, seed: int, device: torch.device,
                progress: bool = True) -> tuple[nn.Module, list[dict[str, float | int]]]:
    """Train with Adam + MSE and return the model holding the weights of its best validation epoch,
    with the per-epoch history ``[{epoch, train_loss, val_loss}, ...]`` (epochs from 1; rows for a
    DVC plots CSV)."""
    for name, value in (("epochs", epochs), ("batch_size", batch_size)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise TrainingError(f"{name} must be a positive integer, got {value!r}")
    if not lr > 0:
        raise TrainingError(f"lr must be > 0, got {lr!r}")
    torch.manual_seed(seed)
    model = model.to(device)
    optimizer = torch.optim.Adam(model.parameters(), lr=lr)
    train_loader = make_loader(train_ds, batch_size, shuffle=True, seed=seed)
    val_loader = make_loader(val_ds, batch_size, shuffle=False, seed=seed)
    history: list[dict[str, float | int]] = []
    best_loss, best_state = math.inf, None
    bar = None
    if progress:
        from tqdm.auto import tqdm  # only the interactive path needs it
        bar = tqdm(total=epochs, desc="train", unit="epoch")
    with deterministic_algorithms(device):
        for epoch in range(1, epochs + 1):
            if hasattr(train_ds, "set_epoch"):
                train_ds.set_epoch(epoch)
            train_loss = run_epoch(model, train_loader, device, optimizer)
            val_loss = run_epoch(model, val_loader, device)
            history.append({"epoch": epoch, "train_loss": train_loss, "val_loss": val_loss})
            if val_loss < best_loss:
                best_loss = val_loss
                best_state = copy.deepcopy(model.state_dict())
            if bar is not None:
                bar.set_postfix(train=f"{train_loss:.4f}", val=f"{val_loss:.4f}")
                bar.update()
    if bar is not None:
        bar.close()
    if best_state is None:
        raise TrainingError("validation loss was never finite; no checkpoint to keep")
    model.load_state_dict(best_state)
    return model, history


def _check_plain(value: Any, where: str) -> None:
    """Checkpoints hold only tensors and plain Python values, so ``weights_only=True`` loads them."""
    # exact types: numpy scalars subclass float but would not unpickle under weights_only
    if value is None or type(value) in (bool, int, float, str) or isinstance(value, torch.Tensor):
        return
    if type(value) in (list, tuple):
        for i, item in enumerate(value):
            _check_plain(item, f"{where}[{i}]")
        return
    if isinstance(value, Mapping):
        for key, item in value.items():
            if not isinstance(key, str):
                raise TrainingError(f"{where} has a non-string key {key!r}")
            _check_plain(item, f"{where}.{key}")
        return
    raise TrainingError(f"{where} is a {type(value).__name__}; checkpoints hold only tensors and "
                        "plain Python values")


@dataclass(frozen=True)
class Checkpoint:
    model: TerrainPredictor  # in eval mode, on the CPU
    scaler: LabelScaler
    meta: dict[str, Any]


def save_checkpoint(path: str | Path, model: TerrainPredictor, scaler: LabelScaler,
                    meta: Mapping[str, Any]) -> None:
    """Write the model's weights, its label scaler and ``meta`` (plain values: fold, view, ...)."""
    meta = dict(meta)
    _check_plain(meta, "meta")
    state = {k: v.detach().cpu() for k, v in model.state_dict().items()}
    payload = {"format": CHECKPOINT_FORMAT, "outputs": int(model.outputs), "state_dict": state,
               "scaler": scaler.to_dict(), "meta": meta}
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(payload, tmp)
    tmp.replace(path)  # a crash never leaves a half-written model under the real name


def load_checkpoint(path: str | Path) -> Checkpoint:
    """Read a file of :func:`save_checkpoint` with ``weights_only=True``."""
    path = Path(path)
    if not path.is_file():
        raise TrainingError(f"no checkpoint at {path}")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
        if payload.get("format") != CHECKPOINT_FORMAT:
            raise TrainingError(f"checkpoint {path} has format {payload.get('format')!r}, "
                                f"expected {CHECKPOINT_FORMAT}")
        model = TerrainPredictor(outputs=int(payload["outputs"]))
        model.load_state_dict(payload["state_dict"])
        scaler = LabelScaler.from_dict(payload["scaler"])
        meta = dict(payload["meta"])
    except TrainingError:
        raise
    except Exception as err:  # unpickling, missing keys and shape mismatches raise varied types
        raise TrainingError(f"cannot load checkpoint {path}: {err}") from err
    return Checkpoint(model.eval(), scaler, meta)
