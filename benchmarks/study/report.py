"""A report of one zoo file's runs (the study's searches and pilots): a table and the curves.

    python3 benchmarks/study/report.py benchmarks/study/search.yaml runs/search [--out benchmarks/study]
    python3 benchmarks/study/report.py benchmarks/study/pilot_MidPlan.yaml runs/pilot
    python3 benchmarks/study/report.py benchmarks/study/search_2.1.yaml benchmarks/study/search_2.1   # from the kept copies

For every search point (if the zoo file has a ``search:`` block), task and agent: the mean return
over every frozen val episode (with its episode-level standard error: one seed, so the seed-to-seed
spread is not in it), success and SPL or coverage, the first and last train points of the learning
curve, the last main-test-building point (pilots only), and the training speed from ``compute.json``. In a
search, the point chosen per task is the one where scratch has the highest val mean return (the
paper's rule: the search is optimised for scratch), unless the zoo file registers a non-inferiority
``rule: {control: P, candidate: Q}``: then one point for every task, Q unless on some task its
seeds' mean val is below P's by more than one standard error of the difference (``non_inferior``).
Writes ``<zoo>.md``, ``<zoo>_<task>_curves.png``,
``<zoo>_choice.json`` (searches only) and a copy of each finished run's small outputs (config,
curves, results, compute) under ``<zoo>/``, where ``<zoo>`` is the zoo file's stem.
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
import sys
from pathlib import Path

import numpy as np
import yaml

from midbench.baselines.agents import directory_name
from midbench.plots import learning_curves, read_curves
from midbench.results import load

sys.path.insert(0, str(Path(__file__).parent))  # the study's sibling scripts
from budget import run_seconds  # noqa: E402

HERE = Path(__file__).parent
SMALL_OUTPUTS = ("config.json", "curves.csv", "learner.csv", "results_val.json", "compute.json")
COLUMNS = ("point", "agent", "seed", "PPO changes", "val return (SE)", "success", "SPL", "coverage m²",
           "first train return", "last train return", "last test return", "last entropy", "updates with surrogate loss > 0",
           "frames/s")


def run_summary(run_dir: Path) -> dict:
    episodes = load(run_dir / "results_val.json").episodes
    returns = np.array([e["return"] for e in episodes])
    config, curves = read_curves(run_dir)
    spent = json.loads((run_dir / "compute.json").read_text())["wall_seconds"]
    learning = spent["training"] - spent.get("test_curve_evaluation", 0.0)
    train = curves.get("train")
    summary = {"episodes": len(returns), "val_return": float(returns.mean()),
               "val_return_se": float(returns.std(ddof=1) / np.sqrt(len(returns))),
               "train_return_first": float(train[1][0]) if train is not None else None,
               "train_return_last": float(train[1][-1]) if train is not None else None,
               "test_return_last": float(curves["test"][1][-1]),
               "frames": config["frames"], "frames_per_second": config["frames"] / learning,
               "wall_seconds": run_seconds(spent)}
    for metric in ("success", "spl", "coverage_m2"):
        values = [e[metric] for e in episodes if e[metric] is not None]
        summary[metric] = float(np.mean(values)) if values else None
    rows = _learner_rows(run_dir)
    summary["entropy_last"] = float(rows[-1]["entropy"]) if rows else None
    summary["updates_uphill"] = updates_uphill(rows)
    return summary


def _learner_rows(run_dir: Path) -> list[dict]:
    """learner.csv's rows, one an update (runs before study-2.1 have none)."""
    path = run_dir / "learner.csv"
    if not path.is_file():
        return []
    with path.open() as f:
        return list(csv.DictReader(f))


def updates_uphill(rows: list[dict]) -> float | None:
    """The share of updates whose clipped surrogate loss (SB3's ``policy_gradient_loss``, the mean
    over the update's minibatches of the loss each met) is above 0. A minibatch's loss is 0 at the
    rollout's own policy (ratio 1, advantages normalised per minibatch); steps along the policy term
    lower it on the minibatches that follow, steps along something else (the value loss through a
    shared tower) leave it at 0 give or take: about half the updates above 0 means the policy's
    steps are not following its advantages."""
    if not rows:
        return None
    return float(np.mean([float(r["policy_gradient_loss"]) > 0 for r in rows]))


