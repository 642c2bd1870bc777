"""The bank's ``normal`` encoder with its 8 x 16 x 16 map pooled 2 x 2 and flattened to a 512-D
vector (a ResNet's width): the encoder cost of ``feature:normal``, read by the vector (MLP) tower
instead of the map tower. The input of the speed comparison in README.md here."""

import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "examples" / "encoders"))
from bank_normal import make_encoder as bank_normal  # noqa: E402
from bank_normal import preprocess  # noqa: E402, F401

NAME = "normal_vector"


def make_encoder() -> torch.nn.Module:
    return torch.nn.Sequential(bank_normal(), torch.nn.AvgPool2d(2), torch.nn.Flatten())
