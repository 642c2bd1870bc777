import os

# One torch thread here and in every process a test starts: the suite runs beside its own servers
# and worker processes on a 2-core machine, where torch's default of a thread a core makes every
# process fight the others (5-6x slower than one thread each, issue 39).
os.environ.setdefault("OMP_NUM_THREADS", "1")

import gymnasium as gym  # noqa: E402
import pytest  # noqa: E402
import torch  # noqa: E402

import midbench  # noqa: F401, E402  (registers the environments)

torch.set_num_threads(int(os.environ["OMP_NUM_THREADS"]))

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
