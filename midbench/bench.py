"""Timings behind the ``bench`` commands: environment steps per second and where a step's time goes
(``midbench bench``), the frozen encoder's frames per second (``features bench``), the selector
(``bench-selector``), the harness (``bench-scoring``, ``bench-evaluate``)."""

from __future__ import annotations

import statistics
import time
from collections import defaultdict

import gymnasium as gym
import numpy as np
from tqdm import tqdm

from midbench.envs.tasks import TASKS

MODES = ("single", "sync", "async")  # one env in this process; make_vec with N envs, in process or in workers


def _run_single(env_id: str, resolution: int, steps: int, seed: int, renderer: str = "raster") -> float:
    env = gym.make(f"midbench:{env_id}", resolution=resolution, renderer=renderer)
    env.action_space.seed(seed)
    env.reset(seed=seed)
    start = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()
    elapsed = time.perf_counter() - start
    env.close()
    return steps / elapsed


def _run_vector(env_id: str, resolution: int, steps: int, seed: int, workers: int, mode: str,
                renderer: str = "raster") -> float:
    kwargs = {"vector_kwargs": {"context": "spawn"}} if mode == "async" else {}
    envs = gym.make_vec(f"midbench:{env_id}", num_envs=workers, vectorization_mode=mode, resolution=resolution,
                        renderer=renderer, **kwargs)
    envs.action_space.seed(seed)
    envs.reset(seed=seed)
    batches = max(1, steps // workers)
    start = time.perf_counter()
    for _ in range(batches):
        envs.step(envs.action_space.sample())  # vector envs reset finished episodes themselves
    elapsed = time.perf_counter() - start
    envs.close()
    return batches * workers / elapsed


def steps_per_second(env_ids, resolutions, steps, repeats, workers, renderer="raster") -> list[dict]:
    """Median steps/s over ``repeats`` for every env x resolution x (1 process, make_vec sync and async)."""
    jobs = [(e, r, mode) for e in env_ids for r in resolutions for mode in MODES]
    rows = []
    for env_id, resolution, mode in tqdm(jobs, desc="bench", unit="config"):
        runs = [_run_single(env_id, resolution, steps, seed, renderer) if mode == "single"
                else _run_vector(env_id, resolution, steps, seed, workers, mode, renderer) for seed in range(repeats)]
        rows.append({"env": env_id, "resolution": resolution, "mode": mode, "median": statistics.median(runs),
                     "runs": [round(r, 1) for r in runs]})
    return rows


def table(rows: list[dict], workers: int) -> str:
    lines = [f"| env | resolution | 1 process | make_vec sync, {workers} envs | make_vec async, {workers} workers |",
             "|---|---|---|---|---|"]
    by_key = {(r["env"], r["resolution"], r["mode"]): r["median"] for r in rows}
    for env_id, resolution in dict.fromkeys((r["env"], r["resolution"]) for r in rows):
        cells = " | ".join(f"{by_key[env_id, resolution, mode]:,.0f}" for mode in MODES)
        lines.append(f"| {env_id} | {resolution}x{resolution} | {cells} |")
    return "\n".join(lines)


def _timed(bucket: list, fn):
    def wrapper(*args, **kwargs):
        start = time.perf_counter()
        result = fn(*args, **kwargs)
        bucket.append(time.perf_counter() - start)
        return result
    return wrapper


def profile_step(env_ids, resolution: int, steps: int, seed: int = 0, renderer: str = "raster") -> dict:
    """Mean microseconds per step spent rendering, checking collisions, computing the task's reward
    (MidExplore's: its scanner), making the side observation (MidExplore's map), in the rest, and in all."""
    report = {}
    for env_id in env_ids:
        env = gym.make(f"midbench:{env_id}", resolution=resolution, renderer=renderer)
        task, sim = env.unwrapped, env.unwrapped.sim
        buckets = defaultdict(list)
        for owner, method, bucket in ((sim, "render_rgb", "render"), (sim, "render_rgb_depth", "render"),
                                      (sim, "collides", "collisions"), (task, "_task_step", "reward"),
                                      (task, "_side_observation", "side")):
            setattr(owner, method, _timed(buckets[bucket], getattr(owner, method)))
        env.action_space.seed(seed)
        env.reset(seed=seed)
        totals = []
        for _ in range(steps):
            for bucket in buckets.values():
                bucket.clear()
            start = time.perf_counter()
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            totals.append(time.perf_counter() - start)
            report.setdefault(env_id, defaultdict(list))
            for name, bucket in buckets.items():
                report[env_id][name].append(sum(bucket))
            if terminated or truncated:
                env.reset()
        env.close()
        # Means, not medians: a part that runs on some steps only (collision checks on forward
        # moves) has a median of zero.
        parts = {name: float(np.mean(v)) * 1e6 for name, v in report[env_id].items()}
        parts["step"] = float(np.mean(totals)) * 1e6
        parts["other"] = parts["step"] - sum(v for k, v in parts.items() if k != "step")
        report[env_id] = {k: round(v, 1) for k, v in parts.items()}
    return report


def synthetic_episode(task: str, target_return: float, rng: np.random.Generator) -> dict:
    """The metric fields of a made-up episode whose return is ``target_return`` as far as the task
    allows one (:data:`~midbench.envs.tasks.TASKS`: lengths, collisions and success consistent with
    it, so the results loader accepts it). For timing the harness and testing it: it measures nothing."""
    spec = TASKS[task]
    low, high = spec.step_reward_range
    if not spec.goal_reaching:
        value = max(0.0, target_return)
        return {"return": value, "success": None, "spl": None, "coverage_m2": 10.0 * value,
                "length": spec.max_episode_steps, "collisions": int(rng.integers(0, 20))}
    success = target_return >= 0.0  # MidNav: where failed (<= -0.025) and successful (>= 0) returns meet
    if low == high:  # MidNav: the return fixes the length
        length = int(np.clip(round((target_return - spec.success_reward * success) / low), 1, spec.max_episode_steps))
    else:
        length = int(rng.integers(80, spec.max_episode_steps)) if success else spec.max_episode_steps
    bonus = spec.success_reward * success
    value = float(np.clip(target_return, low * length + bonus, high * length + bonus))
    return {"return": value, "success": bool(success), "spl": float(rng.uniform(0.2, 1.0)) if success else 0.0,
            "coverage_m2": None, "length": length, "collisions": int(rng.integers(0, min(20, length) + 1))}


def synthetic_results(agents: int, seeds: int, seed: int = 0):
    """Results of ``agents`` made-up agents on every frozen test episode of the three tasks, with
    returns drawn at random (for timing the harness only: they measure nothing)."""
    from midbench.envs import splits

    from .results import Results, episode_record, expected_episodes

    rng = np.random.default_rng(seed)
    names = ["scratch", "blind"] + [f"agent_{k:03d}" for k in range(agents - 2)]
    out = []
    for task in splits.TASKS:
        episodes = expected_episodes(task, "test")
        for name in names:
            skill = rng.normal()
            records = [episode_record(s, b, e, synthetic_episode(task, float(rng.normal(skill, 1)), rng))
                       for s in range(seeds) for b, e in episodes]
            out.append(Results(task, "test", name, records, list(range(seeds))))
    return out


def bench_compare(agents: int, seeds: int, repeats: int) -> dict:
    """Median seconds to load and check the results files, and to compute every comparison."""
    import tempfile
    from pathlib import Path

    from . import compare as cmp
    from .results import load, save

    with tempfile.TemporaryDirectory() as directory:
        paths = [save(r, Path(directory) / f"{k}.json") for k, r in enumerate(synthetic_results(agents, seeds))]
        load_times, compare_times = [], []
        for _ in range(repeats):
            start = time.perf_counter()
            board = cmp.collect([load(p) for p in paths])
            middle = time.perf_counter()
            for (task, split), entries in board.items():
                cmp.compare_task(entries, task, split)
            cmp.aggregate_iqm(board, "test")
            cmp.rank_reversals(board, "MidNav", "MidExplore", "test")
            load_times.append(middle - start)
            compare_times.append(time.perf_counter() - middle)
    return {"load": statistics.median(load_times), "compare": statistics.median(compare_times)}


def bench_evaluate(agent_file, task: str, repeats: int, bank_dir=None, workers: int = 1) -> dict:
    """Median seconds of evaluating the agent's first seed on the first test building."""
    from midbench.envs import splits

    from .agents import load_agent_file
    from .evaluate import evaluate

    building = splits.buildings(task, "test")[0]
    first_seed = load_agent_file(agent_file).seeds[0]
    times, steps, episodes = [], 0, 0
    for _ in range(repeats):
        start = time.perf_counter()
        results = evaluate(agent_file, task, "test", seeds=[first_seed], buildings=[building], bank_dir=bank_dir,
                           workers=workers, progress=False)
        times.append(time.perf_counter() - start)
        first = results.seeds[0]
        steps = sum(e["length"] for e in results.episodes if e["seed"] == first)
        episodes = sum(1 for e in results.episodes if e["seed"] == first)
    return {"building": building, "episodes": episodes, "steps": steps, "seconds": statistics.median(times)}


def median_seconds(call, repeats: int) -> float:
    """The median wall time of ``call()`` over ``repeats`` calls, after one untimed warm-up call."""
    call()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        call()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def encoder_frames_per_second(precision: str, batch: int, repeats: int) -> float:
    """One bank feature's encoding speed (frames/s, median of repeats) on random 64 x 64 frames in
    ``precision``; the encoder's cost does not depend on its weights, so a fresh one is timed."""
    import tempfile
    from pathlib import Path

    import torch

    from .features.bank import FeatureBank
    from .features.networks import Encoder

    frames = np.random.default_rng(0).integers(0, 256, (batch, 64, 64, 3), dtype=np.uint8)
    with tempfile.TemporaryDirectory() as scratch:
        torch.save(Encoder().state_dict(), Path(scratch) / "normal.pt")
        bank = FeatureBank(["normal"], scratch, precision=precision)
    return batch / median_seconds(lambda: bank.encode(frames), repeats)


def selector_seconds(repeats: int) -> tuple[dict[int, tuple[str, ...]], float, object]:
    """The max-coverage sets k = 1..4 on Taskonomy's affinities, the median seconds to solve all four,
    and the affinity table."""
    from .features import affinity as affinities
    from .features.selection import select

    affinity = affinities.taskonomy()
    transfers = affinity.transfers()
    sets = {}

    def solve():
        sets.update({k: select(transfers, affinity.sources, affinity.targets, k).features for k in range(1, 5)})

    return sets, median_seconds(solve, repeats), affinity


def _rss_mib() -> float:
    with open("/proc/self/statm") as statm:  # Linux: resident pages
        return int(statm.read().split()[1]) * 4096 / 2**20


def env_lifecycle(env_ids, count: int, pool: bool = True) -> list[dict]:
    """Per env id: seconds to make, reset and close one env, and the resident memory (MiB) each
    such env leaves behind, over ``count`` envs after a first, untimed one; ``pool=False`` builds a
    new simulator every time (the simulator pool's limit set to 0), for comparison."""
    from midbench.envs import sim_pool

    limit = sim_pool.IDLE_LIMIT
    sim_pool.IDLE_LIMIT = limit if pool else 0
    rows = []
    try:
        for env_id in env_ids:
            warm = gym.make(env_id)  # compiles the rasteriser and fills the caches: not counted
            warm.reset(seed=count)
            warm.close()
            before, start = _rss_mib(), time.perf_counter()
            for k in range(count):
                env = gym.make(env_id)
                env.reset(seed=k)
                env.close()
            rows.append({"env": env_id, "pool": pool, "seconds_per_env": (time.perf_counter() - start) / count,
                         "mib_per_env": (_rss_mib() - before) / count})
    finally:
        sim_pool.IDLE_LIMIT = limit
        sim_pool.clear()
    return rows


def sandbox_overhead(agent_file, task: str, episodes: int, repeats: int) -> dict:
    """Milliseconds an episode of the agent's first seed takes in this process and in the sandbox
    (:mod:`midbench.sandbox`), on the first ``episodes`` frozen episodes of the task's first val
    building: medians over ``repeats``, the two alternating, envs made (and the agent loaded) before
    each timing."""
    from .agents import load_agent_file
    from .evaluate import ChunkRunner, plan_chunks
    from .sandbox import SandboxedAgentFile

    def per_episode(source) -> float:
        chunk = plan_chunks(task, "val", [source.seeds[0]], episodes_per_building=episodes)[0]
        runner = ChunkRunner(source, task, "val", 8, 60.0)
        try:
            runner.run(chunk)  # the envs are made and warm
            start = time.perf_counter()
            runner.run(chunk)
            return (time.perf_counter() - start) / len(chunk.indices)
        finally:
            runner.close()

    local, sandboxed = [], []
    for _ in range(repeats):
        local.append(per_episode(load_agent_file(agent_file)))
        with SandboxedAgentFile(agent_file) as source:
            sandboxed.append(per_episode(source))
    ms_local, ms_sandboxed = 1000 * statistics.median(local), 1000 * statistics.median(sandboxed)
    return {"in_process_ms": ms_local, "sandboxed_ms": ms_sandboxed, "ratio": ms_sandboxed / ms_local}


def verified_evaluation(agent_file, task: str) -> dict:
    """Seconds to make a challenge split from a fresh random secret, and seconds and env steps of
    a complete sandboxed evaluation of the agent's first seed on it (what one worker does a job)."""
    import secrets
    import tempfile
    from pathlib import Path

    from midbench.envs.challenge import ChallengeData, make_challenge

    from .evaluate import evaluate_challenge
    from .sandbox import SandboxedAgentFile

    with tempfile.TemporaryDirectory(prefix="midbench-bench-") as scratch:
        start = time.perf_counter()
        root = Path(scratch) / "challenge"
        challenge = ChallengeData(root, make_challenge(root, secrets.token_hex(16), log=lambda line: None))
        made = time.perf_counter() - start
        start = time.perf_counter()
        with SandboxedAgentFile(agent_file) as source:
            results = evaluate_challenge(source, task, challenge, [source.seeds[0]], progress=True)
        seconds = time.perf_counter() - start
    steps = sum(e["length"] for e in results.episodes)
    return {"make_seconds": made, "seconds": seconds, "episodes": len(results.episodes), "steps": steps}
