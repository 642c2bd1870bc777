"""Training throughput of a zoo agent (``midbench bench-train``), and where its time goes.

For one agent, task and precision: env frames per second of PPO learning (rollouts + updates, no
evaluations), the share of the time in rollouts and in updates, and two comparisons with the same
work done standalone, so a slow stage shows which layer to blame:

- updates: samples per second of PPO's epochs (``n_epochs`` x frames / update time) against the
  same policy's forward, backward and Adam step on a batch of ``batch_size`` synthetic observations;
- env steps: frames per second of the training envs' steps inside the rollouts against the same
  envs stepped with random actions outside PPO.
"""

from __future__ import annotations

import statistics
import time

import numpy as np
import torch

from midbench import precision as numerics
from midbench.envs.tasks import DEFAULT_RESOLUTION

from .agents import parse_agent
from .config import PPOConfig, RunConfig
from .frame_encoder import FrameEncoder
from .train import _new_model
from .vec import make_training_env


def _timed(function, timings: dict, key: str):
    def wrapper(*args, **kwargs):
        start = time.perf_counter()
        try:
            return function(*args, **kwargs)
        finally:
            timings[key] += time.perf_counter() - start
    return wrapper


def training_throughput(task: str, agent: str, frames: int, repeats: int, bank=None, epochs: int = 8,
                        precision: str = "fp32", device: str = "cpu") -> dict:
    """Medians over ``repeats`` runs of ``frames`` frames (see the module docstring for the keys)."""
    spec = parse_agent(agent, seed=0)  # the set of a random_set:k<k> is the one of seed 0
    rows = []
    for repeat in range(repeats):
        config = RunConfig(task=task, agent=agent, seed=repeat, frames=frames, precision=precision, device=device,
                           ppo=PPOConfig(n_epochs=epochs))
        resolved, device = config.compute()
        encoder = FrameEncoder(spec, 0, bank, resolved, device) if spec.encodes else None
        venv = make_training_env(task, spec, encoder, config.ppo.n_envs, repeat,
                                 channels_last_images=resolved == "bf16",
                                 resolution=getattr(encoder, "resolution", DEFAULT_RESOLUTION))
        model = _new_model(config, venv)
        timings = {"rollout": 0.0, "update": 0.0, "env": 0.0}
        model.collect_rollouts = _timed(model.collect_rollouts, timings, "rollout")
        model.train = _timed(model.train, timings, "update")
        envs = venv.unwrapped  # the DummyVecEnv under the wrappers: the envs' own stepping
        envs.step_wait = _timed(envs.step_wait, timings, "env")
        start = time.perf_counter()
        model.learn(total_timesteps=frames)
        elapsed = time.perf_counter() - start
        rows.append({
            "frames_per_second": model.num_timesteps / elapsed,
            "rollout_share": timings["rollout"] / elapsed,
            "update_share": timings["update"] / elapsed,
            "update_samples_per_second": epochs * model.num_timesteps / timings["update"],
            "env_frames_per_second": model.num_timesteps / timings["env"],
            "standalone_update_samples_per_second": standalone_update_rate(model),
            "standalone_env_frames_per_second": standalone_env_rate(envs, frames=min(frames, 2048)),
        })
        venv.close()
    result = {key: statistics.median(row[key] for row in rows) for key in rows[0]}
    return {"precision": resolved, **result}


def _synthetic_batch(space, size: int, rng: np.random.Generator, device) -> dict:
    return {key: torch.as_tensor(rng.integers(0, 256, (size, *box.shape), dtype=np.uint8) if box.dtype == np.uint8
                                 else rng.standard_normal((size, *box.shape), dtype=np.float32), device=device)
            for key, box in space.spaces.items()}


def standalone_update_rate(model, batches: int = 8) -> float:
    """Samples per second of the policy's forward, backward and optimizer step alone (PPO's loss
    shape: policy, value and entropy terms), on batches of the model's ``batch_size``."""
    policy, rng = model.policy, np.random.default_rng(0)
    policy.set_training_mode(True)
    batch = _synthetic_batch(policy.observation_space, model.batch_size, rng, policy.device)
    actions = torch.as_tensor(rng.integers(0, 3, model.batch_size), device=policy.device)

    def step():
        values, log_prob, entropy = policy.evaluate_actions(batch, actions)
        loss = -log_prob.mean() + 0.5 * values.pow(2).mean() - 1e-4 * entropy.mean()
        policy.optimizer.zero_grad()
        with numerics.matrix_kernels(model.precision, policy.device.type):  # as MidBenchPPO.train
            loss.backward()
        torch.nn.utils.clip_grad_norm_(policy.parameters(), 0.5)
        policy.optimizer.step()

    step()  # warm-up: oneDNN picks its kernels on the first call
    start = time.perf_counter()
    for _ in range(batches):
        step()
    return batches * model.batch_size / (time.perf_counter() - start)


def standalone_env_rate(envs, frames: int) -> float:
    """Frames per second of the vector env's own steps with random actions."""
    rng = np.random.default_rng(0)
    envs.reset()
    start = time.perf_counter()
    for _ in range(max(1, frames // envs.num_envs)):
        envs.step(rng.integers(0, 3, envs.num_envs))
    return max(1, frames // envs.num_envs) * envs.num_envs / (time.perf_counter() - start)
