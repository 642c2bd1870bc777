"""Why a zoo run learns what it learns: two probes of a run directory's checkpoint, a yardstick and
a test of the learner (issue 37).

    python3 benchmarks/study/diagnose.py gradients RUN_DIR [--rollouts 3]
    python3 benchmarks/study/diagnose.py episodes RUN_DIR [--episodes 80]
    python3 benchmarks/study/diagnose.py seeker [--task MidNav|MidPlan] [--episodes 80]
        [--detour scripted|stack|observed|none] [--sighted] [--search-turn P]
    python3 benchmarks/study/diagnose.py clone [--detour stack|observed] [--demo-frames 20480] [--epochs 15]
        [--dagger 2] [--dagger-epochs 5] [--value-on-tower] [--critic-warmup F] [--clone-file PT]
        [--frames 81920] [--every 20480] [--episodes 40] [--ppo FIELD=VALUE ...] [--noise DRAWS] [--out FILE]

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
4-frame stack still shows the collision, so a memoryless policy can make it), ``observed`` (the
same detour decided from blind's 4 stacked targets alone, :func:`observed_detour`: a policy of
exactly what blind sees), or none.
``--sighted`` (MidNav) knows the crate's bearing only while the crate is in one of its last 4
frames and otherwise searches: the yardstick of a memoryless image policy that recognises the
crate perfectly. Not bounds on what a learner can do: yardsticks for "fits its building".

``clone``: does PPO keep a good policy it is given? MidPlan blind (the zoo's network and PPO, fields
of ``PPOConfig`` set by ``--ppo``; precision as ``midbench train`` resolves it) is first fitted by
behaviour cloning to the seeker acting in the run's own training envs (so the stacked targets are
exactly what the policy sees), its value head to the discounted returns, then refitted on the states
its own mistakes lead to, labelled by the seeker following along (DAgger); then PPO trains
it on, and every ``--every`` frames it plays the seeker's first ``--episodes`` train episodes. If
PPO keeps the clone's success, what the learner misses from scratch is exploration; if PPO loses
it, the update itself is at fault. ``--frames 0`` fits the clone and stops; ``--value-on-tower``
lets the value loss train the shared tower too, as PPO's loss does.
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import asdict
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
                             channels_last_images=precision == "bf16",
                             reward_scale=config["ppo"].get("reward_scale", 1.0))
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


def play(agent, task: str, episodes: int, greedy: bool = False) -> tuple[list[dict], np.ndarray]:
    """The agent on train-split episodes (seeds 7000, 7001, ...; actions sampled from its distribution
    with a generator of its own, or its most probable action where ``greedy``): one record an
    episode, and every step's action distribution."""
    env = gym.make(TASKS[task].env_id, split="train")
    probabilities, records = [], []
    rng = np.random.default_rng(0)
    for index in range(episodes):
        observation, info = env.reset(seed=7000 + index)
        first, done, total = np.array([True]), False, 0.0
        record = {"geodesic": info.get("geodesic_distance"), "straight": info.get("distance_to_goal"), "actions": []}
        while not done:
            distribution = agent.probabilities({key: value[None] for key, value in observation.items()}, first)[0]
            action = int(distribution.argmax() if greedy else rng.choice(len(distribution),
                                                                          p=distribution / distribution.sum()))
            probabilities.append(distribution)
            observation, reward, terminated, truncated, info = env.step(action)
            record["actions"].append(action)
            first, done, total = np.array([False]), terminated or truncated, total + reward
        records.append({**record, "success": info.get("success"), "return": total, "collisions": info["collisions"]})
    env.close()
    return records, np.array(probabilities)


def _entropy(probabilities: np.ndarray) -> np.ndarray:
    return -(probabilities * np.log(np.clip(probabilities, 1e-12, 1))).sum(1)


