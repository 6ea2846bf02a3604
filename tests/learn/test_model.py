"""The predictor: output range and shape, local weights only, device choice."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from torchvision.models import resnet18

from uavterrain.learn.model import ModelError, TerrainPredictor, select_device

torch.set_num_threads(2)


@pytest.mark.parametrize("outputs", [1, 3])
def test_model_maps_batch_into_unit_interval(outputs: int) -> None:
    torch.manual_seed(0)
    model = TerrainPredictor(outputs=outputs).eval()
    images = torch.rand(4, 3, 32, 32) * 10 - 5  # out-of-range inputs must still give [0, 1]
    with torch.no_grad():
        out = model(images)
    assert out.shape == (4, outputs)
    assert torch.all((out >= 0) & (out <= 1))


def test_head_has_three_linear_layers() -> None:
    head = TerrainPredictor(outputs=3).backbone.fc
    linear = [m for m in head if isinstance(m, torch.nn.Linear)]
    assert [(m.in_features, m.out_features) for m in linear] == [(512, 256), (256, 64), (64, 3)]


@pytest.mark.parametrize("train_mode", [False, True])
def test_start_at_mean_predicts_the_mean_for_any_input(train_mode: bool) -> None:
    """logit then sigmoid: the output is the mean whatever the images (and batch statistics)."""
    torch.manual_seed(0)
    model = TerrainPredictor(outputs=3)
    mean = np.array([0.05, 0.5, 0.93])
    model.start_at_mean(mean)
    model.train(train_mode)
    images = torch.randn(5, 3, 64, 64) * 3
    with torch.no_grad():
        out = model(images).numpy()
    np.testing.assert_allclose(out, np.broadcast_to(mean, (5, 3)), atol=1e-6)
    before = TerrainPredictor(outputs=3).eval()
    with torch.no_grad():
        assert float(before(images).std(0).min()) > 0  # the default head depends on the input


def test_start_at_mean_refuses_means_the_sigmoid_cannot_reach() -> None:
    model = TerrainPredictor(outputs=2)
    with pytest.raises(ModelError, match="strictly inside"):
        model.start_at_mean(np.array([0.0, 0.5]))
    with pytest.raises(ModelError, match="one mean per output"):
        model.start_at_mean(np.array([0.5]))


def test_missing_weights_file_gives_clear_error(tmp_path: Path) -> None:
    missing = tmp_path / "resnet18.pth"
    with pytest.raises(ModelError, match="does not exist.*never"):
        TerrainPredictor(weights_path=str(missing))


def test_local_weights_are_loaded(tmp_path: Path) -> None:
    torch.manual_seed(1)
    source = resnet18(weights=None)
    path = tmp_path / "resnet18.pth"
    torch.save(source.state_dict(), path)  # includes the ImageNet fc, which is ignored
    model = TerrainPredictor(weights_path=path)
    assert torch.equal(model.backbone.conv1.weight, source.conv1.weight)


def test_foreign_weights_are_refused(tmp_path: Path) -> None:
    path = tmp_path / "other.pth"
    torch.save({"conv1.weight": torch.zeros(1)}, path)
    with pytest.raises(ModelError, match="do not fit|cannot read"):
        TerrainPredictor(weights_path=path)


def test_bad_outputs_refused() -> None:
    with pytest.raises(ModelError):
        TerrainPredictor(outputs=0)


def test_select_device_matches_cuda_availability() -> None:
    assert select_device().type == ("cuda" if torch.cuda.is_available() else "cpu")


def test_rescale_logits_refuses_wrong_shapes_and_non_finite_values() -> None:
    model = TerrainPredictor(outputs=3)
    with pytest.raises(ModelError, match="one scale and one shift per output \\(3\\)"):
        model.rescale_logits(np.ones(2), np.zeros(3))
    with pytest.raises(ModelError, match="non-finite"):
        model.rescale_logits(np.array([1.0, np.nan, 1.0]), np.zeros(3))
