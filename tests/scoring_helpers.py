"""Results of made-up agents on the frozen val episodes, for the harness's tests."""

import numpy as np

from midbench.bench import synthetic_episode
from midbench.results import Results, episode_record, expected_episodes


def made_up_results(task: str, agent: str, seeds, mean: float, seed_sd: float = 0.3, episode_sd: float = 1.0,
                    split: str = "val", rng_seed: int = 0) -> Results:
    rng = np.random.default_rng([rng_seed, len(agent), sum(map(ord, agent)), len(task)])
    episodes = []
    for s in seeds:
        effect = mean + rng.normal(0, seed_sd)
        for building, episode_id in expected_episodes(task, split):
            episodes.append(episode_record(s, building, episode_id,
                                           synthetic_episode(task, float(effect + rng.normal(0, episode_sd)), rng)))
    return Results(task, split, agent, episodes, list(seeds))