def episode_probe(run_dir: Path, episodes: int) -> dict:
    task = json.loads((run_dir / "config.json").read_text())["task"]
    records, probabilities = play(load_run(run_dir), task, episodes)
    actions = np.concatenate([r["actions"] for r in records])
    entropy = _entropy(probabilities)
    summary = {"episodes": episodes, "steps": len(actions),
               "action shares": {name: float(np.mean(actions == i)) for i, name in enumerate(ACTION_MEANINGS)},
               "entropy median": float(np.median(entropy)), "entropy q10, q90": [float(q) for q in np.quantile(entropy, [0.1, 0.9])],
               "uniform entropy": math.log(len(ACTION_MEANINGS))}
    if TASKS[task].goal_reaching:
        geodesic, straight, success = (np.array([r[key] for r in records], float)
                                       for key in ("geodesic", "straight", "success"))
        summary["success"] = float(success.mean())
        summary["success by geodesic start distance (m)"] = _buckets(geodesic, success, (0, 1, 2, 3, math.inf))
        summary["success by detour (geodesic / straight line)"] = _buckets(
            geodesic / np.maximum(straight, 0.05), success, (0, 1.3, 2, math.inf))
    return summary


DETOURS = ("scripted", "stack", "observed", "none")  # what the seeker does after a blocked forward move
HOMING_TOLERANCE = 0.12  # rad: the seekers walk when the goal's bearing is within it, else turn toward it


def _home(bearing: float) -> int:
    return 0 if abs(bearing) <= HOMING_TOLERANCE else (1 if bearing > 0 else 2)  # forward, left, right


def _detour(kind: str, rng: np.random.Generator) -> list[int]:
    if kind == "scripted":  # examples/scripted_agent.py's: 3-12 turns left, then 5-14 steps
        return [1] * int(rng.integers(3, 13)) + [0] * int(rng.integers(5, 15))
    return [1] * 3 + [0] * 3 if kind == "stack" else []  # "stack": short enough for 4 stacked frames to show


def _check_seeker(task: str, detour: str, sighted: bool) -> None:
    if detour not in DETOURS:
        raise ValueError(f"detour {detour!r} is not allowed; allowed: {', '.join(DETOURS)}")
    if sighted and task != "MidNav":
        raise ValueError("sighted seeks MidNav's crate only")
    if detour == "observed" and task != "MidPlan":
        raise ValueError("the observed detour decides from MidPlan's stacked targets: MidPlan only")


def observed_detour(target: np.ndarray) -> int:
    """The ``stack`` detour decided from blind's own observation alone, the 4 stacked MidPlan
    targets ([r, cos, sin] each, oldest first; zeros before the episode's start): three left turns
    after a blocked step (two equal targets in a row), three steps with the target on the right
    after three left turns; otherwise homing. A memoryless policy of what blind sees: what blind
    could reach, were it to learn exactly this."""
    frames = np.asarray(target, float).reshape(-1, 3)
    moves = []  # the last three transitions, oldest first: "blocked", "left", "right" or "forward"
    for before, after in zip(frames, frames[1:]):
        if before[0] <= 0:  # before the episode's start
            moves.append("start")
        elif np.array_equal(before, after):
            moves.append("blocked")
        elif before[0] == after[0]:  # turning in place leaves the distance exactly as it was
            turn = math.atan2(after[2], after[1]) - math.atan2(before[2], before[1])
            moves.append("left" if (turn + math.pi) % (2 * math.pi) - math.pi < 0 else "right")
        else:
            moves.append("forward")
    bearing = math.atan2(frames[-1][2], frames[-1][1])
    if "blocked" in moves:
        return 1  # the first three moves after a blocked step are left turns
    lefts = next((i for i, move in enumerate(moves) if move != "left"), len(moves))
    if bearing < -HOMING_TOLERANCE and lefts and all(move == "forward" for move in moves[lefts:]):
        return 0  # left turns, then steps, with the target on the right: homing never walks so; the detour does
    return _home(bearing)


