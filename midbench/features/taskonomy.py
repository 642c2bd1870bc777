"""The ``taskonomy`` bank: the paper's published ResNet-50 feature encoders, from local files.

The weights are the files visualpriors distributes, named ``<feature>_encoder-<sha256>.pth``
(a torch file holding ``{"state_dict": ...}``), in a directory the user gives; nothing is ever
fetched. The file's SHA-256 must match its name. The network is a ResNet-50 trunk whose last two
stages keep 16 x 16 resolution, compressed to 8 channels: 256 x 256 RGB in [-1, 1] -> 8 x 16 x 16,
as in the paper. Module names follow the published state dicts, so they load as they are.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import torch
from torch import nn
from torch.nn import functional

from . import check_feature

TASKONOMY_INPUT = 256


class Bottleneck(nn.Module):
    """ResNet bottleneck (1x1, 3x3, 1x1 convolutions, 4x expansion) with an optional shortcut map."""

    def __init__(self, inplanes: int, planes: int, stride: int = 1, downsample: nn.Module | None = None):
        super().__init__()
        self.conv1 = nn.Conv2d(inplanes, planes, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(planes)
        self.conv2 = nn.Conv2d(planes, planes, 3, stride=stride, padding=1, bias=False)
        self.bn2 = nn.BatchNorm2d(planes)
        self.conv3 = nn.Conv2d(planes, planes * 4, 1, bias=False)
        self.bn3 = nn.BatchNorm2d(planes * 4)
        self.relu = nn.ReLU()
        self.downsample = downsample

    def forward(self, x):
        shortcut = x if self.downsample is None else self.downsample(x)
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.relu(self.bn2(self.conv2(out)))
        return self.relu(self.bn3(self.conv3(out)) + shortcut)


def _stage(inplanes: int, planes: int, blocks: int, stride: int) -> nn.Sequential:
    """A stage whose first block widens the channels and whose last block applies the stride."""
    widen = nn.Sequential(nn.Conv2d(inplanes, planes * 4, 1, bias=False), nn.BatchNorm2d(planes * 4))
    layers = [Bottleneck(inplanes, planes, downsample=widen)]
    layers += [Bottleneck(planes * 4, planes) for _ in range(blocks - 2)]
    subsample = nn.Sequential(nn.MaxPool2d(1, stride=stride)) if stride != 1 else None
    layers.append(Bottleneck(planes * 4, planes, stride, subsample))
    return nn.Sequential(*layers)


class TaskonomyEncoder(nn.Module):
    def __init__(self):
        super().__init__()
        self.conv1 = nn.Conv2d(3, 64, 7, stride=2, bias=False)
        self.bn1 = nn.BatchNorm2d(64)
        self.relu = nn.ReLU()
        self.maxpool = nn.MaxPool2d(3, stride=2, ceil_mode=True)
        self.layer1 = _stage(64, 64, 3, 2)
        self.layer2 = _stage(256, 128, 4, 2)
        self.layer3 = _stage(512, 256, 6, 1)
        self.layer4 = _stage(1024, 512, 3, 1)
        self.compress1 = nn.Conv2d(2048, 8, 3, padding=1, bias=False)
        self.compress_bn = nn.BatchNorm2d(8)
        self.relu1 = nn.ReLU()
        self.groupnorm = nn.GroupNorm(8, 8, affine=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(n, 3, 256, 256) in [-1, 1] -> (n, 8, 16, 16)."""
        x = self.maxpool(self.relu(self.bn1(self.conv1(functional.pad(x, (3, 3, 3, 3))))))
        x = self.layer4(self.layer3(self.layer2(self.layer1(x))))
        return self.groupnorm(self.relu1(self.compress_bn(self.compress1(x))))


def weight_file(directory: Path, name: str) -> Path:
    """The checked ``<name>_encoder-<sha256>.pth`` of ``directory``."""
    matches = sorted(directory.glob(f"{name}_encoder-*.pth"))
    where = f"for feature {name!r} in {directory}"
    if len(matches) != 1:
        found = ", ".join(p.name for p in matches) or "none"
        raise ValueError(f"expected one file {name}_encoder-<sha256>.pth {where}; found {found}")
    path = matches[0]
    expected = path.stem.split("-", 1)[1]
    actual = hashlib.sha256(path.read_bytes()).hexdigest()
    if not actual.startswith(expected) or len(expected) < 8:
        raise ValueError(f"{path.name} {where} has SHA-256 {actual}, which does not match its name")
    return path


def load_encoder(directory: str | Path, name: str) -> TaskonomyEncoder:
    directory = Path(directory)
    if not directory.is_dir():
        raise ValueError(f"taskonomy weight directory {str(directory)!r} does not exist")
    path = weight_file(directory, check_feature(name))
    encoder = TaskonomyEncoder()
    try:
        checkpoint = torch.load(path, map_location="cpu", weights_only=True)
        encoder.load_state_dict(checkpoint["state_dict"])
    except (KeyError, RuntimeError, TypeError, OSError) as error:
        raise ValueError(f"{path.name} for feature {name!r} in {directory} is not a Taskonomy encoder "
                         f"state dict: {error}") from None
    return encoder.eval().requires_grad_(False)


class TaskonomyBank:
    """Same interface as :class:`~midbench.features.bank.FeatureBank`, with the published encoders."""

    def __init__(self, names: list[str], directory: str | Path):
        if not names:
            raise ValueError("a feature bank needs at least one feature")
        self.names = list(names)
        self.encoders = [load_encoder(directory, n) for n in self.names]

    @property
    def channels(self) -> int:
        return 8 * len(self.names)

    @torch.no_grad()
    def encode(self, rgb: np.ndarray) -> np.ndarray:
        x = torch.from_numpy(np.ascontiguousarray(rgb)).permute(0, 3, 1, 2).float()
        x = functional.interpolate(x, size=(TASKONOMY_INPUT, TASKONOMY_INPUT), mode="bilinear", align_corners=False)
        x = x / 127.5 - 1.0
        return torch.cat([encoder(x) for encoder in self.encoders], 1).numpy()
