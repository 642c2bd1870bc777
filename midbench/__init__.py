"""MidBench: do mid-level visual representations help visuomotor policies learn and generalize?

Importing this package registers the three environments with gymnasium:

    import gymnasium as gym
    env = gym.make("midbench:MidNav-v0")   # the "midbench:" prefix imports this package

It also tells glibc's allocator to keep freed memory for reuse (:mod:`midbench.allocator`).
"""

from importlib.metadata import PackageNotFoundError, version

from gymnasium.envs.registration import register, registry

from .allocator import keep_freed_memory

try:
    __version__ = version("midbench")
except PackageNotFoundError:  # running from a source tree that was not installed
    __version__ = "0.0.0"

from midbench.envs.tasks import TASKS

keep_freed_memory()  # why: midbench/allocator.py

ENV_IDS = tuple(spec.env_id for spec in TASKS.values())

for _spec in TASKS.values():
    if _spec.env_id not in registry:
        register(id=_spec.env_id, entry_point=_spec.entry_point, max_episode_steps=_spec.max_episode_steps)
