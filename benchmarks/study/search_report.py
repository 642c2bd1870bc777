"""The hyperparameter search's report: which PPO setting scratch learns best with, per task.

    python3 benchmarks/study/search_report.py runs/search [--out benchmarks/study]

For every point of ``search.yaml`` and every task: scratch's mean return over every frozen val
episode (with its episode-level standard error: one seed, so seed-to-seed spread is not in it),
success and SPL or coverage, the last train and main-test-building points of its learning curve,
and its training speed from ``compute.json``. The chosen point per task is the one with the
highest val mean return. Writes ``search.md``, ``search_<task>_curves.png`` (each point's train and
test curves) and a copy of each finished run's small outputs under ``search/`` (config, curves,
results, compute).
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import numpy as np
import yaml

from midbench.plots import learning_curves, read_curves
from midbench.results import load

HERE = Path(__file__).parent
SMALL_OUTPUTS = ("config.json", "curves.csv", "results_val.json", "compute.json")


def run_summary(run_dir: Path) -> dict:
    episodes = load(run_dir / "results_val.json").episodes
    returns = np.array([e["return"] for e in episodes])
    config, curves = read_curves(run_dir)
    spent = json.loads((run_dir / "compute.json").read_text())["wall_seconds"]
    learning = spent["training"] - spent.get("test_curve_evaluation", 0.0)
    summary = {"episodes": len(returns), "val_return": float(returns.mean()),
               "val_return_se": float(returns.std(ddof=1) / np.sqrt(len(returns))),
               "train_return_last": float(curves["train"][1][-1]) if "train" in curves else None,
               "test_return_last": float(curves["test"][1][-1]),
               "frames": config["frames"], "frames_per_second": config["frames"] / learning,
               "wall_seconds": float(sum(spent.values()))}
    for metric in ("success", "spl", "coverage_m2"):
        values = [e[metric] for e in episodes if e[metric] is not None]
        summary[metric] = float(np.mean(values)) if values else None
    return summary


def _changes(point: dict) -> str:
    return ", ".join(f"{k} {v:g}" for k, v in point.items()) or "none (the paper's values)"


def _fmt(value, digits=3) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", type=Path)
    parser.add_argument("--out", type=Path, default=HERE)
    args = parser.parse_args()
    zoo = yaml.safe_load((HERE / "search.yaml").read_text())
    points = list(zoo["search"])
    lines = [f"# Scratch hyperparameter search ({zoo['frames']:,} frames, seed {zoo['seeds'][0]}, scored on val)", "",
             "Made by `python3 benchmarks/study/search_report.py " + str(args.runs) + "` from the runs of "
             "`midbench sweep benchmarks/study/search.yaml`. One seed per point: the standard error is over val "
             "episodes only, so differences within about two of them are not evidence. frames/s is training "
             "frames over training seconds (compute.json) with whatever else shared the machine: a cost record, "
             "not a speed benchmark.", ""]
    chosen, spent = {}, 0.0
    for task in zoo["tasks"]:
        lines += [f"## {task}", "", "| point | PPO changes | val return (SE) | success | SPL | coverage m² | "
                  "last train return | last test return | frames/s |", "|---|---|---|---|---|---|---|---|---|"]
        results, run_dirs = {}, []
        for point in points:
            run_dir = args.runs / point / task / "scratch" / f"seed{zoo['seeds'][0]}"
            if not (run_dir / "results_val.json").is_file():
                lines.append(f"| {point} | {_changes(zoo['search'][point])} | (not finished) | | | | | | |")
                continue
            r = results[point] = run_summary(run_dir)
            spent += r["wall_seconds"]
            run_dirs.append(run_dir)
            copy = args.out / "search" / point / task
            copy.mkdir(parents=True, exist_ok=True)
            for name in SMALL_OUTPUTS:
                shutil.copy2(run_dir / name, copy / name)
            lines.append(f"| {point} | {_changes(zoo['search'][point])} | {r['val_return']:.3f} "
                         f"({r['val_return_se']:.3f}) | {_fmt(r['success'])} | {_fmt(r['spl'])} | "
                         f"{_fmt(r['coverage_m2'], 1)} | {_fmt(r['train_return_last'])} | "
                         f"{r['test_return_last']:.3f} | {r['frames_per_second']:.0f} |")
        if results:
            best = max(results, key=lambda p: results[p]["val_return"])
            complete = len(results) == len(points)
            if complete:
                chosen[task] = best
            verdict = ("Chosen" if complete else
                       f"Best so far ({len(results)} of {len(points)} points finished; no choice yet)")
            lines += ["", f"{verdict} for {task}: **{best}** ({_changes(zoo['search'][best])}).", ""]
            picture = learning_curves(run_dirs, args.out / f"search_{task}_curves.png",
                                      label=lambda config: config["variant"])
            lines += [f"![{task} curves]({picture.name})", ""]
    lines += [f"Compute: {spent / 3600:.2f} core-hours of wall time (one torch thread a run), "
              "training and evaluations together.", ""]
    (args.out / "search.md").write_text("\n".join(lines))
    (args.out / "search_choice.json").write_text(json.dumps(
        {task: {"point": p, "ppo": zoo["search"][p]} for task, p in chosen.items()}, indent=1) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
