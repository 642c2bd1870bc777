"""`midbench evaluate AGENT.py`: run an agent on the frozen episodes of a split, write its results.

Every seed of the agent runs every frozen episode of every building of the split (or the chosen
buildings, or the first episodes of each: a partial evaluation, which `compare` and the
leaderboard refuse). Work is split into chunks of episodes of one seed and building; chunks run in
worker processes when ``workers > 1``. Inside a chunk an agent with ``act_batch`` steps
``batch`` episodes in lockstep; an agent with only ``act`` runs them one after the other.

Each call into the agent is timed against ``step_limit`` seconds per observation; a slower step,
an exception, or an action outside the action space stops the evaluation with an
:class:`~midbench.agents.AgentError` naming the file, the line where known, and the episode.
"""

from __future__ import annotations

import ctypes
import inspect
import os
import signal
import sys
import threading
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from multiprocessing import get_context
from typing import TYPE_CHECKING

import gymnasium as gym
import numpy as np
from tqdm import tqdm

from midbench.envs import splits
from midbench.envs.buildings import CHALLENGE
from midbench.envs.tasks import TASKS

from .agents import AgentError, AgentSource, load_agent_file, results_name
from .features.observation import encode_observations
from .results import EVALUATED_SPLITS, Results, episode_record

if TYPE_CHECKING:
    from midbench.envs.challenge import ChallengeData

CHUNK = 25  # episodes of one seed and building per job, or the batch where it is larger
DEFAULT_STEP_LIMIT = 2.0  # seconds per observation


@dataclass(frozen=True)
class Chunk:
    seed: int
    building: str
    indices: tuple[int, ...]


class StepTimeout(BaseException):
    """Raised inside a call that ran past its limit (BaseException, so the agent's own
    ``except Exception`` cannot swallow it)."""


def plan_chunks(task: str, split: str, seeds: list[int], buildings: list[str] | None = None,
                episodes_per_building: int | None = None, challenge: ChallengeData | None = None,
                batch: int = 1) -> list[Chunk]:
    """The jobs of an evaluation, in a fixed order (results come out in this order): :data:`CHUNK`
    episodes each, or ``batch`` where it is larger (a lockstep batch is never cut short by its
    chunk). ``challenge``: the challenge split's data, for ``split="challenge"``."""
    size = max(CHUNK, batch)
    names = challenge.buildings(task) if challenge else splits.buildings(task, split)
    chosen = names if buildings is None else buildings
    unknown = [b for b in chosen if b not in names]
    if unknown:
        raise ValueError(f"buildings {unknown} are not in the {task} {split} split; allowed: {', '.join(names)}")
    load_episodes = challenge.load_episodes if challenge else splits.load_episodes
    counts = {b: len(load_episodes(task, b)) for b in chosen}
    if episodes_per_building is not None and episodes_per_building > max(counts.values()):
        raise ValueError(f"episodes {episodes_per_building} is more than any chosen building of {task} {split} has "
                         f"(at most {max(counts.values())}); allowed: 1 to {max(counts.values())}, or leave it out "
                         "for every episode")
    chunks = []
    for seed in seeds:
        for building in chosen:
            count = counts[building]
            if episodes_per_building is not None:
                count = min(count, episodes_per_building)
            chunks += [Chunk(seed, building, tuple(range(start, min(start + size, count))))
                       for start in range(0, count, size)]
    return chunks


class _Timer:
    """Raises StepTimeout in the main thread when an agent call runs past its limit, so an agent
    stuck in a loop is stopped, not waited for (elsewhere the caller checks the time afterwards)."""

    def __init__(self, seconds: float):
        self.seconds = seconds
        self.interrupting = threading.current_thread() is threading.main_thread()

    def __enter__(self):
        if self.interrupting:
            self.previous = signal.signal(signal.SIGALRM, self._expire)
            signal.setitimer(signal.ITIMER_REAL, self.seconds)
        return self

    def _expire(self, signum, frame):
        raise StepTimeout()

    def __exit__(self, *exc):
        if self.interrupting:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, self.previous)
        return False