def _changes(point: dict) -> str:
    return ", ".join(f"{k} {v:g}" for k, v in point.items()) or "none (the paper's values)"


def _fmt(value, digits=3) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def _row(point: str, agent: str, seed: int, changes: str, r: dict | None, columns: tuple[str, ...]) -> str:
    if r is None:
        return f"| {point} | {agent} | {seed} | {changes} | (not finished) |" + " |" * (len(columns) - 5)
    cells = dict(zip(COLUMNS, (point, agent, seed, changes, f"{r['val_return']:.3f} ({r['val_return_se']:.3f})",
                               _fmt(r["success"]), _fmt(r["spl"]), _fmt(r["coverage_m2"], 1),
                               _fmt(r["train_return_first"]), _fmt(r["train_return_last"]),
                               f"{r['test_return_last']:.3f}", _fmt(r["entropy_last"]), _fmt(r["updates_uphill"], 2),
                               f"{r['frames_per_second']:.0f}"), strict=True))
    return "| " + " | ".join(str(cells[c]) for c in columns) + " |"


def non_inferior(candidate: list[float], control: list[float]) -> dict:
    """The candidate's mean val minus the control's, its standard error from the seeds' spread
    (sqrt(var_a / n_a + var_b / n_b), sample variances), and whether the candidate is no worse than
    one standard error below."""
    difference = float(np.mean(candidate) - np.mean(control))
    se = float(np.sqrt(np.var(candidate, ddof=1) / len(candidate) + np.var(control, ddof=1) / len(control)))
    return {"difference": difference, "se": se, "passes": difference >= -se}


def _rule_lines(rule: dict, scratch_val: dict, seeds: int) -> tuple[list[str], dict | None]:
    """The registered rule's verdict on one task, or None while a seed of either point is missing."""
    values = [scratch_val.get(rule[side], []) for side in ("candidate", "control")]
    if any(len(v) < seeds for v in values):
        return [f"The rule ({rule['candidate']} unless below {rule['control']} by more than one SE): waits for "
                "every seed of both points.", ""], None
    verdict = non_inferior(*values)
    return [f"The rule: {rule['candidate']} minus {rule['control']} = {verdict['difference']:+.3f} (SE of the "
            f"difference {verdict['se']:.3f}, from the seeds' spread): "
            f"**{'passes' if verdict['passes'] else 'fails'}** on this task.", ""], verdict


