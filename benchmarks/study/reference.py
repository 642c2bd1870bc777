"""The study's reference entries and policies, into ``baselines/reference/`` (the leaderboard's boards
start from its results files; ``examples/zoo_agent.py`` evaluates its policies).

    python3 benchmarks/study/reference.py [--runs runs/study] [--zoo benchmarks/study/study.yaml] [--commit]

- Results: for every task and agent of the zoo file whose seeds have all finished, one results file a
  split (``<task>_<agent>_<split>.json``, all its seeds), so an entry on the board is never a partial
  agent. A file is rewritten only when its episodes changed (the agent gained seeds, or the file
  came from elsewhere); the store adds a changed file as a new entry.
- Policies: every seed of scratch and blind (a server's challenge board tests entries against them
  by seed: ``midbench leaderboard verify-reference``) and seed 0 of the task's top three single
  features (chosen on val, once every single feature of the task has finished), exported by
  :func:`midbench.baselines.zoo_agent.export_run` (no optimizer state; acts exactly as the run) to
  ``baselines/reference/policies/<task>/<agent>/seed<k>``, the layout ``examples/zoo_agent.py`` reads:

      MIDBENCH_RUNS=baselines/reference/policies MIDBENCH_TASK=MidNav MIDBENCH_AGENT=scratch \\
          midbench evaluate examples/zoo_agent.py --task MidNav --split val

  Exporting needs the runs' checkpoints (``model.zip``), so it runs on the machine that trained them;
  a run without one is reported and left out. ``benchmarks/study/run.sh`` runs this with
  ``--commit`` (commit ``baselines/reference/`` alone, when anything changed) as runs land.
"""

from __future__ import annotations

import argparse
import subprocess
from pathlib import Path

from midbench.baselines.agents import directory_name
from midbench.baselines.config import RunConfig, run_directory
from midbench.baselines.sweep import is_finished, load_zoo
from midbench.baselines.zoo_agent import export_run
from midbench.compare import collect, ranked
from midbench.results import Results, load, save

HERE = Path(__file__).parent
REFERENCE = HERE.parents[1] / "baselines" / "reference"
ALL_SEEDS_AGENTS = ("scratch", "blind")  # the challenge boards' control and calibration; the top three: seed 0
TOP = 3


def complete_agents(expected: list[RunConfig], runs: Path) -> dict[tuple[str, str], list[RunConfig]]:
    """(task, agent) -> its runs, for the agents whose every run of the zoo has finished."""
    by_agent: dict[tuple[str, str], list[RunConfig]] = {}
    for config in expected:
        by_agent.setdefault((config.task, config.agent), []).append(config)
    return {key: configs for key, configs in by_agent.items() if all(is_finished(c, runs) for c in configs)}


def merged_results(complete: dict[tuple[str, str], list[RunConfig]], runs: Path) -> dict[tuple, Results]:
    """(task, agent, split) -> one Results of every seed of that complete agent on that split."""
    merged = {}
    for (task, agent), configs in complete.items():
        for split in configs[0].final_splits:
            parts = [load(run_directory(runs, task, agent, c.seed) / f"results_{split}.json") for c in configs]
            merged[task, agent, split] = Results(task, split, parts[0].agent, [e for p in parts for e in p.episodes],
                                                 sorted(s for p in parts for s in p.seeds))
    return merged


def write_results(merged: dict[tuple, Results], target: Path) -> list[Path]:
    written = []
    for (task, agent, split), results in merged.items():
        path = target / f"{task}_{directory_name(agent)}_{split}.json"
        if path.is_file() and load(path).episodes == results.episodes:  # the same runs: keep the file
            continue
        save(results, path)
        written.append(path)
    return written


def top_features(merged: dict[tuple, Results], task: str, expected: list[RunConfig]) -> list[str]:
    """The task's top single features on val (:func:`midbench.compare.ranked`, as the findings
    choose them); [] until every single feature of the task has finished."""
    features = {c.agent for c in expected if c.task == task and c.agent.startswith("feature:")}
    if not features or any((task, f, "val") not in merged for f in features):
        return []
    return ranked(collect([merged[task, f, "val"] for f in features])[task, "val"])[:TOP]


def export_policies(complete: dict, merged: dict, runs: Path, expected: list[RunConfig], target: Path) -> list[str]:
    notes = []
    for task in dict.fromkeys(c.task for c in expected):
        for agent in [*ALL_SEEDS_AGENTS, *top_features(merged, task, expected)]:
            if (task, agent) not in complete:
                continue
            seeds = [c.seed for c in complete[task, agent]] if agent in ALL_SEEDS_AGENTS else [0]
            for seed in seeds:
                source, destination = run_directory(runs, task, agent, seed), run_directory(target, task, agent, seed)
                if (destination / "model.zip").is_file():
                    continue
                if not (source / "model.zip").is_file():
                    notes.append(f"{task} {agent} seed {seed}: {source} has no model.zip (exported on the machine "
                                 "that trained it)")
                    continue
                export_run(source, destination)
                notes.append(f"{task} {agent} seed {seed}: exported to {destination}")
    return notes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=Path, default=Path("runs/study"), help="the study sweep's --out directory")
    parser.add_argument("--zoo", type=Path, default=HERE / "study.yaml")
    parser.add_argument("--target", type=Path, default=REFERENCE)
    parser.add_argument("--commit", action="store_true", help="commit what changed under --target")
    args = parser.parse_args()
    expected = load_zoo(args.zoo)
    complete = complete_agents(expected, args.runs)
    merged = merged_results(complete, args.runs)
    written = write_results(merged, args.target)
    print(f"{len(complete)} complete agents; {len(written)} results files written under {args.target}")
    notes = export_policies(complete, merged, args.runs, expected, args.target / "policies")
    for note in notes:
        print(note)
    exported = [n for n in notes if ": exported to " in n]
    if args.commit and (written or exported):
        commit(args.target, len(written), len(exported))


def commit(target: Path, written: int, exported: int) -> None:
    subprocess.run(["git", "add", str(target)], check=True)
    subprocess.run(["git", "commit", "-q", "-m", f"Reference study: {written} reference results file(s) and {exported} "
                    "policy(ies) from the finished agents (benchmarks/study/reference.py)", "--", str(target)],
                   check=True)


if __name__ == "__main__":
    main()
