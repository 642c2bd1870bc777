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


class Encoder(nn.Module):
    def __init__(self):
        super().__init__()
        self.net = nn.Sequential(
            nn.Conv2d(3, 16, 4, stride=2, padding=1), nn.ReLU(),  # 32 x 32
            nn.Conv2d(16, 32, 4, stride=2, padding=1), nn.ReLU(),  # 16 x 16
            nn.Conv2d(32, 32, 3, padding=1), nn.ReLU(),
            nn.Conv2d(32, FEATURE_SHAPE[0], 1),
            nn.GroupNorm(1, FEATURE_SHAPE[0], affine=False),
        )

    def forward(self, rgb: torch.Tensor) -> torch.Tensor:
        """uint8 or [0, 255] float frames (n, 3, 64, 64) -> features (n, 8, 16, 16)."""
        return self.net(rgb.float() / 127.5 - 1.0)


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


def loss_fn(kind: str):
    if kind in ("dense", "vector"):
        return nn.functional.l1_loss
    if kind == "multilabel":
        return nn.functional.binary_cross_entropy_with_logits
    return nn.functional.cross_entropy  # classes, dense_classes


def error_fn(kind: str):
    """The held-out score of a head's predictions, lower is better: L1 for maps and vectors, the
    error rate for classes (per pixel for dense classes), the Hamming error for multi-label."""
    if kind in ("dense", "vector"):
        return nn.functional.l1_loss
    if kind == "multilabel":
        return lambda logits, y: ((logits > 0).float() - y).abs().mean()
    return lambda logits, y: (logits.argmax(1) != y).float().mean()


def random_projection(seed: int) -> Encoder:
    """A randomly initialised, frozen encoder of the bank's architecture (its seed recorded by callers)."""
    generator_state = torch.random.get_rng_state()
    torch.manual_seed(seed)
    encoder = Encoder().eval().requires_grad_(False)
    torch.random.set_rng_state(generator_state)
    return encoder
