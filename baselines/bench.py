"""Training throughput of a zoo agent (``midbench bench-train``)."""

from __future__ import annotations

import statistics
import time

from .agents import FrameEncoder, parse_agent
from .train import PPOConfig, RunConfig, _new_model
from .vec import make_training_env


def training_throughput(task: str, agent: str, frames: int, repeats: int, bank=None, epochs: int = 8) -> dict:
    """Env frames per second of PPO learning (rollouts + updates), and the share of each."""
    spec = parse_agent(agent)
    encoder = FrameEncoder(spec, 0, bank) if spec.encodes else None
    rates, rollout_shares = [], []
    for repeat in range(repeats):
        config = RunConfig(task=task, agent=agent, seed=repeat, frames=frames, ppo=PPOConfig(n_epochs=epochs))
        venv = make_training_env(task, spec, encoder, config.ppo.n_envs, repeat)
        model = _new_model(config, venv)
        timings = {"rollout": 0.0, "update": 0.0}
        collect, update = model.collect_rollouts, model.train

        def timed(function, key, timings=timings):
            def wrapper(*args, **kwargs):
                start = time.perf_counter()
                try:
                    return function(*args, **kwargs)
                finally:
                    timings[key] += time.perf_counter() - start
            return wrapper

        model.collect_rollouts, model.train = timed(collect, "rollout"), timed(update, "update")
        start = time.perf_counter()
        model.learn(total_timesteps=frames)
        elapsed = time.perf_counter() - start
        venv.close()
        rates.append(model.num_timesteps / elapsed)
        rollout_shares.append(timings["rollout"] / elapsed)
    share = statistics.median(rollout_shares)
    return {"frames_per_second": statistics.median(rates), "rollout_share": share, "update_share": 1 - share}