class ChunkRunner:
    """Runs the chunks of one agent file in this process (one loaded agent per seed, one bank). The
    slots' envs are made once per building and kept while chunks of that building follow (a new
    building closes them): :meth:`close` closes the last ones."""

    def __init__(self, agent_file: AgentSource, task: str, split: str, batch: int, step_limit: float, bank_dir=None,
                 render: bool = False, challenge: ChallengeData | None = None):
        self.file, self.task, self.split, self.challenge = agent_file, task, split, challenge
        self.batch, self.step_limit = batch, step_limit
        self.render = render
        self.pictures: dict[tuple[int, str, str], np.ndarray] = {}  # (seed, building, episode id) -> last frame
        self.bank = None
        if agent_file.features:
            from .features.bank import FeatureBank
            try:
                self.bank = FeatureBank(agent_file.features, bank_dir)
            except ValueError as error:
                raise AgentError(f"{agent_file.path}: FEATURES {agent_file.features}: {error}") from None
        self.agents = {}
        self._told_running: dict[int, bool] = {}  # seed -> its act_batch takes ``running``
        self._building, self._envs = None, []

    def _env(self, building: str):
        where = {"challenge": self.challenge} if self.challenge else {}
        return gym.make(TASKS[self.task].env_id, split=self.split, building=building, resolution=self.file.resolution,
                        render_mode="rgb_array" if self.render else None, **where)

    def _seen(self, observations: dict) -> dict:
        """What the agent is given: for agents with FEATURES, ``rgb`` replaced by ``features``,
        the frames of all slots encoded in one batched call."""
        if self.bank is None:
            return observations
        return encode_observations(observations, self.bank.encode)

    def _agent(self, seed: int):
        if seed not in self.agents:
            self.agents[seed] = self.file.make(seed)
            self._told_running[seed] = _takes_running(self.agents[seed])
        return self.agents[seed]

    def _slot_envs(self, building: str, count: int) -> list:
        if building != self._building:
            self.close()
            self._building = building
        while len(self._envs) < count:
            self._envs.append(self._env(building))
        return self._envs[:count]

    def close(self) -> None:
        for env in self._envs:
            env.close()
        self._building, self._envs = None, []

    def run(self, chunk: Chunk) -> list[dict]:
        agent = self._agent(chunk.seed)
        batched = callable(getattr(agent, "act_batch", None))
        slots = min(self.batch, len(chunk.indices)) if batched else 1
        return self._run_lockstep(agent, batched, self._slot_envs(chunk.building, slots), chunk)

    def _run_lockstep(self, agent, batched: bool, envs, chunk: Chunk) -> list[dict]:
        """Step every slot's episode together. A slot whose chunk has no episode left is parked: its
        last observation stays in the batch and its action is ignored, so each slot keeps its
        position in ``act_batch`` for the whole chunk (an agent may keep memory per position)."""
        pending = list(chunk.indices)
        records: dict[int, dict] = {}
        slots = [self._start(agent, batched, env, pending.pop(0), chunk) for env in envs]
        while any(slot.running for slot in slots):
            actions = self._actions(agent, batched, slots)
            for k, (slot, env, action) in enumerate(zip(slots, envs, actions, strict=True)):
                if not slot.running:
                    continue
                self._check_action(env, action, slot)
                slot.observation, reward, terminated, truncated, info = env.step(int(action))
                slot.episode_return += float(reward)
                slot.length += 1
                slot.starts = False
                if terminated or truncated:
                    records[slot.index] = episode_record(chunk.seed, chunk.building, slot.episode_id,
                                                         self._metrics(slot, info))
                    if self.render:
                        self.pictures[(chunk.seed, chunk.building, slot.episode_id)] = env.render()
                    if pending:
                        slots[k] = self._start(agent, batched, env, pending.pop(0), chunk)
                    else:
                        slot.index = None
        return [records[i] for i in chunk.indices]

    def _start(self, agent, batched, env, index: int, chunk: Chunk) -> _Slot:
        observation, info = env.reset(options={"episode_index": index})
        slot = _Slot(index, info["episode_id"], chunk.seed, observation)
        if not batched and callable(getattr(agent, "reset", None)):
            self._timed(lambda: agent.reset(), "reset()", slot, 1)
        return slot

    def _actions(self, agent, batched: bool, slots: list[_Slot]) -> list:
        if not batched:
            slot = slots[0]
            seen = {k: v[0] for k, v in self._seen({k: v[None] for k, v in slot.observation.items()}).items()}
            return [self._timed(lambda: agent.act(seen), "act(observation)", slot, 1)]
        observations = self._seen({key: np.stack([s.observation[key] for s in slots]) for key in slots[0].observation})
        starts = np.array([s.starts for s in slots])
        named = next(s for s in slots if s.running)  # the episode an error message names
        extra = {"running": np.array([s.running for s in slots])} if self._told_running[named.seed] else {}
        actions = self._timed(lambda: agent.act_batch(observations, starts, **extra),
                              "act_batch(observations, episode_starts)", named, len(slots))
        actions = list(np.asarray(actions).reshape(-1)) if not isinstance(actions, (list, tuple)) else list(actions)
        if len(actions) != len(slots):
            raise AgentError(f"{self.file.path}: act_batch returned {len(actions)} actions for {len(slots)} "
                             f"observations (episode {named.name})")
        return actions

    def _timed(self, call, what: str, slot: _Slot, observations: int):
        limit = self.step_limit * observations
        start = time.perf_counter()
        try:
            with _Timer(limit):
                result = self.file.call(call, f"{what} in episode {slot.name}")
        except StepTimeout:
            result = None
        if time.perf_counter() - start > limit:
            raise AgentError(f"{self.file.path}: {what} took longer than the limit of {limit:g} s "
                             f"({self.step_limit:g} s per observation) in episode {slot.name}")
        return result

    def _check_action(self, env, action, slot: _Slot) -> None:
        if not env.action_space.contains(action):
            raise AgentError(f"{self.file.path}: action {action!r} in episode {slot.name} (step "
                             f"{slot.length}) is outside the action space {env.action_space}; "
                             f"allowed: the integers 0 to {env.action_space.n - 1}")

    def _metrics(self, slot: _Slot, info: dict) -> dict:
        goal_task = TASKS[self.task].goal_reaching
        return {"return": slot.episode_return, "success": bool(info["success"]) if goal_task else None,
                "spl": float(info["spl"]) if goal_task else None,
                "coverage_m2": None if goal_task else float(info["coverage_m2"]),
                "length": slot.length, "collisions": int(info["collisions"])}


