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
- ``features`` as a vector (4 x D: an encoder file's vector output, :mod:`midbench.features.encoder_file`):
  an MLP, FC 1024 -> FC 512, with the target values (if any) appended to its input.
- ``target`` (MidPlan, 4 x 3 values): each value tiled as a constant plane and appended to the
  channels before the last conv layer (appended as values to a vector input).

The policy and value heads are linear on the 512 outputs (``net_arch=[]``).

Precision (:mod:`midbench.precision`): in ``fp32`` the extractor is stable-baselines3's usual one
(images transposed to channel-first by SB3's ``VecTransposeImage`` and scaled to [0, 1] by its
preprocessing). In ``bf16`` the training env keeps images height x width x channels (the renderer's
layout, which is channels_last once viewed as n x c x h x w, so no transpose is ever paid),
:class:`MidBenchPolicy` hands the extractor the raw observations, and the extractor converts them
in one pass to bf16 (images scaled there), runs its layers under autocast and returns float32 to
the heads.
"""

from __future__ import annotations

import torch
from gymnasium import spaces
from stable_baselines3.common.policies import MultiInputActorCriticPolicy
from stable_baselines3.common.preprocessing import is_image_space, is_image_space_channels_first
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from midbench import precision as numerics

FC_OUT = 512


def atari_convs(in_channels: int, last_in_extra: int = 0) -> tuple[nn.Sequential, nn.Sequential]:
    """AtariNet's convolutions split before the last one (where target planes are appended)."""
    first = nn.Sequential(nn.Conv2d(in_channels, 32, 8, stride=4), nn.ReLU(),
                          nn.Conv2d(32, 64, 4, stride=2), nn.ReLU())
    last = nn.Sequential(nn.Conv2d(64 + last_in_extra, 32, 3, stride=1), nn.ReLU())
    return first, last


def channel_first_shape(space: spaces.Box) -> tuple[int, ...]:
    """(c, h, w) of an observation that is an image in either layout, else its shape."""
    if is_image_space(space) and not is_image_space_channels_first(space):
        height, width, channels = space.shape
        return channels, height, width
    return space.shape


def _flat_size(module: nn.Module, shape) -> int:
    with torch.no_grad():
        return int(module(torch.zeros(1, *shape)).flatten(1).shape[1])


class MidBenchExtractor(BaseFeaturesExtractor):
    """One visual tower (AtariNet on ``rgb`` or the feature readout on ``features``), the map tower
    when there is a ``map``, target planes when there is a ``target``; FC layers to 512."""

    def __init__(self, observation_space: spaces.Dict, precision: str = "fp32"):
        super().__init__(observation_space, FC_OUT)
        if precision not in ("fp32", "bf16"):
            raise ValueError(f"extractor precision {precision!r} is not allowed; allowed: fp32, bf16")
        self.precision = precision
        keys = set(observation_space.spaces)
        self.images = {k for k in keys if is_image_space(observation_space[k])}
        self.channels_last_images = {k for k in self.images if not is_image_space_channels_first(observation_space[k])}
        if self.channels_last_images and precision == "fp32":
            raise ValueError(f"fp32 extractor got height x width x channel images {sorted(self.channels_last_images)}; "
                             "in fp32 SB3 transposes images to channel-first (VecTransposeImage)")
        self.visual = "features" if "features" in keys else "rgb"
        visual = channel_first_shape(observation_space[self.visual])
        self.has_target, self.has_map = "target" in keys, "map" in keys
        extra = observation_space["target"].shape[0] if self.has_target else 0
        self.vector = len(visual) == 1  # an encoder file's vector features: an MLP, the target appended
        if self.visual == "rgb":
            self.before_last, self.last = atari_convs(visual[0], extra)
            hidden = [FC_OUT]
        elif self.vector:
            self.before_last, self.last = nn.Identity(), nn.Identity()
            self.target_width = extra
            hidden = [1024, FC_OUT]
        else:
            self.before_last = nn.Identity()
            self.last = nn.Sequential(nn.Conv2d(visual[0] + extra, 32, 4, stride=2), nn.ReLU())
            hidden = [1024, FC_OUT]
        flat = _flat_size(lambda x: self._visual_map(x, None), visual)
        if self.has_map:
            first, last = atari_convs(channel_first_shape(observation_space["map"])[0])
            self.map_tower = nn.Sequential(first, last)
            flat += _flat_size(self.map_tower, channel_first_shape(observation_space["map"]))
        layers, width = [], flat
        for size in hidden:
            layers += [nn.Linear(width, size), nn.ReLU()]
            width = size
        self.fc = nn.Sequential(*layers)

    def _visual_map(self, x: torch.Tensor, target: torch.Tensor | None) -> torch.Tensor:
        if self.vector:
            if self.has_target:
                target = torch.zeros(x.shape[0], self.target_width) if target is None else target
                x = torch.cat([x, target.to(x.dtype)], 1)
            return x
        x = self.before_last(x)
        if self.has_target:
            target = torch.zeros(x.shape[0], self.last[0].in_channels - x.shape[1]) if target is None else target
            x = torch.cat([x, target.to(x.dtype)[:, :, None, None].expand(-1, -1, *x.shape[2:])], 1)
        return self.last(x).flatten(1)

    def forward(self, observations: dict) -> torch.Tensor:
        if self.precision == "fp32":
            return self._forward(observations)
        with numerics.autocast(self.precision, self.fc[0].weight.device.type):
            return self._forward(self._to_bf16(observations)).float()

    def _to_bf16(self, raw: dict) -> dict:
        """Raw observations -> bf16: images (uint8, unscaled, n x h x w x c) become n x c x h x w
        views in channels_last memory scaled to [0, 1]; other maps (the features) keep their layout."""
        converted = {}
        for key, x in raw.items():
            if key in self.channels_last_images:
                x = x.permute(0, 3, 1, 2).to(torch.bfloat16)  # a channels_last view: no copy but the cast
            elif x.dim() == 4:
                x = x.to(torch.bfloat16)  # float32 features: the cast is a new tensor
            converted[key] = x.mul_(1 / 255) if key in self.images else x
        return converted

    def _forward(self, observations: dict) -> torch.Tensor:
        parts = [self._visual_map(observations[self.visual], observations.get("target"))]
        if self.has_map:
            parts.append(self.map_tower(observations["map"]).flatten(1))
        return self.fc(torch.cat(parts, 1))


class Float32Head(nn.Module):
    """A policy or value head that runs in float32 even inside an autocast region."""

    def __init__(self, head: nn.Module):
        super().__init__()
        self.head = head

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        with torch.autocast(x.device.type, enabled=False):
            return self.head(x.float())


class MidBenchPolicy(MultiInputActorCriticPolicy):
    """stable-baselines3's actor-critic with :class:`MidBenchExtractor`. In bf16 the extractor gets
    the observations as they come from the buffer (no float32 copy of the images first), the
    AtariNet towers' weights are channels_last (set after SB3's orthogonal initialisation, so both
    precisions start from the same weights; the small feature readout is faster in the default
    layout), and the heads are :class:`Float32Head`, so a caller may hold one autocast region over
    many calls (``MidBenchPPO`` does over a rollout) without the heads leaving float32.

    One observation path: every entry point (``forward``, ``evaluate_actions``, ``get_distribution``,
    ``predict_values``, ``predict``/``_predict``) reaches the towers through :meth:`extract_features`,
    so images are scaled exactly once in either precision: by SB3's ``preprocess_obs`` in fp32, by
    the extractor in bf16. (SB3's own ``get_distribution`` and ``predict_values`` call the base
    class's ``extract_features``, which preprocesses; in bf16 that scaled images twice, and the
    study-2.0 board was scored on black frames: issue 37.) In bf16 the policy is also built with
    ``normalize_images=False``, so any SB3 path that still preprocesses only casts images to float:
    the extractor's one scaling is then the same numbers (0-255 are exact in bf16)."""

    def __init__(self, *args, **kwargs):
        if (kwargs.get("features_extractor_kwargs") or {}).get("precision") == "bf16":
            kwargs["normalize_images"] = False  # the bf16 extractor scales images itself
        super().__init__(*args, **kwargs)

    def _build(self, lr_schedule) -> None:
        super()._build(lr_schedule)
        extractor = self.features_extractor
        if getattr(extractor, "precision", "fp32") == "bf16":
            if extractor.visual == "rgb":
                numerics.prepare(extractor, "bf16")
            elif extractor.has_map:
                numerics.prepare(extractor.map_tower, "bf16")
            self.action_net, self.value_net = Float32Head(self.action_net), Float32Head(self.value_net)

    def extract_features(self, obs, features_extractor=None):
        """The one way from observations to the 512 features (see the class docstring)."""
        extractor = self.features_extractor if features_extractor is None else features_extractor
        if getattr(extractor, "precision", "fp32") == "fp32":
            return super().extract_features(obs, features_extractor)
        return extractor(obs)

    def get_distribution(self, obs):
        features = self.extract_features(obs, self.pi_features_extractor)
        return self._get_action_dist_from_latent(self.mlp_extractor.forward_actor(features))

    def predict_values(self, obs):
        features = self.extract_features(obs, self.vf_features_extractor)
        return self.value_net(self.mlp_extractor.forward_critic(features))
