"""MidBench: do mid-level visual representations help visuomotor policies learn and generalize?

Importing this package registers the three environments with gymnasium:

    import gymnasium as gym
    env = gym.make("midbench:MidNav-v0")   # the "midbench:" prefix imports this package
"""

from importlib.metadata import PackageNotFoundError, version

from gymnasium.envs.registration import register, registry

try:
    __version__ = version("midbench")
except PackageNotFoundError:  # running from a source tree that was not installed
    __version__ = "0.0.0"

ENV_IDS = ("MidNav-v0", "MidExplore-v0", "MidPlan-v0")
_ENTRY_POINTS = {
    "MidNav-v0": ("midbench.envs.nav:MidNavEnv", 400),
    "MidExplore-v0": ("midbench.envs.explore:MidExploreEnv", 1000),
    "MidPlan-v0": ("midbench.envs.plan:MidPlanEnv", 400),
}

for _env_id, (_entry_point, _steps) in _ENTRY_POINTS.items():
    if _env_id not in registry:
        register(id=_env_id, entry_point=_entry_point, max_episode_steps=_steps)
