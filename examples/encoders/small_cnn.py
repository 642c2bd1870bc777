"""A small random CNN as an encoder file: three strided convolutions to a 32 x 8 x 8 map.

The smallest example of the format (``midbench.features.encoder_file``): a frozen module from
frames in [0, 1] to a feature map, which the zoo resizes to 16 x 16 and reads with the paper's
feature tower. Its weights are random (seed 0): a cheap control, like ``random_projection``.

    midbench train --task MidNav --agent encoder:examples/encoders/small_cnn.py
"""

import torch
from torch import nn

NAME = "small_cnn"


def make_encoder() -> nn.Module:
    torch.manual_seed(0)
    encoder = nn.Sequential(
        nn.Conv2d(3, 16, 4, stride=2, padding=1), nn.ReLU(),   # 64 -> 32
        nn.Conv2d(16, 32, 4, stride=2, padding=1), nn.ReLU(),  # 32 -> 16
        nn.Conv2d(32, 32, 4, stride=2, padding=1), nn.ReLU(),  # 16 -> 8
    )
    return encoder.requires_grad_(False)
