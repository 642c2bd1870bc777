"""Observation wrappers that turn the ``rgb`` frame into mid-level features.

``FeatureObservation(env, bank)`` for one env, ``VectorFeatureObservation(envs, bank)`` for a
vector env (one batched call for all sub-envs). The ``rgb`` key is replaced by ``features``
(8 channels per feature, 16 x 16); side observations (``target``, ``map``) pass through. Stack
frames *after* this wrapper, ``FrameStackObservation(FeatureObservation(env, bank), 4)``, so each
frame is encoded once and the stack reuses the earlier frames' features.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import VectorObservationWrapper
from gymnasium.vector.utils import batch_space

from .bank import FeatureBank


def _feature_space(space: spaces.Dict, bank: FeatureBank) -> spaces.Dict:
    if "rgb" not in space.spaces:
        raise ValueError(f"the observation space has no 'rgb' key to encode; it has {sorted(space.spaces)}")
    features = spaces.Box(-np.inf, np.inf, (bank.channels, 16, 16), np.float32)
    return spaces.Dict({"features": features, **{k: v for k, v in space.spaces.items() if k != "rgb"}})


class FeatureObservation(gym.ObservationWrapper):
    def __init__(self, env: gym.Env, bank: FeatureBank):
        super().__init__(env)
        self.bank = bank
        self.observation_space = _feature_space(env.observation_space, bank)

    def observation(self, observation: dict) -> dict:
        rest = {k: v for k, v in observation.items() if k != "rgb"}
        return {"features": self.bank.encode(observation["rgb"][None])[0], **rest}


class VectorFeatureObservation(VectorObservationWrapper):
    def __init__(self, env, bank: FeatureBank):
        super().__init__(env)
        self.bank = bank
        self.single_observation_space = _feature_space(env.single_observation_space, bank)
        self.observation_space = batch_space(self.single_observation_space, env.num_envs)

    def observations(self, observations: dict) -> dict:
        rest = {k: v for k, v in observations.items() if k != "rgb"}
        return {"features": self.bank.encode(observations["rgb"]), **rest}
