"""The training loop: it learns, it is reproducible from a seed, checkpoints load safely."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch

from uavterrain.learn import LabelScaler, PatchDataset
from uavterrain.learn.model import TerrainPredictor
from uavterrain.learn.training import (
    TrainingError,
    fit_logit_calibration,
    load_checkpoint,
    make_loader,
    predict,
    run_epoch,
    save_checkpoint,
    train_model,
)

torch.set_num_threads(2)
CPU = torch.device("cpu")


def make_datasets(px: int = 32) -> tuple[PatchDataset, PatchDataset, LabelScaler]:
    """12 POIs × 3 UGV views of 16 px noise whose brightness pattern tracks the label."""
    rng = np.random.default_rng(0)
    n, views = 12, 3
    m_z = np.linspace(0.0, 1.0, n)
    array = rng.integers(0, 64, size=(n * views, 16, 16, 3)).astype(np.uint8)
    for i in range(n):  # a learnable cue: the left half brightens with the label
        array[i * views:(i + 1) * views, :, :8] += np.uint8(150 * m_z[i])
    index = pd.DataFrame({"poi_id": [f"p{i:02d}" for i in range(n) for _ in range(views)],
                          "view": "ugv", "distance_m": 2.0, "row": np.arange(n * views)})
    labels = pd.DataFrame({"poi_id": [f"p{i:02d}" for i in range(n)], "m_z": m_z,
                           "m_omega": m_z ** 2, "m_p": 1.0 - m_z})
    ids = sorted(labels.poi_id)
    train, val = ids[:8] + ids[10:], ids[8:10]
    scaler = LabelScaler.fit(labels, train)

    def make(part):
        return PatchDataset(index, array, labels, part, "ugv", scaler, px, rng_seed=1)

    return make(train), make(val), scaler


def test_one_training_step_lowers_the_loss() -> None:
    torch.manual_seed(0)
    model = TerrainPredictor(outputs=3)
    images = torch.rand(4, 3, 32, 32)
    targets = torch.tensor([[0.1, 0.9, 0.5], [0.2, 0.8, 0.4], [0.3, 0.7, 0.6], [0.9, 0.1, 0.2]])
    loader = torch.utils.data.DataLoader(torch.utils.data.TensorDataset(images, targets),
                                         batch_size=4)
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-3)
    before = run_epoch(model, loader, CPU, optimizer)  # the loss of the step, before the update
    # train mode again: batch norm on the batch's own statistics, as during the step
    model.train()
    with torch.no_grad():
        after = float(torch.nn.functional.mse_loss(model(images), targets))
    assert after < before


def run_training(seed: int) -> tuple[TerrainPredictor, list[dict]]:
    train_ds, val_ds, _ = make_datasets()
    torch.manual_seed(seed)  # the model's initial weights
    model = TerrainPredictor(outputs=3)
    return train_model(model, train_ds, val_ds, epochs=2, batch_size=4, lr=1e-3, seed=seed,
                       device=CPU, progress=False)


def test_two_runs_with_one_seed_are_identical() -> None:
    model_a, hist_a = run_training(5)
    model_b, hist_b = run_training(5)
    assert hist_a == hist_b
    assert [set(row) for row in hist_a] == [{"epoch", "train_loss", "val_loss"}] * 2
    assert [row["epoch"] for row in hist_a] == [1, 2]
    for (ka, va), (kb, vb) in zip(model_a.state_dict().items(), model_b.state_dict().items()):
        assert ka == kb and torch.equal(va, vb)
    assert not torch.are_deterministic_algorithms_enabled()  # the setting is restored


def test_best_validation_epoch_is_kept() -> None:
    model, history = run_training(2)
    best = min(row["val_loss"] for row in history)
    _, val_ds, _ = make_datasets()
    loader = torch.utils.data.DataLoader(val_ds, batch_size=4)
    assert run_epoch(model, loader, CPU) == pytest.approx(best, rel=1e-5)


def test_checkpoint_round_trips_with_weights_only(tmp_path: Path) -> None:
    _, val_ds, scaler = make_datasets()
    torch.manual_seed(0)
    model = TerrainPredictor(outputs=3).eval()
    meta = {"view": "ugv", "fold": 2, "split": "random", "history": [{"epoch": 1, "val_loss": 0.5}]}
    path = tmp_path / "models" / "fold2.pt"
    save_checkpoint(path, model, scaler, meta)
    raw = torch.load(path, weights_only=True)  # no custom classes inside
    assert set(raw) == {"format", "outputs", "state_dict", "scaler", "meta"}
    loaded = load_checkpoint(path)
    assert loaded.scaler == scaler and loaded.meta == meta
    images = torch.stack([val_ds[i][0] for i in range(len(val_ds))])
    with torch.no_grad():
        assert torch.equal(loaded.model(images), model(images))


def test_checkpoint_refuses_non_plain_meta(tmp_path: Path) -> None:
    _, _, scaler = make_datasets()
    with pytest.raises(TrainingError, match="plain"):
        save_checkpoint(tmp_path / "m.pt", TerrainPredictor(), scaler, {"rmse": np.float64(0.1)})


def test_missing_checkpoint_gives_clear_error(tmp_path: Path) -> None:
    with pytest.raises(TrainingError, match="no checkpoint"):
        load_checkpoint(tmp_path / "absent.pt")


def test_bad_hyperparameters_refused() -> None:
    train_ds, val_ds, _ = make_datasets()
    with pytest.raises(TrainingError, match="epochs"):
        train_model(TerrainPredictor(), train_ds, val_ds, 0, 4, 1e-3, 0, CPU, progress=False)


def test_bf16_predictions_track_fp32_and_keep_dataset_order() -> None:
    _, val_ds, _ = make_datasets(px=64)
    torch.manual_seed(0)
    model = TerrainPredictor(outputs=3).eval()
    full = predict(model, val_ds, CPU, batch_size=1, precision="fp32")
    with torch.no_grad():
        direct = model(torch.stack([val_ds[i][0] for i in range(len(val_ds))])).numpy()
    np.testing.assert_allclose(full, direct, rtol=1e-5, atol=1e-6)  # batch 1 vs all: same order
    mixed = predict(model, val_ds, CPU, precision="bf16")
    # bf16 keeps 8 bits of mantissa: outputs of a sigmoid agree to about 1e-2
    np.testing.assert_allclose(mixed, full, atol=2e-2)
    assert mixed.dtype == np.float64 and mixed.shape == (len(val_ds), 3)


def test_onecycle_training_learns_the_brightness_cue() -> None:
    """The synthetic cue (left half brightens with m_z) is learnable: after training with the
    one-cycle schedule the training loss falls well below its first epoch's."""
    train_ds, val_ds, _ = make_datasets()
    torch.manual_seed(0)
    _, history = train_model(TerrainPredictor(outputs=3), train_ds, val_ds, epochs=6,
                             batch_size=4, lr=1e-3, seed=0, device=CPU, progress=False,
                             schedule="onecycle")
    assert history[-1]["train_loss"] < 0.5 * history[0]["train_loss"]