class Seeker:
    """The yardstick's policy for one episode: it turns toward the goal (MidNav's crate, MidPlan's
    target) and walks, taking ``detour`` after a blocked forward move. ``sighted`` (MidNav): it
    knows the crate's bearing only while the crate is in one of its last 4 frames and otherwise
    searches, turning left with probability ``search_turn``. Call :meth:`act` before each step and
    :meth:`stepped` after it (not after the step that ends the episode)."""

    def __init__(self, world, detour: str, rng: np.random.Generator, sighted: bool = False, search_turn: float = 1.0):
        task = type(world).task_spec.name
        _check_seeker(task, detour, sighted)
        self.world, self.detour, self.rng, self.sighted, self.search_turn = world, detour, rng, sighted, search_turn
        self.goal = world.crate_xy if task == "MidNav" else world.goal
        self.planned: list[int] = []
        self.seen: list[bool] = []
        self.targets = [np.zeros(3, np.float32)] * 3  # "observed": the stack, as blind's frame stack starts
        self.action, self.before = None, None

    def act(self) -> int:
        pose = self.world.pose
        if self.sighted:
            labels = self.world.render_labels()["segment_semantic"]
            self.seen = (self.seen + [bool((labels == SEMANTIC_CLASSES.index("crate")).any())])[-4:]
        if self.detour == "observed":
            self.targets = [*self.targets[-3:], self.world._side_observation()["target"]]
            action = observed_detour(np.concatenate(self.targets))
        elif self.planned:
            action = self.planned.pop(0)
        elif self.sighted and not any(self.seen):
            action = 1 if self.rng.random() < self.search_turn else 0
        else:
            bearing = math.atan2(self.goal[1] - pose.y, self.goal[0] - pose.x) - pose.yaw
            action = _home((bearing + math.pi) % (2 * math.pi) - math.pi)
        self.action, self.before = action, (pose.x, pose.y)
        return action

    def stepped(self, done_instead: int | None = None) -> None:
        """After the step; ``done_instead``: the action taken, where another policy acted."""
        action = self.action if done_instead is None else done_instead
        blocked = action == 0 and (self.world.pose.x, self.world.pose.y) == self.before
        if blocked and not self.planned:
            self.planned = _detour(self.detour, self.rng)


def seeker_probe(task: str, episodes: int, detour: str = "scripted", sighted: bool = False,
                 search_turn: float = 1.0) -> dict:
    """The :class:`Seeker` on ``task``'s train episodes (seeds 7000, 7001, ...)."""
    _check_seeker(task, detour, sighted)
    env = gym.make(TASKS[task].env_id, split="train")
    rng = np.random.default_rng(0)
    success, returns, direct, in_view = [], [], [], []
    for index in range(episodes):
        _, info = env.reset(seed=7000 + index)
        seeker, done, total = Seeker(env.unwrapped, detour, rng, sighted, search_turn), False, 0.0
        direct.append(info["geodesic_distance"] / max(info["distance_to_goal"], 0.05) < 1.3)
        while not done:
            action = seeker.act()
            in_view += seeker.seen[-1:]
            _, reward, terminated, truncated, info = env.step(action)
            done, total = terminated or truncated, total + reward
            seeker.stepped()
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


CLONE_SEED = 3001  # the clone probe's PPO seed: apart from the pilot's (1001, 1002) and the search's (2001, 2002)


