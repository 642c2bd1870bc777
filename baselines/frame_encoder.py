"""Frames -> the policy's ``features`` for the zoo agents that encode (:class:`FrameEncoder`):
frozen bank features, a random projection, pixels (:func:`pixels`), or a user's encoder file."""

from __future__ import annotations

import numpy as np
import torch
from torch.nn import functional

from midbench.features.bank import encode_frames, frozen_encoder
from midbench.features.encoder_file import DEFAULT_RESOLUTION, load_encoder_file
from midbench.features.networks import FEATURE_SHAPE

from .agents import RANDOM_PROJECTION_SEED, AgentSpec


def pixels(rgb: np.ndarray) -> np.ndarray:
    """(n, H, W, 3) uint8 -> (n, 8, 16, 16) float32: area-downsampled RGB twice and grey twice."""
    x = torch.from_numpy(np.ascontiguousarray(rgb)).permute(0, 3, 1, 2).float() / 127.5 - 1.0
    small = functional.adaptive_avg_pool2d(x, 16)
    grey = small.mean(1, keepdim=True)
    return torch.cat([small, small, grey, grey], 1).numpy()


class FrameEncoder:
    """Frames -> the policy's ``features`` for the agents that encode: a bank of frozen features,
    a random projection, pixels, or an encoder file. One batched call per step for all envs; the
    frozen encoders run in the run's precision (:mod:`midbench.precision`) on its device. ``shape``
    is what the policy sees per frame, ``resolution`` the frame size the envs render for it."""

    def __init__(self, spec: AgentSpec, seed: int, bank_dir=None, precision: str = "fp32", device: str = "cpu"):
        self.spec, self.precision, self.device = spec, precision, device
        self.random_projection_seed = None
        self.encoder_file = None
        self.bank_weights: dict[str, str] | None = None  # features: each one's weights file's SHA-256
        self.resolution = DEFAULT_RESOLUTION
        if spec.kind == "encoder":
            self.encoder_file = load_encoder_file(spec.encoder, device)
            self.channels, self.resolution = self.encoder_file.shape[0], self.encoder_file.resolution
        elif spec.kind == "features":
            from midbench.features.bank import FeatureBank

            bank = FeatureBank(list(spec.features), bank_dir, precision, device)
            self.encoders, self.channels = bank.encoders, bank.channels
            self.bank_weights = bank.weights_sha256()
        elif spec.kind == "random_projection":
            from midbench.features.networks import random_projection

            self.random_projection_seed = RANDOM_PROJECTION_SEED + seed
            self.encoders = [frozen_encoder(random_projection(self.random_projection_seed), precision, device)]
            self.channels = FEATURE_SHAPE[0]
        elif spec.kind == "pixels":
            self.channels = 8
        else:
            raise ValueError(f"agent {spec.name!r} does not encode frames")
        self.shape = self.encoder_file.shape if self.encoder_file else (self.channels, *FEATURE_SHAPE[1:])

    def __call__(self, rgb: np.ndarray) -> np.ndarray:
        if self.encoder_file is not None:
            return self.encoder_file.encode(rgb, self.precision, self.device)
        if self.spec.kind == "pixels":
            return pixels(rgb)
        return encode_frames(self.encoders, rgb, self.precision, self.device)
