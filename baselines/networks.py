"""The paper's policy towers as stable-baselines3 feature extractors (supplement, "Architectures",
"Adapting Atari-Net for Mid-Level Features", "Incorporating Side Information").

Observations reach the extractor stacked over the last 4 frames (``VecFrameStack``) and, for image
keys, channel-first and scaled to [0, 1] by stable-baselines3:

- ``rgb`` (12 x 64 x 64, scratch and blind): AtariNet, conv 32 8x8/4 -> conv 64 4x4/2 -> conv 32
  3x3/1 (32 x 4 x 4 at 64 x 64), then FC 512.
- ``features`` (4 x 8k x 16 x 16: k frozen features, or pixels, or a random projection): the feature
  readout, conv 32 4x4/2 (32 x 7 x 7, the shape of AtariNet's last map at the paper's 84 x 84),
  then FC 1024 -> FC 512.
- ``map`` (MidExplore, 4 x 64 x 64): its own AtariNet conv tower, concatenated with the visual
  tower's map before the FC layers.
- ``target`` (MidPlan, 4 x 3 values): each value tiled as a constant plane and appended to the
  channels before the last conv layer.

The policy and value heads are linear on the 512 outputs (``net_arch=[]``).
"""

from __future__ import annotations

import torch
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

FC_OUT = 512


def atari_convs(in_channels: int, last_in_extra: int = 0) -> tuple[nn.Sequential, nn.Sequential]:
    """AtariNet's convolutions split before the last one (where target planes are appended)."""
    first = nn.Sequential(nn.Conv2d(in_channels, 32, 8, stride=4), nn.ReLU(),
                          nn.Conv2d(32, 64, 4, stride=2), nn.ReLU())
    last = nn.Sequential(nn.Conv2d(64 + last_in_extra, 32, 3, stride=1), nn.ReLU())
    return first, last


def _flat_size(module: nn.Module, shape) -> int:
    with torch.no_grad():
        return int(module(torch.zeros(1, *shape)).flatten(1).shape[1])


class MidBenchExtractor(BaseFeaturesExtractor):
    """One visual tower (AtariNet on ``rgb`` or the feature readout on ``features``), the map tower
    when there is a ``map``, target planes when there is a ``target``; FC layers to 512."""

    def __init__(self, observation_space: spaces.Dict):
        super().__init__(observation_space, FC_OUT)
        keys = set(observation_space.spaces)
        self.visual = "features" if "features" in keys else "rgb"
        visual = observation_space["features" if self.visual == "features" else "rgb"].shape
        self.has_target, self.has_map = "target" in keys, "map" in keys
        extra = observation_space["target"].shape[0] if self.has_target else 0
        if self.visual == "rgb":
            self.before_last, self.last = atari_convs(visual[0], extra)
            hidden = [FC_OUT]
        else:
            self.before_last = nn.Identity()
            self.last = nn.Sequential(nn.Conv2d(visual[0] + extra, 32, 4, stride=2), nn.ReLU())
            hidden = [1024, FC_OUT]
        flat = _flat_size(lambda x: self._visual_map(x, None), visual)
        if self.has_map:
            first, last = atari_convs(observation_space["map"].shape[0])
            self.map_tower = nn.Sequential(first, last)
            flat += _flat_size(self.map_tower, observation_space["map"].shape)
        layers, width = [], flat
        for size in hidden:
            layers += [nn.Linear(width, size), nn.ReLU()]
            width = size
        self.fc = nn.Sequential(*layers)

    def _visual_map(self, x: torch.Tensor, target: torch.Tensor | None) -> torch.Tensor:
        x = self.before_last(x)
        if self.has_target:
            target = torch.zeros(x.shape[0], self.last[0].in_channels - x.shape[1]) if target is None else target
            x = torch.cat([x, target[:, :, None, None].expand(-1, -1, *x.shape[2:])], 1)
        return self.last(x).flatten(1)

    def forward(self, observations: dict) -> torch.Tensor:
        parts = [self._visual_map(observations[self.visual], observations.get("target"))]
        if self.has_map:
            parts.append(self.map_tower(observations["map"]).flatten(1))
        return self.fc(torch.cat(parts, 1))
