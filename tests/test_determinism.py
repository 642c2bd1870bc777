"""Same seed, same episode, same bytes: within a process, across processes, across renderers' calls."""

import subprocess
import sys

import pytest
from conftest import ENV_IDS
from edit_loop import representatives

ROLLOUT = """
import hashlib, sys
import gymnasium as gym
import numpy as np
import midbench

def digest(env_id, split, seed, steps=150):
    env = gym.make(env_id, split=split, resolution=32)
    env.action_space.seed(seed)
    h = hashlib.sha256()
    obs, info = env.reset(seed=seed)
    for _ in range(steps):
        for key in sorted(obs):
            h.update(np.ascontiguousarray(obs[key]).tobytes())
        h.update(np.asarray(info["pose"]).tobytes())
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        h.update(np.float64(reward).tobytes())
        if terminated or truncated:
            obs, info = env.reset()
    env.close()
    return h.hexdigest()
"""


def _digest_in_subprocess(env_id, split, seed):
    code = ROLLOUT + f"\nprint(digest({env_id!r}, {split!r}, {seed}))"
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()[-1]


@pytest.mark.parametrize("env_id", representatives(ENV_IDS, keep=["MidNav-v0"]))
def test_same_seed_same_bytes_in_two_processes(env_id):
    namespace = {}
    exec(ROLLOUT, namespace)
    here = namespace["digest"](env_id, "train", 7)
    assert _digest_in_subprocess(env_id, "train", 7) == here
    assert _digest_in_subprocess(env_id, "train", 7) == here
    assert namespace["digest"](env_id, "train", 8) != here


def test_frozen_episodes_are_the_same_in_two_processes():
    namespace = {}
    exec(ROLLOUT, namespace)
    assert _digest_in_subprocess("MidNav-v0", "test", 3) == namespace["digest"]("MidNav-v0", "test", 3)


def test_episode_index_picks_the_frozen_episode(make_env):
    env = make_env("MidPlan-v0", split="test")
    _, info_a = env.reset(options={"episode_index": 17})
    _, info_b = env.reset(seed=123, options={"episode_index": 17})
    assert info_a["episode_id"] == info_b["episode_id"] == "large_test_00/017"
    assert (info_a["pose"] == info_b["pose"]).all()
