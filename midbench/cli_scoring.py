"""The scoring harness's commands: ``evaluate``, ``merge-results``, ``compare``, ``plot`` and
``bench-scoring``."""

from __future__ import annotations

from pathlib import Path

import click

from .cli_options import SEED, SPLIT_CHOICE, TASK_CHOICE, THREADS, comma_list, option_group
from .evaluate import DEFAULT_STEP_LIMIT


def _seeds(text: str | None) -> list[int] | None:
    if text is None:
        return None
    try:
        return [int(s) for s in comma_list(text)]
    except ValueError:
        raise click.BadParameter(f"{text!r} is not a comma-separated list of integers", param_hint="--seeds") from None


@click.command()
@click.argument("agent_file", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--task", type=TASK_CHOICE, required=True)
@click.option("--split", type=SPLIT_CHOICE, default="test", show_default=True)
@click.option("--seeds", help="Comma-separated seeds of the agent file (default: all its SEEDS).")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path),
              help="The results file (default: results/<agent>_<task>_<split>.json, or ..._partial.json when "
                   "--buildings or --episodes leave episodes out).")
@click.option("--buildings", help="Comma-separated buildings of the split (a partial evaluation).")
@click.option("--episodes", "episodes_per_building", type=click.IntRange(1),
              help="Only the first N episodes of each building (a partial evaluation).")
@click.option("--workers", type=click.IntRange(1), default=1, show_default=True,
              help="Worker processes (each loads the agent once).")
@click.option("--batch", type=click.IntRange(1), default=8, show_default=True,
              help="Episodes an act_batch agent steps in lockstep.")
@click.option("--step-limit", type=click.FloatRange(min=0, min_open=True), default=DEFAULT_STEP_LIMIT,
              show_default=True, help="Seconds an agent may take per observation.")
@click.option("--bank", "bank_dir", type=click.Path(file_okay=False, path_type=Path),
              help="Feature bank directory for agents with FEATURES (default: the shipped bank).")
@THREADS
def evaluate(agent_file, task, split, seeds, out, buildings, episodes_per_building, workers, batch, step_limit,
             bank_dir, threads):
    """Run AGENT_FILE on the frozen episodes of a split and write a results file."""
    import torch

    from .agents import AgentError
    from .evaluate import evaluate as run_evaluation
    from .results import ResultsError, frozen_episode_count, refuse_identical_seeds, save

    torch.set_num_threads(threads)  # the agent's, where it runs in this process (workers run one thread each)
    try:
        results = run_evaluation(agent_file, task, split, _seeds(seeds),
                                 buildings.split(",") if buildings else None, episodes_per_building, batch, workers,
                                 step_limit, bank_dir)
    except (AgentError, ValueError) as error:
        raise click.ClickException(str(error)) from None
    frozen = frozen_episode_count(task, split) * len(results.seeds)
    partial = len(results.episodes) < frozen
    out = out or _results_path(results.agent, task, split, partial)
    out.parent.mkdir(parents=True, exist_ok=True)
    save(results, out)
    returns = [e["return"] for e in results.episodes]
    coverage = f" (partial: {len(returns)} of the {frozen} frozen episodes of these seeds)" if partial else ""
    click.echo(f"{results.agent} on {task} {split}: {len(returns)} episodes{coverage}, seeds {results.seeds}, "
               f"mean return {sum(returns) / len(returns):.3f} -> {out}")
    try:  # kept as written (it is what the agent did); compare and the leaderboard refuse it
        refuse_identical_seeds(results.agent, results.by_seed())
    except ResultsError as error:
        click.echo(f"warning: {error}", err=True)


def _results_path(agent: str, task: str, split: str, partial: bool) -> Path:
    """Where `evaluate` and `merge-results` write by default: results/<agent>_<task>_<split>[_partial].json."""
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in agent)
    return Path("results") / f"{safe}_{task}_{split}{'_partial' if partial else ''}.json"


@click.command("merge-results")
@click.argument("results", nargs=-1, required=True, type=click.Path(dir_okay=False, path_type=Path))
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path),
              help="The merged file (default: results/<agent>_<task>_<split>.json, as `evaluate` names it, "
                   "..._partial.json for partial results).")
@click.option("--allow-partial", is_flag=True,
              help="Merge results that miss frozen episodes (a `--quick` sweep's): the merged file is partial too, "
                   "for compare and plot bars with --allow-partial; boards refuse it.")
def merge_results(results, out, allow_partial):
    """One results file of every seed from one agent's per-seed results files (a sweep's runs:
    RUN_DIR/results_test.json), for `midbench submit`, without evaluating again."""
    from .results import ResultsError, frozen_episode_count, load, merge, save

    try:
        merged = merge([load(path, allow_partial) for path in results])
    except ResultsError as error:
        raise click.ClickException(str(error)) from None
    partial = len(merged.episodes) < frozen_episode_count(merged.task, merged.split) * len(merged.seeds)
    out = out or _results_path(merged.agent, merged.task, merged.split, partial)
    if out.resolve() in {path.resolve() for path in results}:
        raise click.ClickException(f"--out {out} is one of the files being merged; name another file")
    out.parent.mkdir(parents=True, exist_ok=True)
    save(merged, out)
    click.echo(f"{merged.agent} on {merged.task} {merged.split}: seeds {merged.seeds}, {len(merged.episodes)} "
               f"episodes{' (partial: not for a board)' if partial else ''} -> {out}")


