"""The baseline zoo's commands: ``train``, ``sweep`` and ``bench-train``."""

from __future__ import annotations

from pathlib import Path

import click
from click.core import ParameterSource

from midbench.baselines.agents import ALLOWED
from midbench.baselines.config import FINAL_SPLITS, PPOConfig, RunConfig

from .cli_options import SEED, TASK_CHOICE, THREADS, optional_comma_list
from .precision import DEVICES, PRECISIONS

RUN = RunConfig(task="", agent="")  # the defaults every option below shows
PPO = PPOConfig()
# `midbench train --quick` and `sweep --quick`: a run that goes through every stage on a small budget (issue 39)
QUICK = {"frames": 2048, "eval_every": 1024, "eval_episodes": 2, "final_split": "val", "final_episodes": 1}
QUICK_FLAGS = " ".join(f"--{name.replace('_', '-')} {value}" for name, value in QUICK.items())


@click.command()
@click.option("--task", type=TASK_CHOICE, required=True)
@click.option("--agent", required=True, help=f"{ALLOWED}.")
@click.option("--seed", type=SEED, default=RUN.seed, show_default=True)
@click.option("--frames", type=click.IntRange(1), default=RUN.frames, show_default=True,
              help="Environment frames to train for.")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=Path("runs"), show_default=True)
@click.option("--eval-every", type=click.IntRange(1), default=RUN.eval_every, show_default=True,
              help="Frames between test-curve points (and checkpoints).")
@click.option("--eval-episodes", type=click.IntRange(1), default=RUN.eval_episodes, show_default=True,
              help="Frozen episodes of the main test building per test-curve point.")
@click.option("--final-split", type=click.Choice(list(FINAL_SPLITS)), default=RUN.final_split, show_default=True,
              help="The split the final evaluation scores (both: test, then val).")
@click.option("--final-episodes", type=click.IntRange(1),
              help="Final evaluation on the first N episodes of each building (default: all).")
@click.option("--bank", type=click.Path(file_okay=False), help="Feature bank directory (default: the shipped bank).")
@click.option("--learning-rate", type=click.FloatRange(0, min_open=True), default=PPO.learning_rate, show_default=True)
@click.option("--ent-coef", type=click.FloatRange(0), default=PPO.ent_coef, show_default=True,
              help="PPO's entropy bonus.")
@click.option("--vf-coef", type=click.FloatRange(0), default=PPO.vf_coef, show_default=True,
              help="PPO's value-loss weight.")
@click.option("--reward-scale", type=click.FloatRange(0, min_open=True), default=PPO.reward_scale, show_default=True,
              help="PPO learns from the rewards times this (curves and results keep the env's).")
@click.option("--n-envs", type=click.IntRange(1), default=PPO.n_envs, show_default=True)
@click.option("--n-steps", type=click.IntRange(1), default=PPO.n_steps, show_default=True,
              help="Steps per env in a rollout.")
@click.option("--epochs", type=click.IntRange(1), default=PPO.n_epochs, show_default=True,
              help="PPO epochs per rollout.")
@click.option("--batch-size", type=click.IntRange(1), default=PPO.batch_size, show_default=True,
              help="PPO minibatch size (a divisor of n-envs x n-steps).")
@click.option("--precision", type=click.Choice(PRECISIONS), default=RUN.precision, show_default=True,
              help="bf16: towers and frozen encoders under bf16 autocast (fp32 weights and heads); auto: bf16 on "
                   "CUDA or a CPU with bf16 matrix units, else fp32.")
@click.option("--device", type=click.Choice(DEVICES), default=RUN.device, show_default=True)
@THREADS
@click.option("--quick", is_flag=True,
              help=f"Try it out: {QUICK_FLAGS} unless given (a partial final evaluation: its results cannot be "
                   "submitted).")
