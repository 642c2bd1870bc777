"""Observation wrappers that turn the ``rgb`` frame into mid-level features.

``FeatureObservation(env, bank)`` for one env, ``VectorFeatureObservation(envs, bank)`` for a
vector env (one batched call for all sub-envs). The ``rgb`` key is replaced by ``features``
(8 channels per feature, 16 x 16); side observations (``target``, ``map``) pass through. Stack
frames *after* this wrapper, ``FrameStackObservation(FeatureObservation(env, bank), 4)``, so each
frame is encoded once and the stack reuses the earlier frames' features.
"""

from __future__ import annotations

import gymnasium as gym
from gymnasium.vector import VectorObservationWrapper
from gymnasium.vector.utils import batch_space

from .bank import FeatureBank
from .networks import FEATURE_SHAPE
from .observation import encode_observations, features_space


def _shape(bank: FeatureBank) -> tuple[int, int, int]:
    return (bank.channels, *FEATURE_SHAPE[1:])


class FeatureObservation(gym.ObservationWrapper):
    def __init__(self, env: gym.Env, bank: FeatureBank):
        super().__init__(env)
        self.bank = bank
        self.observation_space = features_space(env.observation_space, _shape(bank))

    def observation(self, observation: dict) -> dict:
        batch = encode_observations({k: v[None] for k, v in observation.items()}, self.bank.encode)
        return {k: v[0] for k, v in batch.items()}


class VectorFeatureObservation(VectorObservationWrapper):
    def __init__(self, env, bank: FeatureBank):
        super().__init__(env)
        self.bank = bank
        self.single_observation_space = features_space(env.single_observation_space, _shape(bank))
        self.observation_space = batch_space(self.single_observation_space, env.num_envs)

    def observations(self, observations: dict) -> dict:
        return encode_observations(observations, self.bank.encode)
