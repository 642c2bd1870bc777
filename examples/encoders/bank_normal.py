"""The bank's ``normal`` feature re-expressed as an encoder file.

The same frozen encoder and the same input as ``--agent feature:normal`` (uint8 frames as floats,
not rescaled: the bank's encoders normalise inside), so in fp32 its observations and its first PPO
update equal that agent's (tests/test_encoder_files.py). Copy it to wrap any network of your own
whose weights live in a file.

    midbench train --task MidPlan --agent encoder:examples/encoders/bank_normal.py
"""

import numpy as np
import torch

from midbench.features.bank import shipped_bank
from midbench.features.networks import Encoder

NAME = "bank_normal"


def preprocess(frames: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.ascontiguousarray(frames)).permute(0, 3, 1, 2).float()


def make_encoder() -> torch.nn.Module:
    encoder = Encoder()
    encoder.load_state_dict(torch.load(shipped_bank() / "normal.pt", map_location="cpu", weights_only=True))
    return encoder.eval().requires_grad_(False)
