"""The bank's one encoder architecture (RGB 64 x 64 -> 8 x 16 x 16, as the paper's features) and
the small readout heads that train it, one head per kind of target.

The encoder ends in a parameter-free normalisation (zero mean, unit variance over each frame's
map), so every feature, the random projection included, reaches a policy at the same scale.
"""

from __future__ import annotations

import torch
from torch import nn

FEATURE_SHAPE = (8, 16, 16)
INPUT_SIZE = 64


class Residual(nn.Module):
    """x + conv(relu(conv(x))): two 3 x 3 convolutions with one dilation, no normalisation inside
    (GroupNorm inside the blocks is slow on the CPU in bf16)."""

    def __init__(self, channels: int, dilation: int):
        super().__init__()
        self.body = nn.Sequential(
            nn.Conv2d(channels, channels, 3, padding=dilation, dilation=dilation), nn.ReLU(),
            nn.Conv2d(channels, channels, 3, padding=dilation, dilation=dilation),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.relu(x + self.body(x))


DILATIONS = (1, 2, 4)  # the residual blocks at 16 x 16: receptive field 122 pixels, the whole frame


class Encoder(nn.Module):
    """Two strided convolutions to 32 x 16 x 16, three dilated residual blocks, a 1 x 1
    convolution to the 8 feature maps and a parameter-free normalisation (65k parameters)."""

    def __init__(self):
        super().__init__()
        self.net = nn.Sequential(
            nn.Conv2d(3, 16, 4, stride=2, padding=1), nn.ReLU(),  # 32 x 32
            nn.Conv2d(16, 32, 4, stride=2, padding=1), nn.ReLU(),  # 16 x 16
            *(Residual(32, d) for d in DILATIONS),
            nn.Conv2d(32, FEATURE_SHAPE[0], 1),
            nn.GroupNorm(1, FEATURE_SHAPE[0], affine=False),
        )

    def forward(self, rgb: torch.Tensor) -> torch.Tensor:
        """uint8 or [0, 255] float frames (n, 3, 64, 64) -> features (n, 8, 16, 16)."""
        return self.net(rgb.float() / 127.5 - 1.0)


def parameter_count(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


def receptive_field(encoder: Encoder) -> int:
    """The side in input pixels of what one output unit sees, from the convolutions' kernels,
    strides and dilations (every layer of the encoder is one of those or pointwise)."""
    size, jump = 1, 1
    for layer in encoder.modules():
        if isinstance(layer, nn.Conv2d):
            size += (layer.kernel_size[0] - 1) * layer.dilation[0] * jump
            jump *= layer.stride[0]
    return size


def readout(kind: str, channels: int) -> nn.Module:
    """A head from features to a target: 32 x 32 maps for dense kinds, a vector otherwise."""
    c = FEATURE_SHAPE[0]
    if kind in ("dense", "dense_classes"):
        return nn.Sequential(
            nn.Conv2d(c, 32, 3, padding=1), nn.ReLU(), nn.Upsample(scale_factor=2),
            nn.Conv2d(32, 32, 3, padding=1), nn.ReLU(), nn.Conv2d(32, channels, 1),
        )
    return nn.Sequential(
        nn.Conv2d(c, 16, 3, stride=2, padding=1), nn.ReLU(), nn.Flatten(),
        nn.Linear(16 * 8 * 8, 128), nn.ReLU(), nn.Linear(128, channels),
    )


def class_weights(kind: str, targets: torch.Tensor, channels: int) -> torch.Tensor | None:
    """Loss weights that give every class the same total weight in the training targets: the val
    and test buildings mix room types and objects in other proportions than the two train buildings,
    so a head should not learn the train buildings' priors. None for regression kinds."""
    if kind in ("classes", "dense_classes"):
        counts = torch.bincount(targets.reshape(-1), minlength=channels).double()
        return (counts.sum() / (channels * counts.clamp(min=1))).float()
    if kind == "multilabel":
        positive = targets.reshape(-1, channels).double().mean(0).clamp(1e-3, 1 - 1e-3)
        return ((1 - positive) / positive).float()  # pos_weight: positives weigh as much as negatives
    return None


def loss_fn(kind: str, weights: torch.Tensor | None = None):
    if kind in ("dense", "vector"):
        return nn.functional.l1_loss
    if kind == "multilabel":
        return lambda logits, y: nn.functional.binary_cross_entropy_with_logits(logits, y, pos_weight=weights)
    return lambda logits, y: nn.functional.cross_entropy(logits, y, weight=weights)  # classes, dense_classes


def _balanced_error(predicted: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """1 - mean recall over the classes present in ``y`` (a constant guess scores 1 - 1/classes)."""
    classes = torch.unique(y)
    recalls = torch.stack([(predicted[y == c] == c).float().mean() for c in classes])
    return 1 - recalls.mean()


def _balanced_multilabel_error(logits: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """1 - mean over labels of (true-positive rate + true-negative rate) / 2, over the labels with
    both values in ``y`` (a constant guess scores 0.5)."""
    predicted = logits > 0
    positive = y > 0.5
    scores = [((predicted[:, k] & positive[:, k]).float().sum() / positive[:, k].sum()
               + (~predicted[:, k] & ~positive[:, k]).float().sum() / (~positive[:, k]).sum()) / 2
              for k in range(y.shape[1]) if 0 < positive[:, k].sum() < len(y)]
    return 1 - torch.stack(scores).mean()


def error_fn(kind: str):
    """The held-out score of a head's predictions on a whole scoring set, lower is better: L1 for
    maps and vectors; for classes (per pixel for dense classes) the balanced error rate, and for
    multi-label the balanced error averaged over labels. Balanced, because class priors differ
    between buildings (the train buildings have no living room, the val buildings do): a plain error
    rate would reward guessing the most common class rather than seeing it."""
    if kind in ("dense", "vector"):
        return nn.functional.l1_loss
    if kind == "multilabel":
        return _balanced_multilabel_error
    return lambda logits, y: _balanced_error(logits.argmax(1), y)


def random_projection(seed: int) -> Encoder:
    """A randomly initialised, frozen encoder of the bank's architecture (its seed recorded by callers)."""
    generator_state = torch.random.get_rng_state()
    torch.manual_seed(seed)
    encoder = Encoder().eval().requires_grad_(False)
    torch.random.set_rng_state(generator_state)
    return encoder
