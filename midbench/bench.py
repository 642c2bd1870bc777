"""Environment speed: steps per second, and where a step's time goes (``midbench bench``)."""

from __future__ import annotations

import statistics
import time
from collections import defaultdict

import gymnasium as gym
import numpy as np
from tqdm import tqdm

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
    """Mean microseconds per step spent rendering, checking collisions, scanning, in the rest, and in all."""
    report = {}
    for env_id in env_ids:
        env = gym.make(f"midbench:{env_id}", resolution=resolution, renderer=renderer)
        sim = env.unwrapped.sim
        buckets = defaultdict(list)
        for method, bucket in (("render_rgb", "render"), ("render_rgb_depth", "render"), ("collides", "collisions"),
                               ("scan", "scan")):
            setattr(sim, method, _timed(buckets[bucket], getattr(sim, method)))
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