def demonstrations(model, detour: str, frames: int, policy_acts: bool = False, round_: int = 0) -> dict:
    """The :class:`Seeker`'s actions in ``model``'s own training envs (MidPlan blind), with the
    stacked targets the policy sees and the discounted returns to go (``gamma`` of the model) of
    what was done. Steps of each env's last, unfinished episode are left out. ``policy_acts``
    (DAgger): the model's policy acts, sampling, and the seeker, following along, labels the
    states it leads to (a clone's mistakes take it where the seeker never goes)."""
    venv = model.get_env()
    worlds = [monitor.unwrapped for monitor in venv.unwrapped.envs]
    rng = np.random.default_rng([1, round_])
    observations = venv.reset()
    seekers = [Seeker(world, detour, rng) for world in worlds]
    targets, labels, rewards, dones, success = [], [], [], [], []
    for _ in range(frames // venv.num_envs):
        label = np.array([seeker.act() for seeker in seekers])
        if observations["rgb"].any():
            raise ValueError("demonstrations are for blind agents: the frames must be zeros")
        targets.append(observations["target"].copy())
        labels.append(label)
        action = model.predict(observations)[0] if policy_acts else label
        observations, reward, done, infos = venv.step(action)
        rewards.append(reward)
        dones.append(done)
        for i, world in enumerate(worlds):
            if done[i]:
                seekers[i] = Seeker(world, detour, rng)
                success.append(infos[i]["success"])
            else:
                seekers[i].stepped(int(action[i]))
    returns, kept = returns_to_go(np.array(rewards), np.array(dones, bool), model.gamma)
    return {"target": np.array(targets)[kept], "actions": np.array(labels)[kept], "returns": returns[kept],
            "episodes": len(success), "success": float(np.mean(success)) if success else None}


def returns_to_go(rewards: np.ndarray, dones: np.ndarray, gamma: float) -> tuple[np.ndarray, np.ndarray]:
    """Discounted returns to go of steps x envs rewards, restarting after each done; and which
    steps belong to a finished episode (those after an env's last done have no return yet)."""
    returns, running = np.zeros(rewards.shape), np.zeros(rewards.shape[1])
    finished, kept = np.zeros(rewards.shape[1], bool), np.zeros(rewards.shape, bool)
    for t in reversed(range(len(rewards))):
        finished |= dones[t]
        running = rewards[t] + gamma * running * ~dones[t]
        returns[t], kept[t] = running, finished
    return returns, kept


def behaviour_clone(model, demos: dict, epochs: int, value_on_tower: bool = False, learning_rate: float = 1e-3,
                    batch_size: int = 256) -> dict:
    """Fit ``model``'s policy to the demonstrations by cross-entropy on 90 % of them, and its value
    to their returns; the greedy action's accuracy, the negative log-likelihood and the value's R^2
    on the 10 % held out. The value loss trains the value head only, on the policy's features; with
    ``value_on_tower`` it trains the shared tower as well, weighted by ``vf_coef`` as in PPO's loss
    (on MidPlan blind that slows the cross-entropy's fit: PROTOCOL.md, "Behaviour clones of the seeker")."""
    policy, rng = model.policy, np.random.default_rng(2)
    zeros = torch.zeros(model.observation_space["rgb"].shape)
    order = rng.permutation(len(demos["actions"]))
    held, fit = order[: len(order) // 10], order[len(order) // 10:]

    def forward(index):
        targets = torch.as_tensor(demos["target"][index])
        features = policy.extract_features({"rgb": zeros.expand(len(index), *zeros.shape), "target": targets})
        distribution = policy._get_action_dist_from_latent(policy.mlp_extractor.forward_actor(features))
        critic_input = features if value_on_tower else features.detach()
        values = policy.value_net(policy.mlp_extractor.forward_critic(critic_input)).flatten().float()
        return distribution.log_prob(torch.as_tensor(demos["actions"][index]).long()), values, distribution

    optimizer = torch.optim.Adam(policy.parameters(), lr=learning_rate)
    policy.set_training_mode(True)
    for _ in range(epochs):
        shuffled = rng.permutation(fit)
        for start in range(0, len(shuffled), batch_size):
            index = shuffled[start:start + batch_size]
            with numerics.matrix_kernels(model.precision, "cpu"):
                log_prob, values, _ = forward(index)
                returns = torch.as_tensor(demos["returns"][index], dtype=torch.float32)
                loss = -log_prob.mean() + (model.vf_coef if value_on_tower else 1.0) * F.mse_loss(values, returns)
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
    with torch.no_grad(), numerics.matrix_kernels(model.precision, "cpu"):
        log_prob, values, distribution = forward(held)
        greedy = distribution.distribution.probs.argmax(1).numpy()
    returns = demos["returns"][held]
    return {"demonstration steps": len(order), "held out": len(held),
            "held-out accuracy": float(np.mean(greedy == demos["actions"][held])),
            "held-out NLL": float(-log_prob.mean()),
            "majority action share": float(np.bincount(demos["actions"]).max() / len(demos["actions"])),
            "held-out value R2": float(1 - np.mean((values.numpy() - returns) ** 2) / np.var(returns))}


def clone_probe(detour: str = "stack", demo_frames: int = 20_480, epochs: int = 15, dagger: int = 2,
                dagger_epochs: int = 5, frames: int = 81_920, every: int = 20_480, episodes: int = 40,
                ppo: dict | None = None, seed: int = CLONE_SEED, value_on_tower: bool = False, critic_warmup: int = 0,
                clone_file: Path | None = None, noise: int = 0, report=print) -> dict:
    """Does PPO keep a good policy it starts from? MidPlan blind (the study's network and PPO,
    ``ppo`` overriding :class:`PPOConfig` fields) is behaviour-cloned from the :class:`Seeker`
    with ``detour`` (``epochs`` on its demonstrations, then ``dagger`` rounds of ``demo_frames`` that
    the clone drives and the seeker labels, refitted for ``dagger_epochs`` on all so far), then
    trained by PPO for ``frames``; every ``every`` frames it plays the same
    ``episodes`` train episodes as the seeker (``frames`` 0: the clone alone). ``value_on_tower``:
    see :func:`behaviour_clone`. ``critic_warmup``: frames of PPO's updates that move the value head
    alone first (the policy as cloned), so that PPO starts with a critic of the clone's own returns.
    ``clone_file``: the clone's weights, loaded from it if it exists (the cloning skipped, the PPO
    settings this call's), else saved to it. ``noise``: after PPO's first ``every`` frames, that many
    draws of the clone with random weight changes of PPO's size instead (:func:`_noise_rows`), then
    stop. ``report`` gets each curve row as it lands."""
    from midbench.baselines.config import PPOConfig, RunConfig
    from midbench.baselines.train import _new_model
    from midbench.baselines.zoo_agent import ZooAgent

    config = RunConfig(task="MidPlan", agent="blind", seed=seed, ppo=PPOConfig(**(ppo or {})))
    spec, (precision, _) = parse_agent("blind"), config.compute()
    venv = make_training_env("MidPlan", spec, None, config.ppo.n_envs, seed, channels_last_images=precision == "bf16",
                             reward_scale=config.ppo.reward_scale)
    model = _new_model(config, venv)
    summary = {"detour": detour, "precision": precision, "ppo": asdict(config.ppo), "seed": seed,
               "seeker": seeker_probe("MidPlan", episodes, detour), "value on tower": value_on_tower,
               "critic warmup": critic_warmup, "clone": [], "curve": []}
    report(json.dumps(summary["seeker"]))
    if clone_file is not None and Path(clone_file).is_file():
        model.policy.load_state_dict(torch.load(clone_file))
        summary["clone"].append({"loaded from": str(clone_file)})
    else:
        summary["clone"] = _clone(model, detour, demo_frames, epochs, dagger, dagger_epochs, value_on_tower, report)
        if clone_file is not None:
            torch.save(model.policy.state_dict(), clone_file)
    if critic_warmup:
        _warm_up_critic(model, critic_warmup)
    agent = ZooAgent(model, spec, seed=seed)
    cloned = {name: p.detach().clone() for name, p in model.policy.named_parameters()} if noise else None
    while True:
        row = {"frames": int(model.num_timesteps), **_scores(agent, episodes),
               "last update": model.last_update[1] if model.last_update else None}
        summary["curve"].append(row)
        report(json.dumps(row))
        if noise and len(summary["curve"]) == 2:
            summary["ppo step norms"], summary["noise"] = _noise_rows(model.policy, agent, cloned, noise, episodes,
                                                                      report)
            break
        if model.num_timesteps >= frames:
            break
        model.learn(every, reset_num_timesteps=False)
    venv.close()
    return summary


def _scores(agent, episodes: int) -> dict:
    """The agent on MidPlan's first ``episodes`` train episodes: sampled, and greedy (its decisions
    without its sampling noise)."""
    records, probabilities = play(agent, "MidPlan", episodes)
    greedy, _ = play(agent, "MidPlan", episodes, greedy=True)
    return {"success": float(np.mean([r["success"] for r in records])),
            "return": float(np.mean([r["return"] for r in records])),
            "greedy success": float(np.mean([r["success"] for r in greedy])),
            "greedy return": float(np.mean([r["return"] for r in greedy])),
            "collisions": float(np.mean([r["collisions"] for r in records])),
            "entropy median": float(np.median(_entropy(probabilities)))}


def _noise_rows(policy, agent, cloned: dict, draws: int, episodes: int, report) -> tuple[dict, list[dict]]:
    """The control for PPO's first step away from the clone: ``draws`` copies of the clone, each
    weight tensor moved by Gaussian noise of the norm PPO moved it by (draw k from generator seed k),
    scored like a curve point. If these lose what PPO lost, any step of that size breaks the clone
    (closed-loop fragility); if they keep it, PPO's direction is what hurts. Returns PPO's step's
    norm per tensor and a row a draw."""
    parameters = dict(policy.named_parameters())
    moved = {name: float((parameters[name].detach() - start).norm()) for name, start in cloned.items()}
    rows = []
    with torch.no_grad():
        for draw in range(draws):
            for name, weights in perturbed(cloned, moved, draw).items():
                parameters[name].copy_(weights)
            rows.append({"draw": draw, "weight change norm": math.sqrt(sum(v * v for v in moved.values())),
                         **_scores(agent, episodes)})
            report(json.dumps(rows[-1]))
    return moved, rows


def perturbed(start: dict, norms: dict, seed: int) -> dict:
    """Each tensor of ``start`` moved in a random direction (generator ``seed``) by its ``norms``."""
    generator, out = torch.Generator().manual_seed(seed), {}
    for name, weights in start.items():
        direction = torch.randn(weights.shape, generator=generator)
        out[name] = weights + direction * (norms[name] / max(float(direction.norm()), 1e-12))
    return out


def _clone(model, detour: str, demo_frames: int, epochs: int, dagger: int, dagger_epochs: int, value_on_tower: bool,
           report) -> list[dict]:
    """Behaviour-clone the seeker into ``model`` (then its DAgger rounds); a row of fit figures a round."""
    demos = demonstrations(model, detour, demo_frames)
    rounds = [{"episodes": demos["episodes"], "success": demos["success"], "returns SD": float(demos["returns"].std()),
               **behaviour_clone(model, demos, epochs, value_on_tower)}]
    report(json.dumps(rounds[-1]))
    for round_ in range(1, dagger + 1):
        driven = demonstrations(model, detour, demo_frames, policy_acts=True, round_=round_)
        demos = {key: np.concatenate([demos[key], driven[key]]) for key in ("target", "actions", "returns")}
        rounds.append({"dagger round": round_, "episodes": driven["episodes"], "success": driven["success"],
                       **behaviour_clone(model, demos, dagger_epochs, value_on_tower)})
        report(json.dumps(rounds[-1]))
    return rounds


def _warm_up_critic(model, frames: int) -> None:
    """PPO's rollouts and updates for ``frames`` with an optimizer that holds the value head alone:
    the policy and the shared tower stay as they are (their gradients are computed, never applied)."""
    policy = model.policy
    optimizer = policy.optimizer
    policy.optimizer = torch.optim.Adam(policy.value_net.parameters(), lr=optimizer.param_groups[0]["lr"], eps=1e-5)
    try:
        model.learn(frames, reset_num_timesteps=False)
    finally:
        policy.optimizer = optimizer
    model.num_timesteps = 0  # the curve counts PPO's frames on the policy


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
    clone = sub.add_parser("clone", help="MidPlan blind cloned from the seeker, then trained by PPO: does PPO keep it?")
    clone.add_argument("--detour", choices=DETOURS, default="stack")
    clone.add_argument("--demo-frames", type=int, default=20_480, help="the seeker's steps to clone from")
    clone.add_argument("--epochs", type=int, default=15, help="behaviour-cloning epochs")
    clone.add_argument("--dagger", type=int, default=2, help="rounds the clone drives and the seeker labels")
    clone.add_argument("--dagger-epochs", type=int, default=5, help="refitting epochs a DAgger round")
    clone.add_argument("--frames", type=int, default=81_920, help="PPO's frames after the clone")
    clone.add_argument("--every", type=int, default=20_480, help="frames between curve points")
    clone.add_argument("--episodes", type=int, default=40, help="train episodes a curve point")
    clone.add_argument("--seed", type=int, default=CLONE_SEED)
    clone.add_argument("--ppo", nargs="*", default=[], metavar="FIELD=VALUE",
                       help="PPOConfig fields, e.g. learning_rate=3e-4")
    clone.add_argument("--value-on-tower", action="store_true",
                       help="the clone's value loss trains the shared tower too, weighted by vf_coef as in PPO")
    clone.add_argument("--critic-warmup", type=int, default=0,
                       help="frames of PPO that train the value head alone before PPO trains the policy")
    clone.add_argument("--clone-file", type=Path, help="the clone's weights: loaded if the file exists, else saved")
    clone.add_argument("--noise", type=int, default=0, metavar="DRAWS",
                       help="after PPO's first --every frames, DRAWS clones moved by random changes of PPO's size, then stop")
    clone.add_argument("--out", type=Path, help="also write the summary here (JSON)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    if args.probe == "gradients":
        for row in gradient_norms(args.run_dir, args.rollouts):
            print("  ".join(f"{k} {v:.4g}" for k, v in row.items()))
    elif args.probe == "episodes":
        print(json.dumps(episode_probe(args.run_dir, args.episodes), indent=1))
    elif args.probe == "seeker":
        print(json.dumps(seeker_probe(args.task, args.episodes, args.detour, args.sighted, args.search_turn), indent=1))
    else:
        summary = clone_probe(args.detour, args.demo_frames, args.epochs, args.dagger, args.dagger_epochs,
                              args.frames, args.every, args.episodes,
                              _ppo_fields(args.ppo), args.seed, args.value_on_tower, args.critic_warmup,
                              args.clone_file, args.noise, report=lambda line: print(line, flush=True))
        if args.out:
            args.out.write_text(json.dumps(summary, indent=1) + "\n")


def _ppo_fields(pairs: list[str]) -> dict:
    """``FIELD=VALUE`` pairs as PPOConfig fields, each VALUE of its field's type."""
    from midbench.baselines.config import PPOConfig

    defaults, fields = PPOConfig(), {}
    for pair in pairs:
        name, _, value = pair.partition("=")
        if not hasattr(defaults, name) or not value:
            raise SystemExit(f"--ppo {pair!r}: expected FIELD=VALUE with FIELD one of {', '.join(asdict(defaults))}")
        fields[name] = float(value) if isinstance(getattr(defaults, name), float) else int(value)
    return fields


if __name__ == "__main__":
    main()
