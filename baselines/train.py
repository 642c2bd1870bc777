"""``midbench train``: one zoo agent, one task, one seed, trained with PPO (stable-baselines3).

Every hyperparameter is in :class:`~.config.PPOConfig` (paper values where the paper gives them)
and :class:`~.config.RunConfig`. A run directory ``OUT/<task>/<agent>/seed<seed>/`` holds

- ``config.json``: the run's configuration, versions, the features, the random-projection seed,
  and ``compute``: the precision and device the run resolved to and the hardware it saw;
- ``model.zip``: the latest checkpoint (written atomically every ``checkpoint_every`` frames and at
  the end); a killed run resumes from it;
- ``curves.csv``: ``frames,split,mean_return,episodes,success,mean_length``: the mean return,
  success rate (blank on MidExplore) and episode length of the training episodes that ended since
  the last point (``train``, train buildings) and of the first ``eval_episodes`` frozen episodes of
  the main test building (``test``), every ``eval_every`` frames (runs before study-2.1 have the
  first four columns only);
- ``learner.csv``: ``frames`` and, for each of PPO's updates, its statistics as stable-baselines3
  computes them (:data:`~.ppo.UPDATE_STATISTICS`: the policy's mean entropy, the value loss, the
  approximate KL, the clipped fraction, the value's explained variance): a collapsing entropy or a
  value that explains nothing shows here before it shows in the curves (runs before study-2.1 have none);
- ``results_<split>.json``: the final evaluation in the scoring harness's format (all frozen
  episodes of the split, or the first ``final_episodes`` of each building), one file a split of
  ``final_split`` (``both``: test and val);
- ``compute.json``: the wall seconds spent training (test-curve evaluations included and also
  counted apart) and in the final evaluation, summed over resumes (up to each checkpoint), the
  torch threads (what a study's compute budget is measured with), and the frames at which the
  training resumed from a checkpoint, if it ever did (``resumed_at_frames``): a run trained in one
  go is reproduced exactly by training it again; a resumed one restarts its envs at the checkpoint.

A finished run (its results files exist) is never trained again, and a run that another process
is training (it holds the run directory's ``.lock``) is refused with :class:`RunBusy`, so two
sweeps over one output directory share the work instead of corrupting a run.
"""

from __future__ import annotations

import contextlib
import csv
import fcntl
import json
import math
import os
import platform
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

import midbench
from midbench import precision as numerics
from midbench.agents import results_name
from midbench.envs import splits
from midbench.envs.tasks import DEFAULT_RESOLUTION
from midbench.evaluate import ChunkRunner, plan_chunks
from midbench.results import Results, save

from .agents import parse_agent
from .config import PPOConfig, RunConfig, run_directory
from .frame_encoder import FrameEncoder
from .ppo import UPDATE_STATISTICS, MidBenchPPO
from .zoo_agent import RunAgentSource, ZooAgent

# Episodes a run's evaluations (test curves, final splits) step in lockstep, one policy call a step:
# a curve point's 32 episodes at once (a MidExplore curve point of scratch took 136.7 s against 183.1 s
# at 8: PROTOCOL.md, study-2.1, "Cheaper runs"). The episodes do not depend on it (each samples from a
# stream of its own; tested in fp32 and bf16).
EVAL_BATCH = 32


def _encoder_card(encoder) -> dict | None:
    """What a run records of an encoder file: enough to refuse a changed one and to name it."""
    file = getattr(encoder, "encoder_file", None)
    if file is None:
        return None
    return {**file.card(), "path": str(file.path), "features": list(file.shape)}


def _config_document(config: RunConfig, spec, encoder) -> dict:
    precision, device = config.compute()
    return {**asdict(config), "features": list(spec.features), "encoder": _encoder_card(encoder),
            "bank_weights": getattr(encoder, "bank_weights", None),
            "random_projection_seed": getattr(encoder, "random_projection_seed", None),
            "compute": {"precision": precision, "device": device, "hardware": numerics.hardware()},
            "versions": {"midbench": midbench.__version__, "benchmark": splits.benchmark_version(),
                         "torch": torch.__version__, "python": platform.python_version()}}


