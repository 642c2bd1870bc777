"""``midbench sweep ZOO.yaml``: tasks x agents x seeds, in a local process pool or on Ray.

A zoo file::

    frames: 100000            # per run
    tasks: [MidPlan, MidExplore]
    agents: [scratch, blind, "feature:normal"]
    seeds: [0, 1, 2]
    agent_seeds:              # optional: agents with other seeds than the file's
      "feature:normal": [0, 1]
    run:                      # optional: any RunConfig field (eval_every, final_episodes, ...)
      final_episodes: 10
    ppo:                      # optional: any PPOConfig field
      n_epochs: 4
    search:                   # optional: named points of a hyperparameter search, PPOConfig fields
      paper: {}               # over the ppo block; each point's runs go to <out>/<point>/
      lr3e-4: {learning_rate: 3.0e-4}
    rule: {control: paper, candidate: lr3e-4}   # optional: how benchmarks/study/report.py chooses

``tasks`` may instead map each task to what is its own (a study's per-task settings)::

    tasks:
      MidNav: {}
      MidPlan:
        ppo: {learning_rate: 1.0e-3}       # over the file's ppo block
        frames: 61440                      # over the file's frames
        run: {eval_every: 10240}           # over the file's run block
        extra_seeds: {scratch: [3, 4]}     # more seeds for some of the agents

Runs go in the order agent, task, seed (an agent's extra seeds right after its others), so a
sweep stopped early leaves whole agents, and the zoo's first agents (its baselines) are done on
every task before the next agent starts. With ``shuffle: N`` they go seed by seed instead (in
increasing order), and within a seed in an order drawn from N: a study that lands on many machines,
one after the other, gives every agent the same mix of them (a run's kind of machine cannot follow
its agent), and the order of the others holds when runs are added or taken out.

Finished runs (their results files exist) are skipped, a run that was stopped resumes from its
checkpoint, and a run that another process is training is left to it, so a sweep can be started
again (or twice at once) until it is done. A file named ``DRAIN`` in the sweep's ``--out`` drains
it: no run starts after the file appears, and those in flight finish (stop a sweep that way before
its machine goes, and no run's work is lost with it); its workers end with it however it ends (a run
killed so resumes from its last checkpoint).
"""

from __future__ import annotations

import hashlib
import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import fields
from multiprocessing import get_context
from pathlib import Path

import yaml
from tqdm import tqdm

from midbench.evaluate import die_with_parent

from .config import PPOConfig, RunConfig, run_directory
from .train import RunBusy, train_run

DRAIN = "DRAIN"  # in a sweep's out directory: start no more runs
ZOO_KEYS = {"frames", "tasks", "agents", "seeds", "agent_seeds", "run", "ppo", "search", "shuffle", "rule"}
TASK_KEYS = {"ppo", "frames", "run", "extra_seeds"}


