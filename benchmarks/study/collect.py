"""Keep the study's finished runs in the repository, and put them back on a fresh machine.

    python3 benchmarks/study/collect.py runs/study [--commit]    # finished runs -> benchmarks/study/runs/
    python3 benchmarks/study/collect.py runs/study --restore     # benchmarks/study/runs/ -> runs/study

A run is finished when every results file of its ``final_split`` exists. Collecting copies its small
outputs (config, curves, results, compute, retrained; never the checkpoint) to
``benchmarks/study/runs/<task>/<agent>/seed<seed>/``; ``--commit`` then commits that folder alone (so
work in progress elsewhere in the tree is left out). Restoring copies them back, so a resumed
``midbench sweep benchmarks/study/study.yaml --out runs/study`` skips them and trains only the rest.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
from pathlib import Path

from midbench.baselines.config import FINAL_SPLITS

HERE = Path(__file__).parent
KEPT = HERE / "runs"
SMALL = ("config.json", "curves.csv", "learner.csv", "compute.json", "retrained.json")  # retrained.json: reference.py


def finished_runs(runs: Path) -> list[Path]:
    """Run directories under ``runs`` (``<task>/<agent>/seed<seed>``) with all their results files."""
    found = []
    for config_path in sorted(runs.glob("*/*/seed*/config.json")):
        splits = FINAL_SPLITS[json.loads(config_path.read_text())["final_split"]]
        if all((config_path.parent / f"results_{split}.json").is_file() for split in splits):
            found.append(config_path.parent)
    return found


def _small_files(run_dir: Path) -> list[Path]:
    """The run's small outputs that exist (random_actions trains nothing, so it has no curves.csv)."""
    return [p for p in (run_dir / name for name in SMALL) if p.is_file()] + sorted(run_dir.glob("results_*.json"))


def copy_runs(source: Path, target: Path) -> list[Path]:
    """Copy the small outputs of each finished run under ``source`` that ``target`` lacks or holds
    differently; the runs copied, as paths relative to ``source``."""
    copied = []
    for run_dir in finished_runs(source):
        relative = run_dir.relative_to(source)
        destination = target / relative
        files = _small_files(run_dir)
        if all((destination / f.name).is_file() and (destination / f.name).read_bytes() == f.read_bytes()
               for f in files):
            continue
        destination.mkdir(parents=True, exist_ok=True)
        for f in files:
            shutil.copy2(f, destination / f.name)
        copied.append(relative)
    return copied


def commit(copied: list[Path]) -> None:
    names = ", ".join(str(p) for p in copied[:6]) + (f" and {len(copied) - 6} more" if len(copied) > 6 else "")
    subprocess.run(["git", "add", str(KEPT)], check=True)
    subprocess.run(["git", "commit", "-q", "-m", f"Study: {len(copied)} finished run(s): {names}", "--", str(KEPT)],
                   check=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", type=Path, help="the study sweep's --out directory")
    parser.add_argument("--restore", action="store_true", help="copy the kept runs back into RUNS")
    parser.add_argument("--commit", action="store_true", help="commit the newly kept runs")
    args = parser.parse_args()
    if args.restore:
        copied = copy_runs(KEPT, args.runs)
        print(f"restored {len(copied)} run(s) into {args.runs}")
        return
    copied = copy_runs(args.runs, KEPT)
    print(f"kept {len(copied)} new or changed run(s) in {KEPT}")
    if copied and args.commit:
        commit(copied)


if __name__ == "__main__":
    main()