def _check_same_run(path: Path, document: dict) -> None:
    stored = json.loads(path.read_text())
    stored["ppo"] = {**asdict(PPOConfig()), **stored.get("ppo", {})}  # a field added since: the run had its default
    keys = ("task", "agent", "seed", "frames", "ppo", "features", "final_split", "final_episodes")
    different = [k for k in keys if stored.get(k) != document.get(k)]
    old, new = stored.get("encoder") or {}, document.get("encoder") or {}
    if old.get("sha256") != new.get("sha256"):
        different.append(f"the encoder file: SHA-256 {old.get('sha256', 'none')[:12]} there, "
                         f"{new.get('sha256', 'none')[:12]} now (the file changed)")
    if "bank_weights" in stored and stored["bank_weights"] != document["bank_weights"]:  # older runs lack it
        different.append("the bank's weights files (another bank, or retrained)")
    if run_precision(stored) != document["compute"]["precision"]:
        different.append(f"precision: {run_precision(stored)} there, {document['compute']['precision']} now")
    if different:
        raise ValueError(f"{path} belongs to another run (it differs in {different}); "
                         "use another --out or remove that run directory")


def run_precision(config_document: dict) -> str:
    """The precision a run directory's config.json trained in (runs of MidBench 1.0 trained in fp32)."""
    return config_document.get("compute", {}).get("precision", "fp32")


