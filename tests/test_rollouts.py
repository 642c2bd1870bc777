"""Long random-action runs: no exception, finite rewards, observations in their space, and the
agent never inside geometry (checked against pybullet and the navigable floor at every step)."""

import numpy as np
import pytest
from conftest import ENV_IDS
from edit_loop import representatives

from midbench.envs.simulator import AGENT_RADIUS


@pytest.mark.parametrize("split", representatives(["train", "test"], keep=["train"]))
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_long_random_run_keeps_every_invariant(env_id, split, make_env):
    env = make_env(env_id, split=split, resolution=32)
    sim = env.unwrapped.sim
    rng = np.random.default_rng(0)
    obs, info = env.reset(seed=0)
    episodes, forward_blocked = 0, 0
    for step in range(2500):
        # Mostly forward, so the agent keeps running into walls and furniture.
        action = int(rng.choice(3, p=[0.7, 0.15, 0.15]))
        before = info["collisions"]
        obs, reward, terminated, truncated, info = env.step(action)
        assert np.isfinite(reward)
        assert env.observation_space.contains(obs)
        x, y, _ = info["pose"]
        assert not sim.collides(x, y), f"agent inside geometry at step {step}: {info['pose']}"
        assert sim.navgrid.floor[sim.navgrid.to_cell([x, y])], "agent off the floor"
        # clearance on the grid agrees with pybullet up to the grid's resolution
        assert sim.navgrid.clearance[sim.navgrid.to_cell([x, y])] > AGENT_RADIUS - 0.15
        forward_blocked += info["collisions"] - before
        if terminated or truncated:
            episodes += 1
            obs, info = env.reset()
    assert forward_blocked > 10  # the run really tested collisions
    assert episodes >= 1