def _load_board(paths, allow_partial):
    from .compare import CompareError, collect
    from .results import ResultsError, load

    if not paths:
        raise click.UsageError("give at least one results file")
    try:
        return collect([load(p, allow_partial) for p in paths])
    except (ResultsError, CompareError) as error:
        raise click.ClickException(str(error)) from None


# scoring and compare import scipy (a second), so these defaults are written here and a test
# (tests/test_cli.py) holds them equal to compare_task's and the choices to scoring.TESTS.
_comparison_options = option_group(
    click.option("--control", default="scratch", show_default=True, help="The agent every other is tested against."),
    click.option("--calibrate", default="blind", show_default=True, help="The agent RR_blind divides by."),
    click.option("--q", type=click.FloatRange(0, 1, min_open=True), default=0.2, show_default=True,
                 help="Benjamini-Hochberg false discovery rate."),
    click.option("--test", type=click.Choice(["seeds", "datta-satten", "pooled"]), default="seeds",
                 show_default=True, help="seeds: exact rank test on seed means; datta-satten: clustered rank sum; "
                                         "pooled: the paper's Mann-Whitney U on pooled episodes (ignores seeds)."),
    click.option("--allow-partial", is_flag=True,
                 help="Accept results that miss frozen episodes (marked partial; never for claims)."),
)  # shared by `compare` and `plot bars`


@click.command()
@click.argument("results", nargs=-1, type=click.Path(dir_okay=False, path_type=Path))
@_comparison_options
@click.option("--reps", type=click.IntRange(100), default=2000, show_default=True, help="Bootstrap repetitions.")
@click.option("--seed", type=SEED, default=0, show_default=True, help="Seed of the bootstrap.")
@click.option("--reversal", help="TASK_A,TASK_B: rank-reversal tests between two tasks.")
@click.option("--csv", "csv_path", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--json", "json_path", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--markdown", "markdown_path", type=click.Path(dir_okay=False, path_type=Path))
def compare(results, control, calibrate, q, test, allow_partial, reps, seed, reversal, csv_path, json_path,
            markdown_path):
    """Compare agents: RR_blind with intervals and FDR-controlled one-sided tests against a control."""
    from . import compare as cmp

    board = _load_board(results, allow_partial)
    try:
        comparisons = [cmp.compare_task(agents, task, split, control, calibrate, q, test, reps, seed)
                       for (task, split), agents in sorted(board.items())]
        splits_seen = sorted({split for _, split in board})
        aggregates = [a for split in splits_seen for a in cmp.aggregate_iqm(board, split, calibrate, reps, seed)]
        reversals = []
        if reversal:
            task_a, _, task_b = reversal.partition(",")
            reversals = [r for split in splits_seen
                         for r in cmp.rank_reversals(board, task_a, task_b, split, test=test,
                                                     exclude=(control, calibrate))]
    except cmp.CompareError as error:
        raise click.ClickException(str(error)) from None
    for comparison in comparisons:
        click.echo(cmp.table(comparison) + "\n")
    if len({c.task for c in comparisons}) > 1:
        click.echo("IQM of per-seed RR_blind across tasks (stratified bootstrap 95% interval):")
        for a in aggregates:
            click.echo(f"  {a.agent:24s} {a.iqm:7.3f} [{a.low:.3f}, {a.high:.3f}]  ({a.tasks} tasks)")
    for r in reversals:
        mark = "significant" if r.significant else "not significant"
        click.echo(f"rank reversal {r.agent_a} ({r.task_a}) vs {r.agent_b} ({r.task_b}): p = {r.p_a:.3g} on "
                   f"{r.task_a}, {r.p_b:.3g} on {r.task_b}: {mark}")
    for path, text in ((csv_path, lambda: cmp.to_csv(comparisons)),
                       (json_path, lambda: cmp.to_json(comparisons, aggregates, reversals)),
                       (markdown_path, lambda: cmp.to_markdown(comparisons))):
        if path is not None:
            path.write_text(text())
            click.echo(f"wrote {path}")


@click.group()
def plot():
    """Pictures (PNG): RR_blind bars, learning curves, rank scatter, trajectories."""