def load_zoo(path: str | Path, agents: list[str] | None = None, tasks: list[str] | None = None,
             points: list[str] | None = None, seeds: list[int] | None = None) -> list[RunConfig]:
    """The runs of a zoo file, checked (tasks, agent names, fields) before anything runs.
    ``agents`` replaces the file's agents (its settings, seeds and extra seeds of those agents
    kept: another agent under a study's protocol), ``tasks`` keeps only those of its tasks,
    ``points`` only those of its search's points and ``seeds`` only the runs of those seeds."""
    path = Path(path)
    try:
        zoo = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as error:
        raise ValueError(f"cannot read zoo file {path}: {error}") from None
    if not isinstance(zoo, dict):
        raise ValueError(f"{path}: a zoo file is a mapping with the keys {sorted(ZOO_KEYS)}")
    unknown = sorted(set(zoo) - ZOO_KEYS)
    missing = sorted({"tasks", "agents", "seeds"} - set(zoo))
    if unknown or missing:
        raise ValueError(f"{path}: unknown keys {unknown}, missing keys {missing}; allowed: {sorted(ZOO_KEYS)}")
    run_fields = {f.name for f in fields(RunConfig)} - {"task", "agent", "seed", "ppo", "frames", "variant"}
    ppo_fields = {f.name for f in fields(PPOConfig)}
    overrides, ppo = zoo.get("run") or {}, zoo.get("ppo") or {}
    search = zoo.get("search") or {"": {}}
    if not isinstance(search, dict) or not all(isinstance(v, dict) for v in search.values()):
        raise ValueError(f"{path}: search maps point names to PPOConfig fields, e.g. {{lr3e-4: {{learning_rate: "
                         "3.0e-4}}}")
    _check_rule(path, zoo.get("rule"), search)
    search = _only(path, "search point", {str(name): point for name, point in search.items()}, points)
    settings = _only(path, "task", _task_settings(path, zoo["tasks"], [str(a) for a in zoo["agents"]]), tasks)
    agents = [str(a) for a in zoo["agents"]] if agents is None else list(dict.fromkeys(agents))
    checks = [("run", overrides, run_fields), ("ppo", ppo, ppo_fields)]
    checks += [(f"search point {name!r}", point, ppo_fields) for name, point in search.items()]
    checks += [(f"task {task}'s ppo", own.get("ppo") or {}, ppo_fields) for task, own in settings.items()]
    checks += [(f"task {task}'s run", own.get("run") or {}, run_fields) for task, own in settings.items()]
    for name, given, allowed in checks:
        bad = sorted(set(given) - allowed)
        if bad:
            raise ValueError(f"{path}: {name} has unknown fields {bad}; allowed: {sorted(allowed)}")
    own_seeds = _agent_seeds(path, zoo.get("agent_seeds") or {}, [str(a) for a in zoo["agents"]])
    runs = []
    for variant, point in search.items():
        for agent in agents:
            for task, own in settings.items():
                extra = own.get("extra_seeds") or {}
                base = own_seeds.get(str(agent), zoo["seeds"])
                agent_seeds = [int(seed) for seed in list(base) + list(extra.get(str(agent), []))]
                if len(set(agent_seeds)) != len(agent_seeds):
                    raise ValueError(f"{path}: {agent} on {task} is given a seed twice ({agent_seeds}); give each once")
                for seed in agent_seeds:
                    config = RunConfig(task=task, agent=str(agent), seed=seed,
                                       frames=int(own.get("frames", zoo.get("frames", 100_000))),
                                       ppo=PPOConfig(**{**ppo, **(own.get("ppo") or {}), **point}),
                                       variant=str(variant), **{**overrides, **(own.get("run") or {})})
                    try:
                        config.check()
                    except ValueError as error:
                        raise ValueError(f"{path}: {error}") from None
                    runs.append(config)
    if "shuffle" in zoo:
        runs = _shuffled(path, runs, zoo["shuffle"])
    return _of_seeds(path, runs, seeds)


def _shuffled(path: Path, runs: list[RunConfig], shuffle) -> list[RunConfig]:
    """``runs`` seed by seed, each seed's runs in an order drawn from ``shuffle``: a run's place is a
    hash of ``shuffle`` and its identity, so the order of the others holds when runs are added or
    taken out (and on any Python)."""
    if not isinstance(shuffle, int) or isinstance(shuffle, bool):
        raise ValueError(f"{path}: shuffle is a whole number (the order's seed), not {shuffle!r}")

    def place(run: RunConfig) -> tuple[int, str]:
        identity = f"{shuffle}/{run.variant}/{run.task}/{run.agent}/{run.seed}"
        return run.seed, hashlib.sha256(identity.encode()).hexdigest()

    return sorted(runs, key=place)


def _of_seeds(path: Path, runs: list[RunConfig], seeds: list[int] | None) -> list[RunConfig]:
    if seeds is None:
        return runs
    strangers = sorted(set(seeds) - {r.seed for r in runs})
    if strangers:
        raise ValueError(f"{path} has no run of seed {', '.join(map(str, strangers))}; its seeds: "
                         f"{', '.join(map(str, sorted({r.seed for r in runs})))}")
    return [r for r in runs if r.seed in seeds]


def _agent_seeds(path: Path, given, agents: list[str]) -> dict[str, list]:
    """``agent_seeds``: the agents that take other seeds than the file's ``seeds`` (a study's cut), checked."""
    if not isinstance(given, dict) or not all(isinstance(v, list) for v in given.values()):
        raise ValueError(f"{path}: agent_seeds maps agents to lists of seeds, e.g. {{max_coverage:k2: [0, 1, 2]}}")
    strangers = sorted(set(given) - set(agents))
    if strangers:
        raise ValueError(f"{path}: agent_seeds names agents that are not in agents: {strangers}")
    return {str(agent): seeds for agent, seeds in given.items()}


def _task_settings(path: Path, tasks, agents: list[str]) -> dict[str, dict]:
    """``tasks`` as a mapping task -> its own settings (a list of tasks has none), checked."""
    if isinstance(tasks, list):
        return {str(task): {} for task in tasks}
    if not isinstance(tasks, dict) or not all(isinstance(v, dict) or v is None for v in tasks.values()):
        raise ValueError(f"{path}: tasks is a list of tasks or a mapping of each task to its settings "
                         f"({', '.join(sorted(TASK_KEYS))})")
    settings = {str(task): own or {} for task, own in tasks.items()}
    for task, own in settings.items():
        bad = sorted(set(own) - TASK_KEYS)
        if bad:
            raise ValueError(f"{path}: task {task} has unknown keys {bad}; allowed: {sorted(TASK_KEYS)}")
        for key in ("ppo", "run"):
            if not isinstance(own.get(key) or {}, dict):
                raise ValueError(f"{path}: task {task}'s {key} maps fields to values, e.g. {{eval_every: 10240}}")
        if "frames" in own and (not isinstance(own["frames"], int) or isinstance(own["frames"], bool)):
            raise ValueError(f"{path}: task {task}'s frames is a whole number of frames, not {own['frames']!r}")
        extra = own.get("extra_seeds") or {}
        if not isinstance(extra, dict) or not all(isinstance(v, list) for v in extra.values()):
            raise ValueError(f"{path}: task {task}'s extra_seeds maps agents to lists of seeds, "
                             "e.g. {scratch: [3, 4]}")
        strangers = sorted(set(extra) - set(agents))
        if strangers:
            raise ValueError(f"{path}: task {task}'s extra_seeds names agents that are not in agents: {strangers}")
    return settings


