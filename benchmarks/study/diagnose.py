"""Why a zoo run learns what it learns: two probes of a run directory's checkpoint and a yardstick (issue 37).

    python3 benchmarks/study/diagnose.py gradients RUN_DIR [--rollouts 3]
    python3 benchmarks/study/diagnose.py episodes RUN_DIR [--episodes 80]
    python3 benchmarks/study/diagnose.py seeker [--task MidNav|MidPlan] [--episodes 80]
        [--detour scripted|stack|none] [--sighted] [--search-turn P]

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

``seeker``: what a memoryless straight-line policy can reach on a task's train episodes (the same
seeds as ``episodes``): an agent that knows where the goal is (MidNav's crate, MidPlan's target)
turns toward it and walks, and when a forward move is blocked takes a detour: the scripted agent's
random one (3-12 turns left, then 5-14 steps), ``stack`` (3 turns, 3 steps: short enough that the
4-frame stack still shows the collision, so a memoryless policy can make it), or none.
``--sighted`` (MidNav) knows the crate's bearing only while the crate is in one of its last 4
frames and otherwise searches: the yardstick of a memoryless image policy that recognises the
crate perfectly. Not bounds on what a learner can do: yardsticks for "fits its building".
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
from midbench.envs.buildings import SEMANTIC_CLASSES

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


DETOURS = ("scripted", "stack", "none")  # what the seeker does after a blocked forward move


def _detour(kind: str, rng: np.random.Generator) -> list[int]:
    if kind == "scripted":  # examples/scripted_agent.py's: 3-12 turns left, then 5-14 steps
        return [1] * int(rng.integers(3, 13)) + [0] * int(rng.integers(5, 15))
    return [1] * 3 + [0] * 3 if kind == "stack" else []  # "stack": short enough for 4 stacked frames to show


def seeker_probe(task: str, episodes: int, detour: str = "scripted", sighted: bool = False,
                 search_turn: float = 1.0) -> dict:
    """A straight-line seeker on ``task``'s train episodes: it turns toward the goal (MidNav's crate,
    MidPlan's target) and walks, taking ``detour`` when a forward move is blocked. ``sighted``
    (MidNav): it knows the crate's bearing only while the crate is in one of the last 4 frames (the
    policy's frame stack) and otherwise searches, turning left with probability ``search_turn``."""
    if detour not in DETOURS:
        raise ValueError(f"detour {detour!r} is not allowed; allowed: {', '.join(DETOURS)}")
    if sighted and task != "MidNav":
        raise ValueError("sighted seeks MidNav's crate only")
    env = gym.make(TASKS[task].env_id, split="train")
    crate_class = SEMANTIC_CLASSES.index("crate")
    rng = np.random.default_rng(0)
    success, returns, direct, in_view = [], [], [], []
    for index in range(episodes):
        _, info = env.reset(seed=7000 + index)
        world, planned, done, seen, total = env.unwrapped, [], False, [], 0.0
        goal = world.crate_xy if task == "MidNav" else world.goal
        direct.append(info["geodesic_distance"] / max(info["distance_to_goal"], 0.05) < 1.3)
        while not done:
            pose = world.pose
            if sighted:
                seen = (seen + [bool((world.render_labels()["segment_semantic"] == crate_class).any())])[-4:]
                in_view.append(seen[-1])
            if planned:
                action = planned.pop(0)
            elif sighted and not any(seen):
                action = 1 if rng.random() < search_turn else 0
            else:
                bearing = math.atan2(goal[1] - pose.y, goal[0] - pose.x) - pose.yaw
                bearing = (bearing + math.pi) % (2 * math.pi) - math.pi
                action = 0 if abs(bearing) <= 0.12 else (1 if bearing > 0 else 2)  # forward, left, right
            before = (pose.x, pose.y)
            _, reward, terminated, truncated, info = env.step(action)
            done, total = terminated or truncated, total + reward
            if action == 0 and not planned and (world.pose.x, world.pose.y) == before:
                planned = _detour(detour, rng)
        success.append(float(info["success"]))
        returns.append(total)
    env.close()
    success, direct = np.array(success), np.array(direct)
    summary = {"task": task, "episodes": episodes, "detour": detour, "success": float(success.mean()),
               "return": float(np.mean(returns)),
               "success with a detour of at most 1.3x": float(success[direct].mean()) if direct.any() else None,
               "success with more": float(success[~direct].mean()) if (~direct).any() else None}
    if sighted:
        summary["steps with the crate in view"] = float(np.mean(in_view))
    return summary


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
    seeker = sub.add_parser("seeker", help="a straight-line seeker that knows where the goal is, on train episodes")
    seeker.add_argument("--task", choices=("MidNav", "MidPlan"), default="MidNav")
    seeker.add_argument("--episodes", type=int, default=80)
    seeker.add_argument("--detour", choices=DETOURS, default="scripted", help="what it does after a blocked forward move")
    seeker.add_argument("--sighted", action="store_true", help="MidNav: it knows where the crate is only while it sees it")
    seeker.add_argument("--search-turn", type=float, default=1.0,
                        help="--sighted: the probability of turning left while it sees no crate (else forward)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    if args.probe == "gradients":
        for row in gradient_norms(args.run_dir, args.rollouts):
            print("  ".join(f"{k} {v:.4g}" for k, v in row.items()))
    elif args.probe == "episodes":
        print(json.dumps(episode_probe(args.run_dir, args.episodes), indent=1))
    else:
        print(json.dumps(seeker_probe(args.task, args.episodes, args.detour, args.sighted, args.search_turn), indent=1))


if __name__ == "__main__":
    main()
