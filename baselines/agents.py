"""The zoo's agent names and what each one sees (the leaderboard shows the same names).

- ``scratch``: AtariNet on the RGB frames, trained from scratch.
- ``blind``: as scratch, but the frame is all zeros (side information, the map or target, kept).
- ``random_projection``: a randomly initialised, frozen encoder of the bank's architecture
  (its seed: :data:`RANDOM_PROJECTION_SEED` + the run's seed, recorded in the run's config).
- ``pixels``: the frame downsampled to 16 x 16, 8 channels (RGB twice and grey twice, in [-1, 1]),
  so the feature readout sees the same shape as one feature.
- ``random_actions``: uniform over the actions; nothing is trained.
- ``feature:<name>``: one frozen feature of the bank.
- ``max_coverage:k<k>``: the max-coverage set of k features (on the bank's transfer matrix when
  it is shipped, Taskonomy's affinities otherwise; the run's config records which).
- ``random_set:k<k>:s<seed>``: k features drawn at random with that seed.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np
import torch
from torch.nn import functional

from midbench.features import FEATURES, check_feature
from midbench.features.bank import encode_frames, frozen_encoder

FIXED = ("scratch", "blind", "random_projection", "pixels", "random_actions")
RANDOM_PROJECTION_SEED = 10_000
ALLOWED = ("scratch, blind, random_projection, pixels, random_actions, feature:<name>, max_coverage:k<k>, "
           "random_set:k<k>:s<seed>")


@dataclass(frozen=True)
class AgentSpec:
    name: str
    kind: str  # "scratch", "blind", "random_projection", "pixels", "random_actions" or "features"
    features: tuple[str, ...] = ()

    @property
    def trains(self) -> bool:
        return self.kind != "random_actions"

    @property
    def encodes(self) -> bool:
        """Whether frames go through a frozen encoder before the policy (the feature readout)."""
        return self.kind in ("features", "random_projection", "pixels")


def parse_agent(name: str, affinity: str = "auto") -> AgentSpec:
    """The spec of a zoo agent name; ValueError naming what is allowed."""
    if name in FIXED:
        return AgentSpec(name, name)
    if name.startswith("feature:"):
        try:
            return AgentSpec(name, "features", (check_feature(name.split(":", 1)[1]),))
        except ValueError as error:
            raise ValueError(f"agent {name!r}: {error}") from None
    if match := re.fullmatch(r"max_coverage:k([1-9][0-9]*)", name):
        return AgentSpec(name, "features", max_coverage_set(int(match.group(1)), affinity))
    if match := re.fullmatch(r"random_set:k([1-9][0-9]*):s([0-9]+)", name):
        k, seed = int(match.group(1)), int(match.group(2))
        if k > len(FEATURES):
            raise ValueError(f"agent {name!r}: k = {k} is more than the bank's {len(FEATURES)} features")
        chosen = np.random.default_rng(seed).choice(len(FEATURES), size=k, replace=False)
        return AgentSpec(name, "features", tuple(FEATURES[i] for i in sorted(chosen)))
    raise ValueError(f"agent {name!r} is not a zoo agent; allowed: {ALLOWED}")


def max_coverage_set(k: int, affinity: str = "auto") -> tuple[str, ...]:
    from midbench.features import affinity as affinities
    from midbench.features.selection import select

    if affinity == "auto":
        affinity = "midbench" if affinities.midbench_available() else "taskonomy"
    table = affinities.load(affinity)
    return tuple(select(table.transfers(), table.sources, table.targets, k).features)


def pixels(rgb: np.ndarray) -> np.ndarray:
    """(n, H, W, 3) uint8 -> (n, 8, 16, 16) float32: area-downsampled RGB twice and grey twice."""
    x = torch.from_numpy(np.ascontiguousarray(rgb)).permute(0, 3, 1, 2).float() / 127.5 - 1.0
    small = functional.adaptive_avg_pool2d(x, 16)
    grey = small.mean(1, keepdim=True)
    return torch.cat([small, small, grey, grey], 1).numpy()


class FrameEncoder:
    """Frames -> the policy's ``features`` for the agents that encode: a bank of frozen features,
    a random projection, or pixels. One batched call per step for all envs; the frozen encoders run
    in the run's precision (:mod:`midbench.precision`) on its device."""

    def __init__(self, spec: AgentSpec, seed: int, bank_dir=None, precision: str = "fp32", device: str = "cpu"):
        self.spec, self.precision, self.device = spec, precision, device
        self.random_projection_seed = None
        if spec.kind == "features":
            from midbench.features.bank import FeatureBank

            bank = FeatureBank(list(spec.features), bank_dir, precision, device)
            self.encoders, self.channels = bank.encoders, bank.channels
        elif spec.kind == "random_projection":
            from midbench.features.networks import FEATURE_SHAPE, random_projection

            self.random_projection_seed = RANDOM_PROJECTION_SEED + seed
            self.encoders = [frozen_encoder(random_projection(self.random_projection_seed), precision, device)]
            self.channels = FEATURE_SHAPE[0]
        elif spec.kind == "pixels":
            self.channels = 8
        else:
            raise ValueError(f"agent {spec.name!r} does not encode frames")

    def __call__(self, rgb: np.ndarray) -> np.ndarray:
        if self.spec.kind == "pixels":
            return pixels(rgb)
        return encode_frames(self.encoders, rgb, self.precision, self.device)
