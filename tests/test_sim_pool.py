"""Simulators of split buildings are reused within a process (envs/sim_pool.py): a reused one
behaves exactly as a new one, memory stays flat over many environments, and no construction,
failed or evicted, keeps a pybullet client."""

import gymnasium as gym
import numpy as np
import pytest

from midbench.envs import sim_pool, simulator
from midbench.envs.simulator import pybullet


@pytest.fixture(autouse=True)
def empty_pool():
    sim_pool.clear()
    yield
    sim_pool.clear()


def _rollout(task: str, split: str, seed: int, steps: int = 40) -> list:
    env = gym.make(f"{task}-v0", split=split)
    try:
        obs, _ = env.reset(seed=seed)
        record = [obs]
        rng = np.random.default_rng(seed)
        for _ in range(steps):
            obs, reward, terminated, truncated, info = env.step(int(rng.integers(3)))
            record.append((obs, reward, terminated, truncated, info))
            if terminated or truncated:
                obs, _ = env.reset()
                record.append(obs)
        return record
    finally:
        env.close()


def _same(a, b) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (tuple, list)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, np.ndarray):
        return a.dtype == b.dtype and np.array_equal(a, b)
    return a == b


@pytest.mark.parametrize("task,split", [("MidNav", "train"), ("MidExplore", "val"), ("MidPlan", "test")])
def test_a_reused_simulator_behaves_as_a_new_one(task, split):
    new = _rollout(task, split, seed=3)
    assert sim_pool.idle_count() == 1
    _rollout(task, split, seed=11)  # moves the agent and (MidNav) the crate elsewhere, then hands it back
    reused = _rollout(task, split, seed=3)
    assert sim_pool.idle_count() == 1, "the same simulator went round"
    assert _same(new, reused)


def test_the_pool_is_keyed_by_task_building_resolution_and_renderer():
    env = gym.make("MidNav-v0")
    sim = env.unwrapped.sim
    env.close()
    other = gym.make("MidNav-v0", resolution=32)
    assert other.unwrapped.sim is not sim
    other.close()
    again = gym.make("MidNav-v0")
    assert again.unwrapped.sim is sim
    again.close()


@pytest.mark.slow
def test_memory_stays_flat_over_200_environments():
    def rss_mib() -> float:
        with open("/proc/self/statm") as statm:
            return int(statm.read().split()[1]) * 4096 / 2**20

    for task in ("MidNav", "MidPlan"):  # warm: one simulator a task in the pool
        gym.make(f"{task}-v0").close()
    before = rss_mib()
    for i in range(100):
        for task in ("MidNav", "MidPlan"):
            env = gym.make(f"{task}-v0")
            env.reset(seed=i)
            env.close()
    # Without the pool this grew by about 0.1 MiB an environment for good (pybullet keeps the
    # collision shapes' vertex lists) plus tens of MiB of allocator churn.
    assert rss_mib() - before < 8


def test_a_failed_construction_disconnects_its_client(monkeypatch):
    opened = []
    real_connect = pybullet.connect

    def recording_connect(*args, **kwargs):
        opened.append(real_connect(*args, **kwargs))
        return opened[-1]

    def failing_navgrid(*args, **kwargs):
        raise RuntimeError("navigable floor failed")

    monkeypatch.setattr(pybullet, "connect", recording_connect)
    monkeypatch.setattr(simulator, "build_navgrid", failing_navgrid)
    with pytest.raises(RuntimeError, match="navigable floor failed"):
        gym.make("MidNav-v0")
    assert opened and not pybullet.isConnected(opened[-1])
    assert sim_pool.idle_count() == 0


def test_beyond_the_limit_the_oldest_idle_simulators_are_closed(monkeypatch):
    monkeypatch.setattr(sim_pool, "IDLE_LIMIT", 2)
    envs = [gym.make("MidNav-v0") for _ in range(3)]
    clients = [env.unwrapped.sim.client for env in envs]
    for env in envs:
        env.close()
    assert sim_pool.idle_count() == 2
    assert not pybullet.isConnected(clients[0])
    assert all(pybullet.isConnected(c) for c in clients[1:])
    sim_pool.clear()
    assert not any(pybullet.isConnected(c) for c in clients)


def test_the_lifecycle_benchmark_measures_both_ways_and_restores_the_pool():
    from midbench.bench import env_lifecycle

    rows = env_lifecycle(["MidPlan-v0"], 3, pool=False) + env_lifecycle(["MidPlan-v0"], 3, pool=True)
    assert [r["pool"] for r in rows] == [False, True]
    assert all(r["seconds_per_env"] > 0 and "mib_per_env" in r for r in rows)
    assert sim_pool.IDLE_LIMIT == 16 and sim_pool.idle_count() == 0


def test_envs_open_at_once_on_a_building_derive_its_navigable_floor_once(monkeypatch):
    """The second env takes the floor the first derived (the lockstep slots of an evaluation are
    open at once, so no simulator goes round): the same grid it would have derived itself."""
    derived = []
    derive = simulator.build_navgrid
    monkeypatch.setattr(simulator, "build_navgrid", lambda *args, **kwargs: derived.append(1) or derive(*args, **kwargs))
    first, second = gym.make("MidPlan-v0", split="val"), gym.make("MidPlan-v0", split="val")
    sim = second.unwrapped.sim
    assert len(derived) == 1 and sim is not first.unwrapped.sim and sim.navgrid is first.unwrapped.sim.navgrid
    own = simulator.Simulator(sim.scene, sim.resolution)  # one that derives its own
    for grid in ("floor", "free", "clearance", "fits"):
        assert np.array_equal(getattr(own.navgrid, grid), getattr(sim.navgrid, grid))
        assert not getattr(sim.navgrid, grid).flags.writeable
    own.close()
    first.close(), second.close()
    sim_pool.clear()
    gym.make("MidPlan-v0", split="val").close()
    assert len(derived) == 3  # clear() forgets the floors
