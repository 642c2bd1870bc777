"""The baseline zoo's commands: ``train``, ``sweep`` and ``bench-train``."""

from __future__ import annotations

from pathlib import Path

import click

from .cli_scoring import TASK_CHOICE


@click.command()
@click.option("--task", type=TASK_CHOICE, required=True)
@click.option("--agent", required=True, help="scratch, blind, random_projection, pixels, random_actions, "
                                             "feature:<name>, max_coverage:k<k>, random_set:k<k>:s<seed>.")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--frames", type=int, default=100_000, show_default=True, help="Environment frames to train for.")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=Path("runs"), show_default=True)
@click.option("--eval-every", type=click.IntRange(1), default=10_240, show_default=True,
              help="Frames between test-curve points.")
@click.option("--eval-episodes", type=click.IntRange(1), default=8, show_default=True,
              help="Frozen episodes of the main test building per test-curve point.")
@click.option("--final-split", type=click.Choice(["val", "test"]), default="test", show_default=True)
@click.option("--final-episodes", type=click.IntRange(1),
              help="Final evaluation on the first N episodes of each building (default: all).")
@click.option("--bank", type=click.Path(file_okay=False), help="Feature bank directory (default: the shipped bank).")
@click.option("--n-envs", type=click.IntRange(1), default=8, show_default=True)
@click.option("--epochs", type=click.IntRange(1), default=8, show_default=True, help="PPO epochs per rollout.")
def train(task, agent, seed, frames, out, eval_every, eval_episodes, final_split, final_episodes, bank, n_envs,
          epochs):
    """Train one zoo agent with PPO; write its run directory (resumes a stopped run)."""
    from .baselines.train import PPOConfig, RunConfig, train_run

    config = RunConfig(task=task, agent=agent, seed=seed, frames=frames, eval_every=eval_every,
                       eval_episodes=eval_episodes, checkpoint_every=eval_every, final_split=final_split,
                       final_episodes=final_episodes, bank=bank, ppo=PPOConfig(n_envs=n_envs, n_epochs=epochs))
    try:
        results = train_run(config, out)
    except ValueError as error:
        raise click.ClickException(str(error)) from None
    click.echo(f"{agent} on {task}, seed {seed}: results -> {results}")


@click.command()
@click.argument("zoo", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=Path("runs"), show_default=True)
@click.option("--backend", type=click.Choice(["local", "ray"]), default="local", show_default=True)
@click.option("--workers", type=click.IntRange(1), default=1, show_default=True, help="Local worker processes.")
@click.option("--address", help="Ray cluster address (default: start a local Ray instance).")
@click.option("--dry-run", is_flag=True, help="List the runs and whether they are finished; train nothing.")
def sweep(zoo, out, backend, workers, address, dry_run):
    """Run every task x agent x seed of a zoo file; finished runs are skipped."""
    from .baselines.sweep import is_finished, load_zoo, run_local, run_ray

    try:
        runs = load_zoo(zoo)
        if dry_run:
            for r in runs:
                click.echo(f"{r.task:10s} {r.agent:28s} seed {r.seed}  "
                           f"{'finished' if is_finished(r, out) else 'to run'}")
            return
        done = run_ray(runs, out, address) if backend == "ray" else run_local(runs, out, workers)
    except ValueError as error:
        raise click.ClickException(str(error)) from None
    click.echo(f"{len(runs)} runs in {zoo.name}; {len(done)} trained now, results under {out}")


@click.command("bench-train")
@click.option("--task", type=TASK_CHOICE, default="MidPlan", show_default=True)
@click.option("--agents", default="scratch,feature:normal", show_default=True)
@click.option("--frames", type=click.IntRange(1024), default=8192, show_default=True)
@click.option("--repeats", type=click.IntRange(1), default=3, show_default=True)
@click.option("--epochs", type=click.IntRange(1), default=8, show_default=True, help="PPO epochs per rollout.")
@click.option("--bank", type=click.Path(file_okay=False))
def bench_train(task, agents, frames, repeats, epochs, bank):
    """Training throughput (env frames per second, learning included, no evaluations): median of repeats,
    with the share of time spent collecting rollouts and in PPO updates."""
    from .baselines.bench import training_throughput

    for agent in agents.split(","):
        result = training_throughput(task, agent.strip(), frames, repeats, bank, epochs)
        click.echo(f"{agent:24s} {task}, {epochs} epochs: {result['frames_per_second']:.0f} frames/s "
                   f"(rollouts {result['rollout_share']:.0%}, updates {result['update_share']:.0%}; "
                   f"median of {repeats} x {frames} frames)")


COMMANDS = (train, sweep, bench_train)
