"""A bank of frozen feature encoders: load them, and encode frames in batches.

``FeatureBank(["normal", "depth_zbuffer"])`` loads ``<feature>.pt`` files written by
``midbench features train`` from ``directory`` (by default the bank shipped in the package,
``midbench/data/bank``). Encoders are frozen: evaluation mode, no parameter requires a gradient,
and every call runs under ``torch.no_grad``. ``precision="bf16"`` runs them under bf16 autocast on
channels_last tensors (:mod:`midbench.precision`); ``device`` is where they run.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np
import torch
from torch.nn import functional

from .. import precision as numerics
from . import check_feature
from .networks import FEATURE_SHAPE, INPUT_SIZE, Encoder


def shipped_bank() -> Path:
    return Path(str(resources.files("midbench"))) / "data" / "bank"


class FeatureBank:
    """Frozen bank encoders for ``names``, loaded from ``directory`` (the shipped bank by default), in
    ``precision`` on ``device``; :meth:`encode` maps uint8 frames (n, H, W, 3) to float32 features
    (n, 8 x len(names), 16, 16), the features' maps concatenated in the order of ``names``."""

    def __init__(self, names: list[str], directory: str | Path | None = None, precision: str = "fp32",
                 device: str = "cpu"):
        if not names:
            raise ValueError("a feature bank needs at least one feature")
        self.names = [check_feature(n) for n in names]
        self.directory = Path(directory) if directory is not None else shipped_bank()
        self.precision, self.device = precision, device
        self.encoders = [frozen_encoder(self._load(n), precision, device) for n in self.names]

    def _load(self, name: str) -> Encoder:
        path = self.directory / f"{name}.pt"
        if not path.is_file():
            raise ValueError(f"no weights for feature {name!r}: {path.name} is not in {self.directory} "
                             "(train them with `midbench features train`)")
        encoder = Encoder()
        try:
            encoder.load_state_dict(torch.load(path, map_location="cpu", weights_only=True))
        except (RuntimeError, OSError, ValueError) as error:
            raise ValueError(f"{path} does not hold {name!r} encoder weights of this bank's architecture: "
                             f"{error}") from None
        return encoder.eval().requires_grad_(False)

    def weights_sha256(self) -> dict[str, str]:
        """Each feature's weights file by its SHA-256: what a run records to refuse another bank."""
        from .encoder_file import file_sha256

        return {n: file_sha256(self.directory / f"{n}.pt") for n in self.names}

    @property
    def channels(self) -> int:
        return FEATURE_SHAPE[0] * len(self.names)

    def encode(self, rgb: np.ndarray) -> np.ndarray:
        """Frames (n, H, W, 3) uint8 -> features (n, 8 x features, 16, 16) float32."""
        return encode_frames(self.encoders, rgb, self.precision, self.device)


def frozen_encoder(encoder: Encoder, precision: str = "fp32", device: str = "cpu") -> Encoder:
    """A frozen encoder on ``device`` in the layout and weight type of ``precision`` (bf16 weights
    in bf16: what autocast would compute from float32 ones, without casting at every call)."""
    return numerics.frozen(numerics.prepare(encoder.to(device), precision), precision)


@torch.no_grad()
def encode_frames(encoders: list[Encoder], rgb: np.ndarray, precision: str = "fp32", device: str = "cpu") -> np.ndarray:
    """Frames (n, H, W, 3) uint8, resized to the encoders' 64 x 64 when needed, through each
    frozen encoder (on ``device``, in ``precision``); the maps concatenated: (n, 8 x encoders, 16, 16)
    float32."""
    x = torch.from_numpy(np.ascontiguousarray(rgb)).to(device).permute(0, 3, 1, 2).float()
    if x.shape[-1] != INPUT_SIZE or x.shape[-2] != INPUT_SIZE:
        x = functional.interpolate(x, size=(INPUT_SIZE, INPUT_SIZE), mode="area")
    x = numerics.layout(x, precision)
    with numerics.autocast(precision, x.device.type):
        maps = torch.cat([encoder(x) for encoder in encoders], 1)
    return maps.float().cpu().numpy()
