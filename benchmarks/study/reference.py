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

  Exporting needs the runs' checkpoints (``model.zip``), which stay on the machine that trained them;
  a run without one is reported and left out. ``--retrain`` first trains again such runs whose policy
  is not exported yet (under ``--retrain-out``, on ``--workers`` cores) and takes the new checkpoint:
  where the new run scores exactly the kept run's episodes (a run trained in one go is fixed by its
  seed on one machine) only the checkpoint is taken; where it does not (the kept run had resumed from
  a checkpoint, or trained on another kind of machine: PROTOCOL.md), the new run replaces the kept
  one, so that the shipped policy plays the shipped results. Either way the run's ``retrained.json``
  says which, and holds the seconds ``compute.json`` no longer counts (budget.py adds them).
  ``benchmarks/study/run.sh`` runs this with ``--commit`` (commit ``baselines/reference/`` alone, when
  anything changed) as runs land, and with ``--retrain`` at the end.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
from pathlib import Path

from midbench.baselines.agents import directory_name
from midbench.baselines.config import RunConfig, run_directory
from midbench.baselines.sweep import is_finished, load_zoo, run_local
from midbench.baselines.zoo_agent import export_run
from midbench.compare import collect, ranked
from midbench.results import Results, load, merge, save

HERE = Path(__file__).parent
REFERENCE = HERE.parents[1] / "baselines" / "reference"
ALL_SEEDS_AGENTS = ("scratch", "blind")  # the challenge boards' control and calibration; the top three: seed 0
TOP = 3  # a task's top single features, chosen on val once all have finished ...
TOP_THREE_TASKS = ("MidNav", "MidExplore")  # ... on these tasks (H3's contrasts, issue 37) ...
EXTRA_SEEDS = [5, 6, 7, 8, 9]  # ... get these seeds too (top_three.py adds them to the zoo file, once)
EXTRA_RUNS = TOP * len(EXTRA_SEEDS)  # a task's runs the choice adds


def seed_list(seeds: list[int]) -> str:
    """Seeds as people write them: ``5-9`` for a run of them, else ``3 and 4`` or ``1, 3 and 8``."""
    if len(seeds) > 2 and seeds == list(range(seeds[0], seeds[-1] + 1)):
        return f"{seeds[0]}-{seeds[-1]}"
    return " and ".join(filter(None, [", ".join(map(str, seeds[:-1])), str(seeds[-1])]))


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
            merged[task, agent, split] = merge([load(_directory(runs, c) / f"results_{split}.json") for c in configs])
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


def chosen_top(expected: list[RunConfig], task: str) -> list[str]:
    """The task's top three as top_three.py chose them: the single features the zoo file gives the
    extra seeds; [] before it has."""
    return sorted({c.agent for c in expected
                   if c.task == task and c.agent.startswith("feature:") and c.seed in EXTRA_SEEDS})


def runs_to_add(expected: list[RunConfig], task: str) -> int:
    """The runs top_three.py will add to the task (its top three's extra seeds): none once it has
    chosen, nor for a task without single features or not in :data:`TOP_THREE_TASKS`."""
    features = any(c.task == task and c.agent.startswith("feature:") for c in expected)
    return EXTRA_RUNS if task in TOP_THREE_TASKS and features and not chosen_top(expected, task) else 0


def top_features(merged: dict[tuple, Results], task: str, expected: list[RunConfig]) -> list[str]:
    """The task's top single features on val (:func:`midbench.compare.ranked`, as the findings
    choose them), among all of them until top_three.py has chosen, among its choice after (whose
    val means move with their extra seeds); [] until each of those has finished."""
    features = (chosen_top(expected, task)
                or {c.agent for c in expected if c.task == task and c.agent.startswith("feature:")})
    if not features or any((task, f, "val") not in merged for f in features):
        return []
    return ranked(collect([merged[task, f, "val"] for f in features])[task, "val"])[:TOP]


def policy_runs(complete: dict, merged: dict, expected: list[RunConfig]) -> list[RunConfig]:
    """The finished runs whose policies ship: every seed of scratch and blind, seed 0 of the top three."""
    chosen = []
    for task in dict.fromkeys(c.task for c in expected):
        for agent in [*ALL_SEEDS_AGENTS, *top_features(merged, task, expected)]:
            configs = complete.get((task, agent), [])
            chosen += configs if agent in ALL_SEEDS_AGENTS else [c for c in configs if c.seed == 0]
    return chosen