def test_unknown_precision_and_schedule_refused() -> None:
    train_ds, val_ds, _ = make_datasets()
    with pytest.raises(TrainingError, match="precision"):
        train_model(TerrainPredictor(), train_ds, val_ds, 1, 4, 1e-3, 0, CPU, progress=False,
                    precision="fp8")
    with pytest.raises(TrainingError, match="schedule"):
        train_model(TerrainPredictor(), train_ds, val_ds, 1, 4, 1e-3, 0, CPU, progress=False,
                    schedule="step")


def test_a_lone_last_training_sample_is_left_out() -> None:
    data = torch.utils.data.TensorDataset(torch.arange(9.0))
    assert [len(b[0]) for b in make_loader(data, 4, shuffle=True, seed=0)] == [4, 4]
    assert [len(b[0]) for b in make_loader(data, 4, shuffle=False, seed=0)] == [4, 4, 1]
    assert [len(b[0]) for b in make_loader(data, 3, shuffle=True, seed=0)] == [3, 3, 3]


def test_logit_calibration_recovers_a_logistic_map_and_never_loses_to_the_mean() -> None:
    rng = np.random.default_rng(5)
    z = rng.normal(size=(200, 2))
    exact = 1.0 / (1.0 + np.exp(-(np.array([2.0, -0.5]) * z + np.array([0.3, -1.2]))))
    scale, shift = fit_logit_calibration(z, exact)
    np.testing.assert_allclose(scale, [2.0, -0.5], atol=1e-6)
    np.testing.assert_allclose(shift, [0.3, -1.2], atol=1e-6)
    # logits that say nothing about the targets: the fit is at most as bad as their mean
    targets = rng.uniform(size=(200, 2))
    scale, shift = fit_logit_calibration(z, targets)
    fitted = 1.0 / (1.0 + np.exp(-(scale * z + shift)))
    assert np.all(np.mean((fitted - targets) ** 2, axis=0) <= targets.var(axis=0) + 1e-12)
    assert np.all(np.abs(scale) < 0.2)
    with pytest.raises(TrainingError, match="of one shape"):
        fit_logit_calibration(z, targets[:, :1])
