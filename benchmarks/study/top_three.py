"""After the five-seed round, the top three single features of MidNav and MidExplore get seeds 5-9
(reference.py's TOP_THREE_TASKS and EXTRA_SEEDS; PROTOCOL.md).

    python3 benchmarks/study/top_three.py [--runs runs/study] [--zoo benchmarks/study/study.yaml] [--write] [--commit]

For each task whose single features have all finished, the three with the highest mean val return
(:func:`reference.top_features`: chosen on val, never on test) are added to the task's
``extra_seeds`` line of the zoo file (``{}`` until then). A task where a single feature
already has more seeds is left alone: the choice is made once. It prints the choice; ``--write``
edits the zoo file (only that line, so its comments stay, and only if the file then holds exactly
the runs it held plus the new ones), ``--commit`` commits it. Exit status 0 when seeds were added,
1 when there was nothing to add: ``run.sh`` sweeps again on 0.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
from pathlib import Path

from midbench.baselines.sweep import load_zoo

sys.path.insert(0, str(Path(__file__).parent))  # the study's sibling scripts
from reference import EXTRA_SEEDS, complete_agents, merged_results, runs_to_add, seed_list, top_features  # noqa: E402

HERE = Path(__file__).parent
TASK_KEY = re.compile(r"^  (\w+):")  # a task under the zoo file's ``tasks:``
EXTRA_SEEDS_LINE = re.compile(r"^(    extra_seeds: \{)(.*?)(\}.*)$")


def chosen(zoo: Path, runs: Path) -> dict[str, list[str]]:
    """task -> its top three single features, for the tasks whose choice is due."""
    expected = load_zoo(zoo)
    complete = complete_agents(expected, runs)
    merged = merged_results(complete, runs)
    due = {}
    for task in dict.fromkeys(c.task for c in expected):
        if not runs_to_add(expected, task):
            continue
        top = top_features(merged, task, expected)
        if top:
            due[task] = top
    return due


def with_extra_seeds(text: str, due: dict[str, list[str]]) -> str:
    """The zoo file's text with each due feature on its task's ``extra_seeds`` line."""
    lines, task, missing = text.splitlines(keepends=True), None, set(due)
    for number, line in enumerate(lines):
        if key := TASK_KEY.match(line):
            task = key.group(1)
        elif (found := EXTRA_SEEDS_LINE.match(line)) and task in due:
            added = ", ".join(f'"{feature}": {EXTRA_SEEDS}' for feature in due[task])
            given = ", ".join(filter(None, (found.group(2).strip(), added)))  # an empty {} gains no comma
            lines[number] = f"{found.group(1)}{given}{found.group(3)}\n"
            missing.discard(task)
    if missing:
        raise ValueError(f"no '    extra_seeds: {{...}}' line under {sorted(missing)} in the zoo file's tasks")
    return "".join(lines)


def write(zoo: Path, due: dict[str, list[str]]) -> int:
    """Edit the zoo file; the number of runs it gained (checked: exactly the due features' seeds)."""
    before = {(c.task, c.agent, c.seed) for c in load_zoo(zoo)}
    edited = zoo.with_suffix(".edited.yaml")
    edited.write_text(with_extra_seeds(zoo.read_text(), due))
    try:
        after = {(c.task, c.agent, c.seed) for c in load_zoo(edited)}
    finally:
        text = edited.read_text()
        edited.unlink()
    wanted = {(task, feature, seed) for task, features in due.items() for feature in features for seed in EXTRA_SEEDS}
    if after != before | wanted:
        raise ValueError(f"the edited zoo file would not hold exactly the {len(wanted)} new runs; left unchanged")
    zoo.write_text(text)
    return len(wanted)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=Path, default=Path("runs/study"), help="the study sweep's --out directory")
    parser.add_argument("--zoo", type=Path, default=HERE / "study.yaml")
    parser.add_argument("--write", action="store_true", help="add the seeds to the zoo file")
    parser.add_argument("--commit", action="store_true", help="with --write: commit the zoo file")
    args = parser.parse_args()
    due = chosen(args.zoo, args.runs)
    if not due:
        print("nothing to add: every task's top three are chosen already, or its single features have not all finished")
        return 1
    for task, features in due.items():
        print(f"{task}: top three on val: {', '.join(features)} -> seeds {seed_list(EXTRA_SEEDS)}")
    if not args.write:
        return 1
    added = write(args.zoo, due)
    print(f"{args.zoo}: {added} runs added")
    if args.commit:
        chosen_now = "; ".join(f"{t} {', '.join(f)}" for t, f in due.items())
        message = f"Study: the top three single features get seeds {seed_list(EXTRA_SEEDS)}: {chosen_now} " \
                  "(top_three.py)"
        subprocess.run(["git", "commit", "-q", "-m", message, "--", str(args.zoo)], check=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