@plot.command("bars")
@click.argument("results", nargs=-1, type=click.Path(dir_okay=False, path_type=Path))
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True, help="The PNG to write.")
@_comparison_options
def plot_bars(results, out, control, calibrate, q, test, allow_partial):
    """RR_blind bars of one task with the significant agents marked."""
    from . import compare as cmp
    from .plots import rr_bars

    board = _load_board(results, allow_partial)
    if len(board) != 1:
        raise click.UsageError(f"give the results of one task and split; these hold {sorted(board)}")
    (task, split), agents = next(iter(board.items()))
    try:
        comparison = cmp.compare_task(agents, task, split, control, calibrate, q, test)
    except cmp.CompareError as error:
        raise click.ClickException(str(error)) from None
    click.echo(f"wrote {rr_bars(comparison, out)}")


@plot.command("curves")
@click.argument("run_dirs", nargs=-1, type=click.Path(file_okay=False, path_type=Path))
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True)
def plot_curves(run_dirs, out):
    """Train vs test learning curves from run directories (``midbench train``)."""
    from .plots import learning_curves

    if not run_dirs:
        raise click.UsageError("give at least one run directory")
    try:
        click.echo(f"wrote {learning_curves(run_dirs, out)}")
    except (ValueError, KeyError) as error:
        raise click.ClickException(str(error)) from None


@plot.command("ranks")
@click.argument("results", nargs=-1, type=click.Path(dir_okay=False, path_type=Path))
@click.option("--tasks", default="MidNav,MidExplore", show_default=True, help="TASK_X,TASK_Y.")
@click.option("--split", type=SPLIT_CHOICE, default="test", show_default=True)
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True)
def plot_ranks(results, tasks, split, out):
    """The rank on one task against the rank on another (navigation vs exploration by default)."""
    from .compare import rank_positions
    from .plots import rank_scatter

    board = _load_board(results, False)
    task_a, _, task_b = tasks.partition(",")
    missing = [t for t in (task_a, task_b) if (t, split) not in board]
    if missing:
        raise click.ClickException(f"no {split} results for {', '.join(missing)}")
    path = rank_scatter(rank_positions(board, task_a, split), rank_positions(board, task_b, split), task_a, task_b, out)
    click.echo(f"wrote {path}")


@plot.command("trajectories")
@click.argument("agent_file", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--task", type=TASK_CHOICE, required=True)
@click.option("--split", type=SPLIT_CHOICE, default="test", show_default=True)
@click.option("--episodes", type=click.IntRange(1, 16), default=4, show_default=True)
@click.option("--seed", type=SEED, help="The agent seed (default: its first).")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True)
def plot_trajectories(agent_file, task, split, episodes, seed, out):
    """Top-down trajectories of the agent's first episodes of the split's first building."""
    from .agents import AgentError
    from .evaluate import episode_pictures
    from .plots import trajectories

    try:
        pictures = episode_pictures(agent_file, task, split, episodes, seed)
    except (AgentError, ValueError) as error:
        raise click.ClickException(str(error)) from None
    click.echo(f"wrote {trajectories(pictures, f'{agent_file.name} on {task} {split}', out)}")


@click.command("bench-scoring")
@click.option("--agents", type=click.IntRange(2), default=50, show_default=True)
@click.option("--seeds", type=click.IntRange(1), default=3, show_default=True)
@click.option("--repeats", type=click.IntRange(1), default=3, show_default=True)
@click.option("--agent-file", type=click.Path(dir_okay=False, path_type=Path),
              help="Also time `evaluate` of this agent on every frozen episode of the first test building.")
@click.option("--task", type=TASK_CHOICE, default="MidNav", show_default=True)
@click.option("--bank", "bank_dir", type=click.Path(file_okay=False, path_type=Path))
def bench_scoring(agents, seeds, repeats, agent_file, task, bank_dir):
    """Time `compare` over synthetic results (AGENTS x 3 tasks x SEEDS on the full test split) and,
    with --agent-file, one agent's evaluation of a test building. Medians of repeats."""
    from .bench import bench_compare, bench_evaluate
    from .scoring import null_rejection_rates

    rates = null_rejection_rates()
    click.echo("null simulation (5 vs 5 seeds, 20 episodes each, intra-seed correlation 0.5, 300 repetitions, "
               "one-sided 5 %): false-positive rate " + ", ".join(f"{t} {r:.2f}" for t, r in rates.items()))
    seconds = bench_compare(agents, seeds, repeats)
    click.echo(f"compare: {agents} agents x 3 tasks x {seeds} seeds (all test episodes, synthetic returns): "
               f"load + check {seconds['load']:.2f} s, statistics {seconds['compare']:.2f} s, "
               f"in all {seconds['load'] + seconds['compare']:.2f} s (median of {repeats})")
    for workers in (1, 2) if agent_file is not None else ():
        result = bench_evaluate(agent_file, task, repeats, bank_dir, workers)
        click.echo(f"evaluate {agent_file.name} on {task} {result['building']} ({result['episodes']} episodes, "
                   f"{result['steps']} steps, workers {workers}): {result['seconds']:.1f} s, "
                   f"{result['steps'] / result['seconds']:.0f} steps/s (median of {repeats})")


COMMANDS = (evaluate, merge_results, compare, plot, bench_scoring)