@click.pass_context
def train(context, task, agent, seed, frames, out, eval_every, eval_episodes, final_split, final_episodes, bank,
          learning_rate, ent_coef, vf_coef, reward_scale, n_envs, n_steps, epochs, batch_size, precision, device, threads, quick):
    """Train one zoo agent with PPO; write its run directory (resumes a stopped run). Every other
    hyperparameter is PPOConfig's (baselines/config.py); a zoo file (`midbench sweep`) sets any of them.
    Says what it will do before it starts; the progress bar shows the time left."""
    import torch

    from midbench.baselines.train import train_run

    if quick:
        given = {name for name in QUICK if context.get_parameter_source(name) is not ParameterSource.DEFAULT}
        settings = {name: value for name, value in QUICK.items() if name not in given}
        frames, eval_every = settings.get("frames", frames), settings.get("eval_every", eval_every)
        eval_episodes, final_split = settings.get("eval_episodes", eval_episodes), settings.get("final_split", final_split)
        final_episodes = settings.get("final_episodes", final_episodes)
    torch.set_num_threads(threads)
    click.echo(_plan(task, agent, seed, frames, eval_every, eval_episodes, final_split, final_episodes, threads))
    config = RunConfig(task=task, agent=agent, seed=seed, frames=frames, eval_every=eval_every,
                       eval_episodes=eval_episodes, checkpoint_every=eval_every, final_split=final_split,
                       final_episodes=final_episodes, bank=bank, precision=precision, device=device,
                       ppo=PPOConfig(learning_rate=learning_rate, ent_coef=ent_coef, vf_coef=vf_coef,
                                     reward_scale=reward_scale, n_envs=n_envs,
                                     n_steps=n_steps, n_epochs=epochs, batch_size=batch_size))
    warning = config.learner_warning()
    if warning:
        click.echo(f"warning: {warning}", err=True)
    try:
        results = train_run(config, out)
    except ValueError as error:
        raise click.ClickException(str(error)) from None
    click.echo(f"{agent} on {task}, seed {seed}: results -> {results}")