def _takes_running(agent) -> bool:
    """Whether the agent's ``act_batch`` has a ``running`` parameter (the protocol's optional third)."""
    if not callable(getattr(agent, "act_batch", None)):
        return False
    try:
        return "running" in inspect.signature(agent.act_batch).parameters
    except (TypeError, ValueError):  # no signature to read (a builtin, a C extension)
        return False


@dataclass
class _Slot:
    """One position of the lockstep batch and the episode it runs."""

    index: int | None  # the episode's index in its building's frozen list; None: parked, nothing left
    episode_id: str
    seed: int
    observation: dict
    starts: bool = True  # the observation is an episode's first (act_batch's episode_starts)
    episode_return: float = 0.0
    length: int = 0

    @property
    def running(self) -> bool:
        return self.index is not None

    @property
    def name(self) -> str:
        return f"{self.episode_id} (seed {self.seed})"  # frozen ids start with the building


_worker_runner: ChunkRunner | None = None


def die_with_parent(parent: int) -> None:
    """A worker ends when the evaluation or sweep that started it (process ``parent``) ends, even by
    SIGKILL: the kernel's parent-death signal on Linux, elsewhere a thread that watches the parent's pid."""
    if os.getppid() != parent:  # it died while this worker was still importing
        os._exit(1)
    if sys.platform.startswith("linux"):
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        if os.getppid() != parent:  # it died before the signal was armed
            os._exit(1)
        return

    def watch():
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


def _stop_workers(pool: ProcessPoolExecutor) -> None:
    """Cancel what has not started and end the workers that run chunks (the executor alone would
    wait for them: a minute and more on MidExplore)."""
    processes = list(getattr(pool, "_processes", {}).values())  # no public handle on the workers
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.terminate()


def _worker_init(parent, path, task, split, batch, step_limit, bank_dir):
    import torch

    die_with_parent(parent)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the parent, which stops the workers
    torch.set_num_threads(1)
    global _worker_runner
    _worker_runner = ChunkRunner(load_agent_file(path), task, split, batch, step_limit, bank_dir)


def _worker_run(chunk: Chunk) -> list[dict]:
    return _worker_runner.run(chunk)


def evaluate(agent_path, task: str, split: str = "test", seeds: list[int] | None = None,
             buildings: list[str] | None = None, episodes_per_building: int | None = None, batch: int = 8,
             workers: int = 1, step_limit: float = DEFAULT_STEP_LIMIT, bank_dir=None,
             progress: bool = True) -> Results:
    """Run the agent file on the split; the Results (not yet written). Raises AgentError or ValueError."""
    if task not in splits.TASKS:
        raise ValueError(f"task {task!r} is not allowed; allowed: {', '.join(splits.TASKS)}")
    if split not in EVALUATED_SPLITS:
        raise ValueError(f"split {split!r} is not allowed; allowed: {', '.join(EVALUATED_SPLITS)} "
                         "(train samples its episodes; there is nothing frozen to score)")
    agent_file = load_agent_file(agent_path)
    seeds = agent_file.seeds if seeds is None else list(seeds)
    unknown = [s for s in seeds if s not in agent_file.seeds]
    if unknown:
        raise ValueError(f"seeds {unknown} are not in the SEEDS of {agent_file.path.name}; allowed: {agent_file.seeds}")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds {seeds} name a seed twice; give each seed once")
    chunks = plan_chunks(task, split, seeds, buildings, episodes_per_building, batch=batch)
    bar = tqdm(total=sum(len(c.indices) for c in chunks), desc=f"{agent_file.name} on {task} {split}",
               unit="episode", disable=not progress)
    try:  # the bar ends its line before an error is printed, and is not redrawn after it
        done = _run_chunks(agent_file, task, split, chunks, workers, batch, step_limit, bank_dir, bar)
    finally:
        bar.close()
    episodes = [record for chunk in chunks for record in done[chunk]]
    return Results(task, split, results_name(agent_file.name, agent_file.resolution), episodes, seeds)


