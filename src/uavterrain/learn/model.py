"""The terrain predictor of the paper (Sec. III-D): a ResNet18 backbone and a three-layer fully
connected head regressing normalised terrain metrics, squashed into [0, 1] by a sigmoid (the labels
are min-max normalised, so the output range is the label range).

The backbone starts from random weights; an optional *local* weights file (a torchvision ResNet18
state dict) may initialise it. Nothing is ever downloaded.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch import nn
from torchvision.models import resnet18

from uavterrain.learn.errors import LearnError

#: widths of the head's layers after the backbone's 512 features
HEAD_WIDTHS = (256, 64)


class ModelError(LearnError, ValueError):
    """The predictor cannot be built: bad arguments or an unusable weights file."""


def select_device() -> torch.device:
    """CUDA when one is present, else the CPU."""
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")


def build_head(in_features: int, outputs: int) -> nn.Sequential:
    """``in_features -> 256 -> 64 -> outputs`` with ReLU between layers (no activation at the end:
    the sigmoid is applied by the model)."""
    layers: list[nn.Module] = []
    width = in_features
    for hidden in HEAD_WIDTHS:
        layers += [nn.Linear(width, hidden), nn.ReLU(inplace=True)]
        width = hidden
    layers.append(nn.Linear(width, outputs))
    return nn.Sequential(*layers)


def load_backbone_weights(backbone: nn.Module, weights_path: str | Path) -> None:
    """Load a local ResNet18 state dict into ``backbone``; its ``fc.*`` entries (ImageNet
    classifier) are ignored because the head replaces them."""
    path = Path(weights_path)
    if not path.is_file():
        raise ModelError(f"backbone weights file {path} does not exist (weights are never "
                         "downloaded: place a torchvision ResNet18 state dict there or set it to "
                         "null)")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # torch raises several unrelated types for a bad file
        raise ModelError(f"cannot read backbone weights {path}: {err}") from err
    if not isinstance(state, dict):
        raise ModelError(f"backbone weights {path} must hold a state dict, "
                         f"got {type(state).__name__}")
    state = {k: v for k, v in state.items() if not k.startswith("fc.")}
    try:
        missing, unexpected = backbone.load_state_dict(state, strict=False)
    except RuntimeError as err:  # shape mismatches raise even when not strict
        raise ModelError(f"backbone weights {path} do not fit ResNet18: {err}") from err
    missing = [k for k in missing if not k.startswith("fc.")]
    if missing or unexpected:
        raise ModelError(f"backbone weights {path} do not fit ResNet18: missing {missing[:5]}, "
                         f"unexpected {list(unexpected)[:5]}")


class TerrainPredictor(nn.Module):
    """ResNet18 + three-layer head + sigmoid.

    ``forward``: images ``(B, 3, H, W)`` float (min-max normalised patches) -> ``(B, outputs)`` in
    [0, 1]. Any ``H, W`` ≥ 32 works (the backbone ends in global average pooling).
    """

    def __init__(self, outputs: int = 1, weights_path: str | Path | None = None) -> None:
        super().__init__()
        if isinstance(outputs, bool) or not isinstance(outputs, int) or outputs < 1:
            raise ModelError(f"outputs must be a positive integer, got {outputs!r}")
        self.outputs = outputs
        backbone = resnet18(weights=None)
        if weights_path is not None:
            load_backbone_weights(backbone, weights_path)
        in_features = backbone.fc.in_features
        backbone.fc = build_head(in_features, outputs)
        self.backbone = backbone

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.backbone(images))

    def logits(self, images: torch.Tensor) -> torch.Tensor:
        """``(B, outputs)`` the values before the sigmoid."""
        return self.backbone(images)

    def rescale_logits(self, scale: np.ndarray, shift: np.ndarray) -> None:
        """Replace each output's logit ``z`` by ``scale·z + shift`` (``(outputs,)`` each).

        The head's last layer gets its rows scaled and its bias moved, so the network is still
        ResNet18, a three-layer head and a sigmoid, now predicting ``sigmoid(scale·z + shift)``.

        >>> model = TerrainPredictor(outputs=2).eval()
        >>> x = torch.rand(4, 3, 32, 32)
        >>> z = model.logits(x).detach()
        >>> model.rescale_logits(np.array([2.0, 0.0]), np.array([-1.0, 0.5]))
        >>> expected = torch.sigmoid(z * torch.tensor([2.0, 0.0]) + torch.tensor([-1.0, 0.5]))
        >>> bool(torch.allclose(model(x), expected, atol=1e-6))
        True
        """
        scale, shift = np.asarray(scale, np.float64), np.asarray(shift, np.float64)
        if scale.shape != (self.outputs,) or shift.shape != (self.outputs,):
            raise ModelError(f"rescale_logits needs one scale and one shift per output "
                             f"({self.outputs}), got shapes {scale.shape} and {shift.shape}")
        if not (np.all(np.isfinite(scale)) and np.all(np.isfinite(shift))):
            raise ModelError(f"rescale_logits got non-finite values: {scale}, {shift}")
        last = self.backbone.fc[-1]
        with torch.no_grad():
            factor = torch.from_numpy(scale).to(last.weight.dtype)
            last.weight.mul_(factor[:, None])
            last.bias.mul_(factor).add_(torch.from_numpy(shift).to(last.bias.dtype))

    def start_at_mean(self, mean: np.ndarray) -> None:
        """Make the network predict ``mean`` ``(outputs,)`` (normalised labels, each in (0, 1))
        for every input: the head's last layer gets zero weights and the bias logit(mean).

        Training then starts from the constant predictor it is scored against. With PyTorch's
        default initialisation the first predictions spread around 0.5 whatever the label mean;
        a short training run (the default profile's 2 epochs, about 90 steps) does not undo all
        of that spread, and what is left is variance that follows no label. While the last
        layer's weights are zero the backbone gets no gradient: the first steps fit the head.

        >>> model = TerrainPredictor(outputs=2)
        >>> model.start_at_mean(np.array([0.25, 0.6]))
        >>> model.eval()(torch.rand(3, 3, 32, 32)).detach().double().numpy().round(6).tolist()
        [[0.25, 0.6], [0.25, 0.6], [0.25, 0.6]]
        """
        mean = np.asarray(mean, dtype=np.float64)
        if mean.shape != (self.outputs,):
            raise ModelError(f"start_at_mean needs one mean per output ({self.outputs}), "
                             f"got shape {mean.shape}")
        if not np.all((mean > 0) & (mean < 1)):
            raise ModelError(f"start_at_mean needs means strictly inside (0, 1) (the sigmoid's "
                             f"range), got {mean.tolist()}")
        last = self.backbone.fc[-1]
        with torch.no_grad():
            last.weight.zero_()
            last.bias.copy_(torch.from_numpy(np.log(mean / (1.0 - mean))).to(last.bias.dtype))