def _plan(task, agent, seed, frames, eval_every, eval_episodes, final_split, final_episodes, threads) -> str:
    """What `midbench train` is about to do, in one line."""
    from midbench.envs import splits

    scored = []
    for split in FINAL_SPLITS[final_split]:
        per_building = [len(splits.load_episodes(task, b)) for b in splits.buildings(task, split)]
        count = sum(per_building if final_episodes is None else (min(n, final_episodes) for n in per_building))
        scored.append(f"{split} on {count:,} episodes ({len(per_building)} buildings)")
    points = -(-frames // eval_every)
    return (f"{agent} on {task}, seed {seed}, {threads} torch thread(s): {frames:,} training frames, {points} test-curve "
            f"point(s) of {eval_episodes} main-test-building episodes, then {' and '.join(scored)}")


@click.command()
@click.argument("zoo", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=Path("runs"), show_default=True)
@click.option("--backend", type=click.Choice(["local", "ray"]), default="local", show_default=True)
@click.option("--workers", type=click.IntRange(1), default=1, show_default=True, help="Local worker processes.")
@click.option("--address", help="Ray cluster address (default: start a local Ray instance).")
@click.option("--dry-run", is_flag=True, help="List the runs and whether they are finished; train nothing.")
@click.option("--agents", callback=optional_comma_list,
              help="Comma-separated agents to run instead of the file's, under its settings (e.g. "
              "encoder:my_encoder.py under benchmarks/study/study.yaml, the reference study's protocol).")
@click.option("--tasks", callback=optional_comma_list,
              help="Comma-separated tasks of the file to run (default: all of them).")
@click.option("--points", callback=optional_comma_list,
              help="Comma-separated points of the file's search to run (default: all of them).")
@click.option("--seeds", callback=optional_comma_list,
              help="Comma-separated seeds of the file to run (default: all of them).")
@click.option("--quick", is_flag=True,
              help=f"Every run with {QUICK_FLAGS} instead of the file's: a smoke test of the whole flow, whose "
                   "results are partial (use another --out than the real runs').")
def sweep(zoo, out, backend, workers, address, dry_run, agents, tasks, points, seeds, quick):
    """Run every task x agent x seed of a zoo file; finished runs are skipped. Create OUT/DRAIN to
    stop it cleanly: no run starts after that, and those in flight finish."""
    from dataclasses import replace

    from midbench.baselines.sweep import DRAIN, draining, is_finished, load_zoo, run_local, run_ray

    try:
        runs = load_zoo(zoo, agents, tasks, points, _seed_numbers(seeds))
        if quick:
            runs = [replace(r, **QUICK, checkpoint_every=QUICK["eval_every"]) for r in runs]
        if dry_run:
            for r in runs:
                click.echo(f"{r.variant + '  ' if r.variant else ''}{r.task:10s} {r.agent:28s} seed {r.seed}  "
                           f"{r.frames:,} frames  {'finished' if is_finished(r, out) else 'to run'}")
            return
        done = run_ray(runs, out, address) if backend == "ray" else run_local(runs, out, workers)
    except ValueError as error:
        raise click.ClickException(str(error)) from None
    click.echo(f"{len(runs)} runs in {zoo.name}; {len(done)} trained now, results under {out}")
    if draining(out):
        left = sum(not is_finished(r, out) for r in runs)
        click.echo(f"drained ({out / DRAIN} exists): {left} runs not finished; delete that file and run this again "
                   "to go on")


def _seed_numbers(seeds: list[str] | None) -> list[int] | None:
    try:
        return None if seeds is None else [int(seed) for seed in seeds]
    except ValueError:
        raise click.BadParameter(f"{seeds} are not all whole numbers", param_hint="--seeds") from None


@click.command("bench-train")
@click.option("--task", type=TASK_CHOICE, default="MidPlan", show_default=True)
@click.option("--agents", default="scratch,feature:normal", show_default=True)
@click.option("--frames", type=click.IntRange(1024), default=8192, show_default=True)
@click.option("--repeats", type=click.IntRange(1), default=3, show_default=True)
@click.option("--epochs", type=click.IntRange(1), default=8, show_default=True, help="PPO epochs per rollout.")
@click.option("--bank", type=click.Path(file_okay=False))
@click.option("--precisions", default="fp32,bf16", show_default=True,
              help="Precisions to measure side by side (fp32, bf16, auto); the first is the reference of the speed-up.")
@THREADS
@click.option("--device", type=click.Choice(DEVICES), default="cpu", show_default=True)
def bench_train(task, agents, frames, repeats, epochs, bank, precisions, threads, device):
    """Training throughput (env frames per second, learning included, no evaluations) in each precision:
    median of repeats, the share of time in rollouts and in PPO updates, and the updates and env steps
    against the same work done standalone."""
    import torch

    from midbench.baselines.bench import training_throughput

    torch.set_num_threads(threads)
    names = [p.strip() for p in precisions.split(",")]
    bad = [p for p in names if p not in PRECISIONS]
    if bad:
        raise click.BadParameter(f"{bad} are not precisions; allowed: {', '.join(PRECISIONS)}",
                                 param_hint="--precisions")
    click.echo(f"{task}, {epochs} epochs, median of {repeats} x {frames} frames, {threads} torch thread(s)")
    for agent in agents.split(","):
        reference = None
        for precision in names:
            try:
                r = training_throughput(task, agent.strip(), frames, repeats, bank, epochs, precision, device)
            except ValueError as error:
                raise click.ClickException(str(error)) from None
            reference = reference or r["frames_per_second"]
            click.echo(f"{agent.strip():24s} {r['precision']}: {r['frames_per_second']:5.0f} frames/s "
                       f"({r['frames_per_second'] / reference:.2f}x)  rollouts {r['rollout_share']:.0%}, "
                       f"updates {r['update_share']:.0%} | updates {r['update_samples_per_second']:.0f} samples/s "
                       f"vs {r['standalone_update_samples_per_second']:.0f} standalone | env steps "
                       f"{r['env_frames_per_second']:.0f} frames/s vs {r['standalone_env_frames_per_second']:.0f} "
                       "standalone")


COMMANDS = (train, sweep, bench_train)
