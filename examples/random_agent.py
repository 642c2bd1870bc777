"""A random agent: uniform over the three actions, the simplest agent file to copy. (The zoo's
`random_actions` control does the same; this file has a name of its own, so its results can be
compared with the reference entries.)

    midbench evaluate examples/random_agent.py --task MidNav --split val

One policy per seed: the seed fixes the agent's random generator, so each seed is reproducible.
"""

import numpy as np

NAME = "uniform_random"
SEEDS = [0, 1, 2]


class RandomAgent:
    def __init__(self, seed: int):
        self.rng = np.random.default_rng(seed)

    def act_batch(self, observations, episode_starts):
        return self.rng.integers(3, size=len(episode_starts))


def make_agent(seed):
    return RandomAgent(seed)
