"""Why a zoo run learns what it learns: two probes of a run directory's checkpoint (issue 37).

    python3 benchmarks/study/diagnose.py gradients RUN_DIR [--rollouts 3]
    python3 benchmarks/study/diagnose.py episodes RUN_DIR [--episodes 80]
    python3 benchmarks/study/diagnose.py privileged [--episodes 80]

``gradients``: for fresh rollouts of the run's own training env (its task, agent and precision,
env seed 77, not the run's), the norm of the gradient that each term of PPO's loss puts on the
shared feature tower: the clipped policy term (at the rollout's own policy, so the ratio is 1), the
value term times ``vf_coef`` and the entropy term times ``ent_coef``, on the first minibatch of
``batch_size``. stable-baselines3 clips the sum of the three to ``max_grad_norm``: where the value
term is many times the policy term, the tower is trained by the value loss alone.

``episodes``: the trained policy on train-split episodes (seeds 7000, 7001, ...; actions sampled
from its distribution with a generator of its own): the share of
each action, the entropy of its action distribution on its own observations, and for goal-reaching
tasks the success rate by the start's geodesic distance and its detour (geodesic over straight
line). A policy that has collapsed onto one action, or succeeds only where it starts on the goal,
shows here.

``privileged``: what a memoryless straight-line policy can reach on MidNav's train episodes (the
same seeds as ``episodes``): an agent that knows where the crate is (no image) turns toward it,
walks, and takes the scripted agent's random detour (3-12 turns left, 5-14 steps) when a forward
move is blocked. Not a bound on what a learner can do, a yardstick for "fits its building".
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F

import midbench  # noqa: F401  (registers the environments)
from midbench import precision as numerics
from midbench.baselines.agents import parse_agent
from midbench.baselines.ppo import MidBenchPPO
from midbench.baselines.vec import make_training_env
from midbench.baselines.zoo_agent import ACTION_MEANINGS, load_run
from midbench.envs.tasks import TASKS

PROBE_ENV_SEED = 77


def gradient_norms(run_dir: Path, rollouts: int) -> list[dict]:
    """One row a rollout: the gradient norm of each loss term on the feature tower."""
    config = json.loads((run_dir / "config.json").read_text())
    precision, spec = config["compute"]["precision"], parse_agent(config["agent"])
    if spec.encodes:
        raise SystemExit(f"{run_dir}: gradients probes the image towers of scratch and blind runs only")
    venv = make_training_env(config["task"], spec, None, config["ppo"]["n_envs"], PROBE_ENV_SEED,
                             channels_last_images=precision == "bf16")
    model = MidBenchPPO.load(run_dir / "model.zip", env=venv, device="cpu")
    rows = []
    model.train = lambda: rows.append(_terms(model))  # the rollout is probed instead of learned from
    for _ in range(rollouts):
        model.learn(model.n_steps * model.n_envs, reset_num_timesteps=False)
    venv.close()
    return rows


def _terms(model: MidBenchPPO) -> dict:
    if model.precision != "fp32":
        model._recompute_old_log_probs()
    policy = model.policy
    tower = [p for p in policy.features_extractor.parameters() if p.requires_grad]
    batch = next(model.rollout_buffer.get(model.batch_size))
    with numerics.matrix_kernels(model.precision, "cpu"):
        values, log_prob, entropy = policy.evaluate_actions(batch.observations, batch.actions.long().flatten())
        advantages = (batch.advantages - batch.advantages.mean()) / (batch.advantages.std() + 1e-8)
        ratio = torch.exp(log_prob - batch.old_log_prob)
        clip = model.clip_range(1.0)
        terms = {"policy": -torch.min(advantages * ratio, advantages * torch.clamp(ratio, 1 - clip, 1 + clip)).mean(),
                 "value x vf_coef": model.vf_coef * F.mse_loss(batch.returns, values.flatten()),
                 "entropy x ent_coef": -model.ent_coef * entropy.mean()}
        norms = {}
        for name, loss in terms.items():
            grads = torch.autograd.grad(loss, tower, retain_graph=True, allow_unused=True)
            norms[name] = float(torch.sqrt(sum((g.float() ** 2).sum() for g in grads if g is not None)))
    return {**norms, "value / policy": norms["value x vf_coef"] / max(norms["policy"], 1e-12),
            "returns SD": float(batch.returns.std())}


def episode_probe(run_dir: Path, episodes: int) -> dict:
    agent = load_run(run_dir)
    task = json.loads((run_dir / "config.json").read_text())["task"]
    env = gym.make(TASKS[task].env_id, split="train")
    probabilities, actions, starts = [], [], []
    rng = np.random.default_rng(0)
    for index in range(episodes):
        observation, info = env.reset(seed=7000 + index)
        first, done = np.array([True]), False
        start = (info.get("geodesic_distance"), info.get("distance_to_goal"))
        while not done:
            distribution = agent.probabilities({key: value[None] for key, value in observation.items()}, first)[0]
            action = int(rng.choice(len(distribution), p=distribution / distribution.sum()))
            probabilities.append(distribution)
            observation, _, terminated, truncated, info = env.step(action)
            actions.append(action)
            first, done = np.array([False]), terminated or truncated
        starts.append((*start, info.get("success")))
    env.close()
    p = np.array(probabilities)
    entropy = -(p * np.log(np.clip(p, 1e-12, 1))).sum(1)
    summary = {"episodes": episodes, "steps": len(actions),
               "action shares": {name: float(np.mean(np.array(actions) == i)) for i, name in enumerate(ACTION_MEANINGS)},
               "entropy median": float(np.median(entropy)), "entropy q10, q90": [float(q) for q in np.quantile(entropy, [0.1, 0.9])],
               "uniform entropy": math.log(len(ACTION_MEANINGS))}
    if TASKS[task].goal_reaching:
        geodesic, straight, success = (np.array(column, float) for column in zip(*starts))
        summary["success"] = float(success.mean())
        summary["success by geodesic start distance (m)"] = _buckets(geodesic, success, (0, 1, 2, 3, math.inf))
        summary["success by detour (geodesic / straight line)"] = _buckets(
            geodesic / np.maximum(straight, 0.05), success, (0, 1.3, 2, math.inf))
    return summary


def privileged_probe(episodes: int) -> dict:
    env = gym.make(TASKS["MidNav"].env_id, split="train")
    rng = np.random.default_rng(0)
    success, direct = [], []
    for index in range(episodes):
        _, info = env.reset(seed=7000 + index)
        world, detour, done = env.unwrapped, [], False
        direct.append(info["geodesic_distance"] / max(info["distance_to_goal"], 0.05) < 1.3)
        while not done:
            pose = world.pose
            if detour:
                action = detour.pop(0)
            else:
                bearing = math.atan2(world.crate_xy[1] - pose.y, world.crate_xy[0] - pose.x) - pose.yaw
                bearing = (bearing + math.pi) % (2 * math.pi) - math.pi
                action = 0 if abs(bearing) <= 0.12 else (1 if bearing > 0 else 2)  # forward, left, right
            before = (pose.x, pose.y)
            _, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
            if action == 0 and not detour and (world.pose.x, world.pose.y) == before:
                detour = [1] * int(rng.integers(3, 13)) + [0] * int(rng.integers(5, 15))
        success.append(float(info["success"]))
    env.close()
    success, direct = np.array(success), np.array(direct)
    return {"episodes": episodes, "success": float(success.mean()),
            "success with a detour of at most 1.3x": float(success[direct].mean()) if direct.any() else None,
            "success with more": float(success[~direct].mean()) if (~direct).any() else None}


def _buckets(values: np.ndarray, success: np.ndarray, edges) -> dict:
    out = {}
    for low, high in zip(edges, edges[1:]):
        inside = (values >= low) & (values < high)
        out[f"[{low:g}, {high:g})"] = {"episodes": int(inside.sum()),
                                       "success": float(success[inside].mean()) if inside.any() else None}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="probe", required=True)
    gradients = sub.add_parser("gradients", help="the loss terms' gradient norms on the feature tower")
    gradients.add_argument("run_dir", type=Path)
    gradients.add_argument("--rollouts", type=int, default=3)
    episodes = sub.add_parser("episodes", help="the policy's actions, entropy and successes on train episodes")
    episodes.add_argument("run_dir", type=Path)
    episodes.add_argument("--episodes", type=int, default=80)
    privileged = sub.add_parser("privileged", help="a crate-seeking agent that knows where the crate is, on MidNav train")
    privileged.add_argument("--episodes", type=int, default=80)
    args = parser.parse_args()
    torch.set_num_threads(1)
    if args.probe == "gradients":
        for row in gradient_norms(args.run_dir, args.rollouts):
            print("  ".join(f"{k} {v:.4g}" for k, v in row.items()))
    elif args.probe == "episodes":
        print(json.dumps(episode_probe(args.run_dir, args.episodes), indent=1))
    else:
        print(json.dumps(privileged_probe(args.episodes), indent=1))


if __name__ == "__main__":
    main()