def evaluate_challenge(source: AgentSource, task: str, challenge: ChallengeData, seeds: list[int] | None = None,
                       batch: int = 8, step_limit: float = DEFAULT_STEP_LIMIT, bank_dir=None,
                       episodes_per_building: int | None = None, progress: bool = False) -> Results:
    """Run an agent source (a :class:`~midbench.sandbox.SandboxedAgentFile` on a server) on every
    episode of the challenge split (or the first ``episodes_per_building`` of each: a partial
    evaluation), in this process; the Results of split ``challenge``."""
    seeds = source.seeds if seeds is None else list(seeds)
    chunks = plan_chunks(task, CHALLENGE, seeds, episodes_per_building=episodes_per_building, challenge=challenge,
                         batch=batch)
    bar = tqdm(total=sum(len(c.indices) for c in chunks), desc=f"{source.name} on {task} challenge", unit="episode",
               disable=not progress)
    try:
        done = _run_chunks(source, task, CHALLENGE, chunks, 1, batch, step_limit, bank_dir, bar, challenge)
    finally:
        bar.close()
    episodes = [record for chunk in chunks for record in done[chunk]]
    return Results(task, CHALLENGE, results_name(source.name, source.resolution), episodes, seeds,
                   split_hash=challenge.split_hashes[task])


def _run_chunks(agent_file, task, split, chunks, workers, batch, step_limit, bank_dir, bar, challenge=None) -> dict:
    """Each chunk's episode records, in this process or in ``workers`` processes (the challenge
    split's only in this process: its agent source is a sandbox held here)."""
    by_building = sorted(chunks, key=lambda c: c.building)  # run order: a worker's envs serve a building's chunks
    done: dict[Chunk, list[dict]] = {}
    if workers <= 1:
        runner = ChunkRunner(agent_file, task, split, batch, step_limit, bank_dir, challenge=challenge)
        try:
            for chunk in by_building:
                done[chunk] = runner.run(chunk)
                bar.update(len(chunk.indices))
        finally:
            runner.close()
        return done
    context = get_context("spawn")  # a fresh interpreter per worker: no forked torch or pybullet state
    with ProcessPoolExecutor(min(workers, len(chunks)), mp_context=context, initializer=_worker_init,
                             initargs=(os.getpid(), str(agent_file.path), task, split, batch, step_limit,
                                       bank_dir)) as pool:
        futures = {pool.submit(_worker_run, chunk): chunk for chunk in by_building}
        try:
            for future in as_completed(futures):
                done[futures[future]] = future.result()
                bar.update(len(futures[future].indices))
        except BaseException:  # an agent error or Ctrl-C: stop now, not after the running chunks
            _stop_workers(pool)
            raise
    return done


def episode_pictures(agent_path, task: str, split: str, episodes: int, seed: int | None = None,
                     building: str | None = None) -> list[tuple[np.ndarray, str]]:
    """Top-down pictures (with the path) of the agent's first ``episodes`` frozen episodes of a
    building (the split's first by default), each with a caption."""
    agent_file = load_agent_file(agent_path)
    seed = agent_file.seeds[0] if seed is None else seed
    building = building or splits.buildings(task, split)[0]
    runner = ChunkRunner(agent_file, task, split, 1, DEFAULT_STEP_LIMIT, render=True)
    try:
        records = runner.run(Chunk(seed, building, tuple(range(episodes))))
    finally:
        runner.close()
    return [(runner.pictures[(seed, building, r["episode_id"])],
             f"{r['episode_id']}: return {r['return']:.2f}, {r['length']} steps"
             + (f", success {r['success']}" if r["success"] is not None else f", {r['coverage_m2']:.1f} m2"))
            for r in records]
