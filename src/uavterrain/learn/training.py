"""Training the terrain predictor: a plain loop (Adam, MSE on normalised labels), the checkpoint
with the lowest validation loss kept, and model files that load with ``weights_only=True``.

Precision: ``fp32``, or ``bf16`` mixed precision (autocast; weights, optimiser state and the loss
stay float32), which with channels-last tensors runs ResNet18 about 1.3x faster on CPUs with
AVX512-BF16/AMX and is the usual choice on recent GPUs. Schedule: ``constant`` (the paper's single
learning rate) or ``onecycle`` (warm-up then cosine decay to zero, which learns far more in the
few epochs a CPU can afford).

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

import numpy as np
import torch
from scipy import optimize
from torch import nn
from torch.utils.data import DataLoader, Dataset

from uavterrain.learn.dataset import LabelScaler
from uavterrain.learn.errors import LearnError
from uavterrain.learn.model import TerrainPredictor

CHECKPOINT_FORMAT = 1
PRECISIONS = ("fp32", "bf16")
SCHEDULES = ("constant", "onecycle")


class TrainingError(LearnError, ValueError):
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


@contextmanager
def autocast(device: torch.device, precision: str) -> Iterator[None]:
    """Mixed precision inside the block when ``precision`` is ``bf16``."""
    if precision not in PRECISIONS:
        raise TrainingError(f"precision must be one of {PRECISIONS}, got {precision!r}")
    with torch.autocast(device.type, dtype=torch.bfloat16, enabled=precision == "bf16"):
        yield


def to_device(images: torch.Tensor, device: torch.device, precision: str) -> torch.Tensor:
    """Images on ``device``, channels-last under bf16 (the layout oneDNN/cuDNN run fastest)."""
    images = images.to(device)
    if precision == "bf16":
        images = images.contiguous(memory_format=torch.channels_last)
    return images


def onecycle_factor(step: int, total_steps: int, warmup: float = 0.25) -> float:
    """Learning-rate factor at optimiser step ``step`` (from 0) of ``total_steps``: linear warm-up
    over the first ``warmup`` share, then a cosine decay towards zero.

    >>> [round(onecycle_factor(s, 8), 3) for s in range(8)]
    [0.5, 1.0, 1.0, 0.933, 0.75, 0.5, 0.25, 0.067]
    """
    warm = max(1, round(warmup * total_steps))
    if step < warm:
        return (step + 1) / warm
    progress = (step - warm) / max(1, total_steps - warm)
    return 0.5 * (1.0 + math.cos(math.pi * progress))


def make_loader(dataset: Dataset, batch_size: int, shuffle: bool, seed: int) -> DataLoader:
    """Batches in the main process; when shuffling (training), a lone last sample is left out
    of the epoch: batch norm cannot normalise a batch of one (a different one each epoch)."""
    generator = torch.Generator().manual_seed(seed)
    lone_last = shuffle and len(dataset) > 1 and len(dataset) % batch_size == 1
    return DataLoader(dataset, batch_size=batch_size, shuffle=shuffle, num_workers=0,
                      generator=generator, drop_last=lone_last)


def run_epoch(model: nn.Module, loader: DataLoader, device: torch.device,
              optimizer: torch.optim.Optimizer | None = None, precision: str = "fp32",
              scheduler: torch.optim.lr_scheduler.LRScheduler | None = None) -> float:
    """Mean MSE per sample over ``loader``; trains when ``optimizer`` is given (stepping
    ``scheduler`` after every batch)."""
    training = optimizer is not None
    model.train(training)
    total, count = 0.0, 0
    loss_fn = nn.MSELoss()
    with torch.set_grad_enabled(training):
        for batch, (images, targets) in enumerate(loader):  # (B, 3, S, S), (B, M)
            images, targets = to_device(images, device, precision), targets.to(device)
            with autocast(device, precision):
                outputs = model(images)
            loss = loss_fn(outputs.float(), targets)
            if training:
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                optimizer.step()
                if scheduler is not None:
                    scheduler.step()
            value = float(loss.detach())
            if training and not math.isfinite(value):
                raise TrainingError(f"the training loss is {value} at batch {batch}"
                                    f" ({len(images)} samples, precision {precision}); the "
                                    "weights are no longer usable")
            total += value * len(images)
            count += len(images)
    if count == 0:
        raise TrainingError("an epoch saw no samples")
    return total / count


def train_model(model: nn.Module, train_ds: Dataset, val_ds: Dataset, epochs: int,
                batch_size: int, lr: float, seed: int, device: torch.device,
                progress: bool = True, precision: str = "fp32", schedule: str = "constant",
                desc: str = "train") -> tuple[nn.Module, list[dict[str, float | int]]]:
    """Train with Adam + MSE and return the model holding the weights of its best validation epoch,
    with the per-epoch history ``[{epoch, train_loss, val_loss}, ...]`` (epochs from 1; rows for a
    DVC plots CSV). ``lr`` is the constant rate, or the peak of the one-cycle schedule."""
    for name, value in (("epochs", epochs), ("batch_size", batch_size)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise TrainingError(f"{name} must be a positive integer, got {value!r}")
    if not lr > 0:
        raise TrainingError(f"lr must be > 0, got {lr!r}")
    if precision not in PRECISIONS:
        raise TrainingError(f"precision must be one of {PRECISIONS}, got {precision!r}")
    if schedule not in SCHEDULES:
        raise TrainingError(f"schedule must be one of {SCHEDULES}, got {schedule!r}")
    torch.manual_seed(seed)
    model = model.to(device)
    if precision == "bf16":
        model = model.to(memory_format=torch.channels_last)
    optimizer = torch.optim.Adam(model.parameters(), lr=lr)
    train_loader = make_loader(train_ds, batch_size, shuffle=True, seed=seed)
    val_loader = make_loader(val_ds, batch_size, shuffle=False, seed=seed)
    scheduler = None
    if schedule == "onecycle":
        total = epochs * len(train_loader)
        scheduler = torch.optim.lr_scheduler.LambdaLR(
            optimizer, lambda step: onecycle_factor(step, total))
    history: list[dict[str, float | int]] = []
    best_loss, best_state = math.inf, None
    bar = None
    if progress:
        from tqdm.auto import tqdm  # only the interactive path needs it
        bar = tqdm(total=epochs, desc=desc, unit="epoch", leave=False)
    with deterministic_algorithms(device):
        for epoch in range(1, epochs + 1):
            if hasattr(train_ds, "set_epoch"):
                train_ds.set_epoch(epoch)
            train_loss = run_epoch(model, train_loader, device, optimizer, precision, scheduler)
            val_loss = run_epoch(model, val_loader, device, precision=precision)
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


def predict(model: nn.Module, dataset: Dataset, device: torch.device, batch_size: int = 256,
            precision: str = "fp32", logits: bool = False) -> np.ndarray:
    """``(N, M)`` float64 predictions (normalised units) for the items of ``dataset`` in order;
    with ``logits``, the values before the sigmoid (``model.logits``)."""
    model = model.to(device).eval()
    loader = make_loader(dataset, batch_size, shuffle=False, seed=0)
    forward = model.logits if logits else model
    chunks = []
    with torch.no_grad():
        for images, _ in loader:
            with autocast(device, precision):
                outputs = forward(to_device(images, device, precision))
            chunks.append(outputs.float().cpu().numpy())
    if not chunks:
        raise TrainingError("nothing to predict: the dataset is empty")
    return np.concatenate(chunks).astype(np.float64)


def fit_logit_calibration(logits: np.ndarray, targets: np.ndarray,
                          ) -> tuple[np.ndarray, np.ndarray]:
    """``(scale, shift)`` ``(M,)`` minimising, per output, the squared error of
    ``sigmoid(scale·z + shift)`` against ``targets`` ``(N, M)`` (in [0, 1]) for ``logits`` ``z``
    ``(N, M)``: a network's outputs recalibrated to other label units by two numbers each
    (:meth:`~uavterrain.learn.model.TerrainPredictor.rescale_logits` applies them). ``scale = 0``,
    ``shift = logit(mean target)`` is the constant predictor, so the fit is never worse than it on
    these rows.

    >>> z = np.linspace(-3.0, 3.0, 50)[:, None]
    >>> scale, shift = fit_logit_calibration(z, 1.0 / (1.0 + np.exp(-(0.5 * z - 1.0))))
    >>> [round(float(scale[0]), 6), round(float(shift[0]), 6)]
    [0.5, -1.0]
    """
    logits, targets = np.asarray(logits, np.float64), np.asarray(targets, np.float64)
    if logits.ndim != 2 or logits.shape != targets.shape or len(logits) < 2:
        raise TrainingError(f"calibration needs (N >= 2, M) logits and targets of one shape, got "
                            f"{logits.shape} and {targets.shape}")
    scale, shift = np.zeros(logits.shape[1]), np.zeros(logits.shape[1])
    for j in range(logits.shape[1]):
        z, y = logits[:, j], targets[:, j]
        mean = float(np.clip(y.mean(), 1e-3, 1.0 - 1e-3))
        start = np.array([0.0, np.log(mean / (1.0 - mean))])  # the constant predictor

        def residual(p: np.ndarray, z: np.ndarray = z, y: np.ndarray = y) -> np.ndarray:
            return 1.0 / (1.0 + np.exp(-(p[0] * z + p[1]))) - y

        def jacobian(p: np.ndarray, z: np.ndarray = z) -> np.ndarray:
            s = 1.0 / (1.0 + np.exp(-(p[0] * z + p[1])))
            return np.column_stack([s * (1.0 - s) * z, s * (1.0 - s)])

        fit = optimize.least_squares(residual, start, jac=jacobian, method="lm", xtol=1e-12,
                                     ftol=1e-12)
        best = fit.x if np.sum(fit.fun**2) <= np.sum(residual(start) ** 2) else start
        scale[j], shift[j] = best
    return scale, shift


def _check_plain(value: Any, where: str) -> None:
    """Checkpoints hold only tensors and plain Python values, so ``weights_only=True`` loads
    them."""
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