def _check_rule(path: Path, rule, search: dict) -> None:
    """A search's registered choice: ``{control: P, candidate: Q}``, two of its points."""
    if rule is None:
        return
    points = sorted(map(str, search))
    if not isinstance(rule, dict) or set(rule) != {"control", "candidate"} or not set(map(str, rule.values())) <= set(
            points):
        raise ValueError(f"{path}: rule is {{control: P, candidate: Q}} with P and Q among the search's points "
                         f"{points}; got {rule!r}")


def _only(path: Path, what: str, named: dict[str, dict], chosen: list[str] | None) -> dict[str, dict]:
    """The entries of ``named`` (a file's tasks or search points) that ``chosen`` names, all where None."""
    if chosen is None:
        return named
    strangers = [name for name in chosen if name not in named]
    if strangers:
        raise ValueError(f"{path} has no {what} {', '.join(strangers)}; its {what}s: {', '.join(named)}")
    return {name: own for name, own in named.items() if name in chosen}


def is_finished(config: RunConfig, out: str | Path) -> bool:
    run_dir = run_directory(out, config.task, config.agent, config.seed, config.variant)
    return all((run_dir / f"results_{split}.json").is_file() for split in config.final_splits)


def _train_quietly(config: RunConfig, out: str) -> str | None:
    import torch

    torch.set_num_threads(1)  # one core per run: the pool is the parallelism
    return _train_unless_busy(config, out, progress=False)


def draining(out: str | Path) -> bool:
    return (Path(out) / DRAIN).is_file()


def _train_unless_busy(config: RunConfig, out, progress: bool = True) -> str | None:
    """The run's results file, or None when another process is training it or the sweep drains."""
    if draining(out):
        return None
    try:
        return str(train_run(config, out, progress=progress))
    except RunBusy as busy:
        tqdm.write(f"skipped: {busy}")
        return None


def run_local(runs: list[RunConfig], out: str | Path, workers: int = 1) -> list[str]:
    """Train the unfinished ``runs`` under ``out`` in this process or ``workers`` processes (a run
    another process holds is left to it); returns the results files trained now."""
    todo = [r for r in runs if not is_finished(r, out)]
    bar = tqdm(total=len(runs), initial=len(runs) - len(todo), desc="runs", unit="run")
    done = []
    if workers <= 1:
        for config in todo:
            done.append(_train_unless_busy(config, out))
            bar.update()
    else:
        # a worker ends with the sweep, however the sweep ends: a run resumes from its last checkpoint
        with ProcessPoolExecutor(workers, mp_context=get_context("spawn"), initializer=die_with_parent,
                                 initargs=(os.getpid(),)) as pool:
            futures = [pool.submit(_train_quietly, config, str(out)) for config in todo]
            for future in as_completed(futures):
                done.append(future.result())
                bar.update()
    bar.close()
    return [d for d in done if d is not None]


def run_ray(runs: list[RunConfig], out: str | Path, address: str | None = None) -> list[str]:
    """The same runs as Ray tasks, one CPU each (``pip install -e ".[ray]"``); ``address`` joins a
    running cluster, else a local Ray instance starts."""
    try:
        import ray
    except ImportError:
        raise ValueError("the ray backend needs Ray: pip install -e \".[ray]\"") from None
    started = not ray.is_initialized()
    if started:
        ray.init(address=address, include_dashboard=False, log_to_driver=False)
    try:
        remote = ray.remote(num_cpus=1)(_train_quietly)
        todo = [r for r in runs if not is_finished(r, out)]
        pending = [remote.remote(config, str(Path(out).resolve())) for config in todo]
        done = []
        with tqdm(total=len(runs), initial=len(runs) - len(todo), desc="runs (ray)", unit="run") as bar:
            while pending:
                ready, pending = ray.wait(pending, num_returns=1)
                done += [d for d in ray.get(ready) if d is not None]
                bar.update(len(ready))
        return done
    finally:
        if started:
            ray.shutdown()