def _directory(root: Path, config: RunConfig) -> Path:
    return run_directory(root, config.task, config.agent, config.seed, config.variant)


def export_policies(configs: list[RunConfig], runs: Path, target: Path) -> list[str]:
    notes = []
    for config in configs:
        source, destination = _directory(runs, config), _directory(target, config)
        name = f"{config.task} {config.agent} seed {config.seed}"
        if (destination / "model.zip").is_file():
            continue
        if not (source / "model.zip").is_file():
            notes.append(f"{name}: {source} has no model.zip (trained on another machine: --retrain trains it again)")
            continue
        export_run(source, destination)
        notes.append(f"{name}: exported to {destination}")
    return notes


def retrain_lost(configs: list[RunConfig], runs: Path, target: Path, scratch: Path, workers: int) -> list[str]:
    """Train again, under ``scratch``, each run of ``configs`` whose policy is not exported under
    ``target`` and which has no checkpoint under ``runs``, and give it the new one (:func:`adopt`)."""
    lost = [c for c in configs if not (_directory(target, c) / "model.zip").is_file()
            and not (_directory(runs, c) / "model.zip").is_file()]
    if not lost:
        return []
    print(f"training {len(lost)} run(s) again for their checkpoints under {scratch}")
    run_local(lost, scratch, workers)
    return [f"{c.task} {c.agent} seed {c.seed}: {adopt(_directory(scratch, c), _directory(runs, c), c.final_splits)}"
            for c in lost]


def _seconds(run_dir: Path) -> dict:
    return json.loads((run_dir / "compute.json").read_text())["wall_seconds"]


def adopt(fresh: Path, kept: Path, splits) -> str:
    """Give the kept run the retrained run's checkpoint; where the two scored other episodes, the
    retrained run's files replace the kept run's. Writes ``kept/retrained.json``."""
    identical = all(load(fresh / f"results_{s}.json", allow_partial=True).episodes
                    == load(kept / f"results_{s}.json", allow_partial=True).episodes for s in splits)
    # the compute of the run whose files are not kept: compute.json counts the other one
    extra = _seconds(fresh) if identical else _seconds(kept)
    if not identical:
        for path in fresh.iterdir():
            if path.is_file() and path.name != "model.zip":
                shutil.copy2(path, kept / path.name)
    shutil.copy2(fresh / "model.zip", kept / "model.zip")
    (kept / "retrained.json").write_text(json.dumps(
        {"identical": identical, "extra_wall_seconds": extra}, indent=1) + "\n")
    return ("trained again: the same episodes, its checkpoint taken" if identical else
            "trained again: other episodes (the kept run had resumed, or trained on another kind of machine), "
            "the new run replaces it")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=Path, default=Path("runs/study"), help="the study sweep's --out directory")
    parser.add_argument("--zoo", type=Path, default=HERE / "study.yaml")
    parser.add_argument("--target", type=Path, default=REFERENCE)
    parser.add_argument("--commit", action="store_true", help="commit what changed under --target")
    parser.add_argument("--retrain", action="store_true",
                        help="train again the shipped policies' runs whose checkpoints are not under --runs")
    parser.add_argument("--retrain-out", type=Path, help="where they train (default: RUNS-retrained)")
    parser.add_argument("--workers", type=int, default=2, help="processes training them (one core each)")
    args = parser.parse_args()
    expected = load_zoo(args.zoo)
    complete = complete_agents(expected, args.runs)
    merged = merged_results(complete, args.runs)
    notes = []
    if args.retrain:
        scratch = args.retrain_out or args.runs.with_name(args.runs.name + "-retrained")
        notes += retrain_lost(policy_runs(complete, merged, expected), args.runs, args.target / "policies", scratch,
                              args.workers)
        merged = merged_results(complete, args.runs)  # a replaced run changes its agent's results
    written = write_results(merged, args.target)
    print(f"{len(complete)} complete agents; {len(written)} results files written under {args.target}")
    notes += export_policies(policy_runs(complete, merged, expected), args.runs, args.target / "policies")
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