class FramesTable:
    """A run's CSV of rows keyed by ``frames``, rewritten whole at each checkpoint; on resume the rows
    up to the checkpoint are kept and those past it dropped."""

    FIELDS: tuple[str, ...] = ("frames",)

    def __init__(self, path: Path, up_to_frames: int | None = None):
        self.path, self.rows = path, []
        if up_to_frames is not None and path.is_file():
            with path.open() as f:
                self.rows = [r for r in csv.DictReader(f) if int(r["frames"]) <= up_to_frames]

    def write(self) -> None:
        temporary = self.path.with_suffix(".csv.partial")
        with temporary.open("w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=self.FIELDS)
            writer.writeheader()
            writer.writerows(self.rows)
        os.replace(temporary, self.path)


class LearnerLog(FramesTable):
    """``learner.csv``: one row for each of PPO's updates."""

    FIELDS = ("frames", *UPDATE_STATISTICS)

    def add(self, frames: int, statistics: dict[str, float]) -> None:
        self.rows.append({"frames": frames, **statistics})


class Curves(FramesTable):
    """``curves.csv``: the train and test points."""

    FIELDS = ("frames", "split", "mean_return", "episodes", "success", "mean_length")

    def add(self, frames: int, split: str, episodes: list[dict]) -> None:
        """One point from episodes' ``return``, ``length`` and ``success`` (None where the task has none)."""
        if episodes:
            successes = [e["success"] for e in episodes if e.get("success") is not None]
            self.rows.append({"frames": frames, "split": split,
                              "mean_return": float(np.mean([e["return"] for e in episodes])),
                              "episodes": len(episodes),
                              "success": float(np.mean(successes)) if successes else "",
                              "mean_length": float(np.mean([e["length"] for e in episodes]))})


class Stopwatch:
    """Wall seconds by phase, kept in ``compute.json`` and summed over resumes (a run killed
    between checkpoints loses the seconds since its last write)."""

    def __init__(self, path: Path):
        self.path = path
        kept = json.loads(path.read_text()) if path.is_file() else {}
        self.saved = kept.get("wall_seconds", {})
        self.resumed_at_frames: list[int] = kept.get("resumed_at_frames", [])
        self.started: dict[str, float] = {}

    @contextlib.contextmanager
    def timing(self, phase: str):
        self.started[phase] = time.perf_counter()
        try:
            yield
        finally:
            self.saved[phase] = self.saved.get(phase, 0.0) + time.perf_counter() - self.started.pop(phase)

    def write(self) -> None:
        now = time.perf_counter()
        totals = {phase: self.saved.get(phase, 0.0) + (now - self.started[phase] if phase in self.started else 0.0)
                  for phase in sorted(set(self.saved) | set(self.started))}
        self.path.write_text(json.dumps({"wall_seconds": totals, "torch_threads": torch.get_num_threads(),
                                         "resumed_at_frames": self.resumed_at_frames}, indent=1) + "\n")


def policy_runner(agent: ZooAgent, name: str, task: str, split: str, batch: int = EVAL_BATCH) -> ChunkRunner:
    """The harness's chunk runner for an in-memory zoo agent (keep it to reuse its envs; close it)."""
    return ChunkRunner(RunAgentSource(agent, name, resolution=agent.resolution), task, split, batch, step_limit=60.0)


def results_agent_name(config: RunConfig, encoder) -> str:
    """The agent name of a run's results: the zoo name, an encoder file's ``encoder:<NAME>``, with
    ``@<resolution>px`` off the benchmark's 64 x 64."""
    file = getattr(encoder, "encoder_file", None)
    return results_name(file.agent_name, file.resolution) if file is not None else config.agent


def evaluate_policy(runner: ChunkRunner, seed: int, episodes_per_building: int | None,
                    buildings: list[str] | None = None) -> list[dict]:
    """Episode records of the runner's agent on frozen episodes of its split."""
    records = []  # the agent samples with its own generator: training's random stream does not move
    for chunk in plan_chunks(runner.task, runner.split, [seed], buildings, episodes_per_building, batch=runner.batch):
        records += runner.run(chunk)
    return records


def _save_model(model, path: Path) -> None:
    temporary = path.with_name("model.partial.zip")
    model.save(temporary)
    os.replace(temporary, path)


class RunBusy(ValueError):
    """Another process is training this run directory."""


@contextlib.contextmanager
def _locked(run_dir: Path):
    """Hold the run directory's lock (released when this process ends, however it ends)."""
    run_dir.mkdir(parents=True, exist_ok=True)
    with (run_dir / ".lock").open("w") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise RunBusy(f"{run_dir} is being trained by another process") from None
        yield


def train_run(config: RunConfig, out: str | Path, progress: bool = True) -> Path:
    """Train (or resume, or skip when finished) one run; returns its results file. Raises
    :class:`RunBusy` when another process is training it."""
    config.check()
    run_dir = run_directory(out, config.task, config.agent, config.seed, config.variant)
    with _locked(run_dir):
        return _train_locked(config, run_dir, progress)


def _train_locked(config: RunConfig, run_dir: Path, progress: bool) -> Path:
    results_paths = [run_dir / f"results_{split}.json" for split in config.final_splits]
    spec = parse_agent(config.agent, config.affinity, config.seed)
    precision, device = config.compute()
    encoder = FrameEncoder(spec, config.seed, config.bank, precision, device) if spec.encodes else None
    document = _config_document(config, spec, encoder)
    config_path = run_dir / "config.json"
    if config_path.is_file():
        _check_same_run(config_path, document)
    if all(path.is_file() for path in results_paths):
        return results_paths[0]
    config_path.write_text(json.dumps(document, indent=1) + "\n")
    torch.set_num_threads(max(1, torch.get_num_threads()))
    stopwatch = Stopwatch(run_dir / "compute.json")
    agent = ZooAgent(None, spec, seed=config.seed) if not spec.trains else _learn(config, spec, encoder, run_dir, progress, stopwatch)
    name = results_agent_name(config, encoder)
    for split, path in zip(config.final_splits, results_paths, strict=True):
        if not path.is_file():
            _final_evaluation(config, agent, name, split, path, stopwatch)
    return results_paths[0]


def _final_evaluation(config: RunConfig, agent: ZooAgent, name: str, split: str, path: Path,
                      stopwatch: Stopwatch) -> None:
    """Score the trained agent on every frozen episode of ``split`` (or the first ``final_episodes``)
    and write its results file; the seconds go to ``compute.json``'s ``final_evaluation``."""
    runner = policy_runner(agent, name, config.task, split)
    try:
        with stopwatch.timing("final_evaluation"):
            records = evaluate_policy(runner, config.seed, config.final_episodes)
    finally:
        runner.close()
    stopwatch.write()
    save(Results(config.task, split, name, records, [config.seed]), path)


def _new_model(config: RunConfig, venv):
    from .networks import MidBenchExtractor, MidBenchPolicy

    p = config.ppo
    precision, device = config.compute()
    return MidBenchPPO(MidBenchPolicy, venv, learning_rate=p.learning_rate, n_steps=p.n_steps, batch_size=p.batch_size,
               n_epochs=p.n_epochs, gamma=p.gamma, gae_lambda=p.gae_lambda, clip_range=p.clip_range,
               ent_coef=p.ent_coef, vf_coef=p.vf_coef, max_grad_norm=p.max_grad_norm, seed=config.seed,
               device=device, verbose=0,
               policy_kwargs={"features_extractor_class": MidBenchExtractor, "net_arch": [],
                              "features_extractor_kwargs": {"precision": precision},
                              # bf16 also takes torch's fused Adam (one kernel for all tensors), with the
                              # eps SB3 gives Adam by default (None: SB3's defaults, fp32 as it was)
                              "optimizer_kwargs": {"eps": 1e-5, "fused": True} if precision == "bf16" else None})


def _load_model(path: Path, venv, device: str):
    try:
        return MidBenchPPO.load(path, env=venv, device=device)
    except Exception as error:
        raise ValueError(f"checkpoint {path} cannot be resumed (corrupt, or made for another agent or task): "
                         f"{type(error).__name__}: {error}") from None


def _learn(config: RunConfig, spec, encoder, run_dir: Path, progress: bool, stopwatch: Stopwatch) -> ZooAgent:
    from stable_baselines3.common.callbacks import BaseCallback

    from .vec import make_training_env

    precision, device = config.compute()
    venv = make_training_env(config.task, spec, encoder, config.ppo.n_envs, config.seed,
                             channels_last_images=precision == "bf16",
                             resolution=getattr(encoder, "resolution", DEFAULT_RESOLUTION),
                             reward_scale=config.ppo.reward_scale)
    checkpoint = run_dir / "model.zip"
    model = _load_model(checkpoint, venv, device) if checkpoint.is_file() else _new_model(config, venv)
    resumed = checkpoint.is_file()
    if resumed and model.num_timesteps < config.frames:
        stopwatch.resumed_at_frames.append(int(model.num_timesteps))
    curves = Curves(run_dir / "curves.csv", model.num_timesteps if resumed else None)
    learner = LearnerLog(run_dir / "learner.csv", model.num_timesteps if resumed else None)
    agent = ZooAgent(model, spec, encoder, seed=config.seed)
    # its envs serve every test-curve point
    test_runner = policy_runner(agent, results_agent_name(config, encoder), config.task, "test")

    class Progress(BaseCallback):
        def _on_training_start(self):
            self.bar = tqdm(total=config.frames, initial=self.num_timesteps, unit="frame", disable=not progress,
                            desc=f"{results_agent_name(config, encoder)} on {config.task} seed {config.seed}")
            self.train_episodes, self.next_eval = [], _next_multiple(self.num_timesteps, config.eval_every)
            self.next_checkpoint = _next_multiple(self.num_timesteps, config.checkpoint_every)
            if self.num_timesteps == 0:
                self._evaluate()

        def _log_update(self):
            if self.model.last_update is not None:
                learner.add(*self.model.last_update)
                self.model.last_update = None

        def _on_rollout_start(self):  # the update before this rollout is done
            self._log_update()

        def _on_step(self) -> bool:
            self.bar.update(self.training_env.num_envs)
            self.train_episodes += [{"return": info["episode"]["r"], "length": info["episode"]["l"],
                                     "success": info.get("success")} for info in self.locals["infos"] if "episode" in info]
            if self.num_timesteps >= self.next_eval:
                self._evaluate()
                self.next_eval += config.eval_every
            if self.num_timesteps >= self.next_checkpoint:
                _save_model(self.model, checkpoint)
                curves.write()
                learner.write()
                stopwatch.write()
                self.next_checkpoint += config.checkpoint_every
            return True

        def _evaluate(self):
            self.last_eval = self.num_timesteps
            curves.add(self.num_timesteps, "train", self.train_episodes)
            self.train_episodes = []
            with stopwatch.timing("test_curve_evaluation"):
                records = evaluate_policy(test_runner, config.seed, config.eval_episodes,
                                          buildings=splits.buildings(config.task, "test")[:1])
            curves.add(self.num_timesteps, "test", records)
            self.bar.set_postfix(test_return=f"{np.mean([r['return'] for r in records]):.2f}")

        def _on_training_end(self):
            self._log_update()  # the last rollout's update
            if getattr(self, "last_eval", None) != self.num_timesteps:
                self._evaluate()
            self.bar.close()

    remaining = config.frames - model.num_timesteps
    if remaining > 0:
        with stopwatch.timing("training"):
            model.learn(total_timesteps=remaining, callback=Progress(), reset_num_timesteps=not resumed)
    _save_model(model, checkpoint)
    curves.write()
    learner.write()
    venv.close()
    test_runner.close()
    return agent


def _next_multiple(frames: int, every: int) -> int:
    return (frames // every + 1) * every if every > 0 else math.inf
