"""The training envs of a zoo agent: stable-baselines3 vector envs with what the agent sees.

``make_training_env(task, spec, encoder, n_envs, seed)``: ``n_envs`` train-split envs in one
process (``DummyVecEnv``: on two cores a step costs less than a process round trip, see
docs/performance.md), each under ``Monitor`` (episode returns); then

- blind: the frame replaced by zeros (:class:`VecBlind`);
- encoding agents: the frame replaced by ``features``, one batched call of the frozen encoder for
  all envs a step, terminal observations included (:class:`VecEncodeFrames`);
- ``reward_scale`` other than 1: the rewards times it (:class:`VecScaleReward`);
- all: the last :data:`FRAME_STACK` observations stacked (``VecFrameStack``), after encoding, so
  each frame is encoded once;
- bf16 (``channels_last_images``): images stay height x width x channels for the policy
  (``VecTransposeImage(skip=True)``: SB3 would otherwise transpose them, see ``networks.py``).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnvWrapper, VecFrameStack, VecTransposeImage

from midbench.envs.tasks import TASKS
from midbench.features.observation import encode_observations, features_space

from .agents import AgentSpec

FRAME_STACK = 4  # paper
STACK_ORDER = {"features": "first", "rgb": "last", "map": "last", "target": "last"}


class VecEncodeFrames(VecEnvWrapper):
    """``rgb`` -> ``features`` through a frozen encoder, batched over the envs."""

    def __init__(self, venv, encoder):
        self.encoder = encoder
        space = features_space(venv.observation_space, encoder.shape)
        super().__init__(venv, observation_space=space)

    def _encode(self, observations: dict) -> dict:
        return encode_observations(observations, self.encoder)

    def reset(self):
        return self._encode(self.venv.reset())

    def step_wait(self):
        observations, rewards, dones, infos = self.venv.step_wait()
        finished = [i for i, info in enumerate(infos) if "terminal_observation" in info]
        if finished:
            terminal = self._encode({k: np.stack([infos[i]["terminal_observation"][k] for i in finished])
                                     for k in infos[finished[0]]["terminal_observation"]})
            for j, i in enumerate(finished):
                infos[i]["terminal_observation"] = {k: v[j] for k, v in terminal.items()}
        return self._encode(observations), rewards, dones, infos


class VecScaleReward(VecEnvWrapper):
    """The rewards PPO learns from, times ``scale``. It wraps the vector env outside each env's
    ``Monitor``, so the episode returns the curves record stay the env's."""

    def __init__(self, venv, scale: float):
        super().__init__(venv)
        self.scale = scale

    def reset(self):
        return self.venv.reset()

    def step_wait(self):
        observations, rewards, dones, infos = self.venv.step_wait()
        return observations, rewards * self.scale, dones, infos


class VecBlind(VecEnvWrapper):
    """The frame replaced by zeros: the blind control keeps only side information."""

    def __init__(self, venv):
        super().__init__(venv)

    @staticmethod
    def _blind(observations: dict) -> dict:
        return {**observations, "rgb": np.zeros_like(observations["rgb"])}

    def reset(self):
        return self._blind(self.venv.reset())

    def step_wait(self):
        observations, rewards, dones, infos = self.venv.step_wait()
        for info in infos:
            if "terminal_observation" in info:
                info["terminal_observation"] = self._blind(info["terminal_observation"])
        return self._blind(observations), rewards, dones, infos


def make_training_env(task: str, spec: AgentSpec, encoder, n_envs: int, seed: int, split: str = "train",
                      channels_last_images: bool = False, resolution: int = 64, reward_scale: float = 1.0):
    """The training env of a zoo run: ``n_envs`` seeded envs of ``task`` (seeds ``seed * 1000 + rank``),
    rendered at ``resolution``, the agent's view (blind zeros, or frames encoded by ``encoder``), the
    paper's 4-frame stack and the rewards times ``reward_scale``; images get SB3's usual transpose
    unless ``channels_last_images`` (the bf16 path keeps them as rendered)."""

    def make(rank: int):
        def thunk():
            env = Monitor(gym.make(TASKS[task].env_id, split=split, resolution=resolution))
            env.reset(seed=seed * 1000 + rank)
            return env
        return thunk

    venv = DummyVecEnv([make(rank) for rank in range(n_envs)])
    venv.seed(seed * 1000)
    if reward_scale != 1.0:
        venv = VecScaleReward(venv, reward_scale)
    if spec.kind == "blind":
        venv = VecBlind(venv)
    elif spec.encodes:
        venv = VecEncodeFrames(venv, encoder)
    venv = VecFrameStack(venv, FRAME_STACK, channels_order={k: STACK_ORDER[k] for k in venv.observation_space.spaces})
    return VecTransposeImage(venv, skip=True) if channels_last_images else venv


class FrameStacker:
    """The same stacking as ``VecFrameStack`` for a policy run outside its training env: per slot,
    zeros at an episode's start, then the newest observation at the end of the stack. Not SB3's
    ``StackedObservations``: that one is built for a fixed number of envs and a space known up front,
    while the harness's batch of episodes changes size between calls (tested equal to VecFrameStack)."""

    def __init__(self, n_stack: int = FRAME_STACK):
        self.n_stack = n_stack
        self.stacks: dict[str, np.ndarray] | None = None

    def __call__(self, observations: dict, episode_starts: np.ndarray) -> dict:
        n = len(episode_starts)
        if self.stacks is None or len(next(iter(self.stacks.values()))) != n:
            if not np.all(episode_starts):
                raise ValueError("the batch size of a frame stack may change only when every episode starts")
            self.stacks = {k: np.zeros((n, *self._stacked_shape(k, v.shape[1:])), v.dtype)
                           for k, v in observations.items()}
        for key, value in observations.items():
            stack = self.stacks[key]
            stack[np.asarray(episode_starts, bool)] = 0
            axis = 1 if STACK_ORDER[key] == "first" else -1
            width = value.shape[axis]
            stack[:] = np.roll(stack, -width, axis=axis)
            if axis == 1:
                stack[:, -width:] = value
            else:
                stack[..., -width:] = value
        return {k: v.copy() for k, v in self.stacks.items()}

    def _stacked_shape(self, key: str, shape: tuple) -> tuple:
        shape = list(shape)
        shape[0 if STACK_ORDER[key] == "first" else -1] *= self.n_stack
        return tuple(shape)
