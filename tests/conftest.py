import gymnasium as gym
import pytest

import midbench  # noqa: F401  (registers the environments)

ENV_IDS = ["MidNav-v0", "MidExplore-v0", "MidPlan-v0"]


@pytest.fixture
def make_env():
    """gym.make that closes what it made when the test ends."""
    made = []

    def make(env_id, **kwargs):
        env = gym.make(env_id, **kwargs)
        made.append(env)
        return env

    yield make
    for env in made:
        env.close()