def report(zoo_path: Path, runs: Path, out: Path) -> str:
    zoo = yaml.safe_load(zoo_path.read_text())
    stem = zoo_path.stem
    search = zoo.get("search") or {"": {}}
    base_ppo = zoo.get("ppo") or {}
    kind = "search" if zoo.get("search") else "pilot"
    # a search chooses on val: its report shows no test result (a pilot's test curves show generalization)
    columns = tuple(c for c in COLUMNS if kind == "pilot" or c != "last test return")
    lines = [f"# {stem}: {', '.join(zoo['agents'])} on {', '.join(zoo['tasks'])} ({zoo['frames']:,} frames, seeds "
             f"{', '.join(map(str, zoo['seeds']))}, scored on val)", "",
             f"Made by `python3 benchmarks/study/report.py {zoo_path} {runs}` from the runs of `midbench sweep "
             f"{zoo_path}`. One row a run: its standard error is over val episodes only, so differences within "
             "about two of them are not evidence. The train return is the mean of the episodes that ended in the "
             "last rollouts before each curve point; "
             + ("a search chooses on val, so its report shows no test result and its curves are train curves; "
                if kind == "search" else "the test return is the main test building's first "
                f"{(zoo.get('run') or {}).get('eval_episodes', 8)} episodes; ")
             + "the last entropy is the policy's mean "
             "entropy in the last update (learner.csv; ln 3 = 1.099 is uniform); the next column is the share of updates whose clipped surrogate loss (averaged over the minibatches) is above 0: near 0.5, the policy's steps are not following its advantages (learner.csv). frames/s is training frames over training seconds (compute.json) with whatever else "
             "shared the machine: a cost record, not a speed benchmark.", ""]
    chosen, spent, rule, verdicts = {}, 0.0, zoo.get("rule"), {}
    for task in zoo["tasks"]:
        lines += [f"## {task}", "", "| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
        scratch_val, run_dirs, missing = {}, [], 0  # scratch_val: point -> its seeds' val returns
        for point, changes in search.items():
            for agent in zoo["agents"]:
                for seed in zoo["seeds"]:
                    run_dir = runs / point / task / directory_name(agent) / f"seed{seed}"
                    if agent != "scratch" and not run_dir.is_dir():
                        continue  # a search is for scratch; other agents run where asked (blind on MidPlan)
                    finished = (run_dir / "results_val.json").is_file()
                    r = run_summary(run_dir) if finished else None
                    missing += not finished
                    lines.append(_row(point or "-", agent, seed, _changes({**base_ppo, **changes}), r, columns))
                    if not finished:
                        continue
                    spent += r["wall_seconds"]
                    run_dirs.append(run_dir)
                    if agent == "scratch":
                        scratch_val.setdefault(point, []).append(r["val_return"])
                    copy = out / stem / point / task / directory_name(agent) / f"seed{seed}"
                    if copy.resolve() == run_dir.resolve():
                        continue  # reported from the kept copies themselves (a fresh clone has no runs/)
                    copy.mkdir(parents=True, exist_ok=True)
                    for name in SMALL_OUTPUTS:
                        if (run_dir / name).is_file():
                            shutil.copy2(run_dir / name, copy / name)
        lines.append("")
        if rule and scratch_val:
            rule_lines, verdicts[task] = _rule_lines(rule, scratch_val, len(zoo["seeds"]))
            lines += rule_lines
        elif kind == "search" and scratch_val:
            means = {point: float(np.mean(values)) for point, values in scratch_val.items()}
            best = max(means, key=means.get)
            complete = len(means) == len(search) and all(len(v) == len(zoo["seeds"]) for v in scratch_val.values())
            if complete:
                chosen[task] = best
            verdict = ("Chosen" if complete else
                       f"Best so far ({len(means)} of {len(search)} points begun; no choice yet)")
            points = ", ".join(f"{p} {m:.3f} ({len(scratch_val[p])} seeds)" for p, m in
                               sorted(means.items(), key=lambda item: -item[1]))
            lines += [f"{verdict} for {task} (scratch's val return, mean over seeds): **{best}** "
                      f"({_changes(search[best])}). Seed means: {points}.", ""]
        if missing:
            lines += [f"{missing} run(s) of {task} not finished.", ""]
        if run_dirs:
            picture = learning_curves(run_dirs, out / f"{stem}_{task}_curves.png",
                                      splits=("train",) if kind == "search" else ("train", "test"),
                                      label=lambda config: " ".join(filter(None, (config["variant"], config["agent"]))))
            lines += [f"![{task} curves]({picture.name})", ""]
    if rule and verdicts and all(verdicts.get(task) for task in zoo["tasks"]):
        point = rule["candidate"] if all(v["passes"] for v in verdicts.values()) else rule["control"]
        chosen = {task: point for task in zoo["tasks"]}
        lines += [f"Chosen by the rule, for every task: **{point}** ({_changes(search[point])}).", ""]
    lines += [f"Compute: {spent / 3600:.2f} core-hours of wall time (one torch thread a run), training and "
              "evaluations together.", ""]
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{stem}.md").write_text("\n".join(lines))
    if kind == "search":
        (out / f"{stem}_choice.json").write_text(json.dumps(
            {task: {"point": p, "ppo": search[p], **({"rule": verdicts[task]} if rule else {})}
             for task, p in chosen.items()}, indent=1) + "\n")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("zoo", type=Path, help="the zoo file the runs were made from")
    parser.add_argument("runs", type=Path, help="the sweep's --out directory")
    parser.add_argument("--out", type=Path, default=HERE)
    args = parser.parse_args()
    print(report(args.zoo, args.runs, args.out))


if __name__ == "__main__":
    main()
