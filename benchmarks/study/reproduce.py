"""Does this machine reproduce a kept study run? Train it again for its first curve points and compare.

    python3 benchmarks/study/reproduce.py TASK AGENT [--seed 0] [--points 1] [--zoo study.yaml] [--kept DIR]

The run's configuration is the zoo file's, cut to ``points x eval_every`` frames and one final val
episode. The zoo's learning rate and clip range are constants, so the curve up to there does not
depend on the run's length. The new curves.csv rows are printed beside the kept run's
(``--kept``, default the committed runs), with the CPU and precision each trained on. Identical
rows: the training reproduces here. A difference already at frame 0 means the untrained policy's
test episodes (its forward pass) differ; a difference only later means the updates do.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
from pathlib import Path

from midbench.baselines.config import RunConfig, run_directory
from midbench.baselines.sweep import load_zoo
from midbench.baselines.train import train_run

sys.path.insert(0, str(Path(__file__).parent))  # the study's sibling scripts
from budget import machine_kind  # noqa: E402

HERE = Path(__file__).parent


def short_run(config: RunConfig, points: int) -> RunConfig:
    """``config`` cut to its first ``points`` curve intervals, with one final val episode."""
    return dataclasses.replace(config, frames=points * config.eval_every, final_split="val", final_episodes=1)


def curve_rows(run_dir: Path, frames: int) -> list[str]:
    """The run's curves.csv rows up to ``frames``."""
    return [row for row in (run_dir / "curves.csv").read_text().splitlines()[1:] if int(row.split(",")[0]) <= frames]


def machine(run_dir: Path) -> str:
    """The CPU and the bf16 kernels (or fp32) a run trained with."""
    return machine_kind(json.loads((run_dir / "config.json").read_text()))


def reproduce(config: RunConfig, points: int, kept: Path, out: Path) -> tuple[bool, list[str]]:
    """(identical, report lines) of ``config`` trained again under ``out`` against its kept run."""
    short = short_run(config, points)
    train_run(short, out, progress=False)
    again_dir = run_directory(out, config.task, config.agent, config.seed, config.variant)
    kept_dir = run_directory(kept, config.task, config.agent, config.seed, config.variant)
    kept_rows, again_rows = curve_rows(kept_dir, short.frames), curve_rows(again_dir, short.frames)
    lines = [f"{config.task} {config.agent} seed {config.seed}, the first {short.frames} frames "
             f"(kept: {machine(kept_dir)}; again: {machine(again_dir)})", "frames,split | kept | again"]
    for kept_row, again_row in zip(kept_rows, again_rows, strict=True):
        frames, split, kept_return = kept_row.split(",")[:3]  # frames,split,mean_return,... (more columns since)
        mark = "" if kept_row == again_row else "   <- differs"
        lines.append(f"{frames},{split} | {kept_return} | {again_row.split(',')[2]}{mark}")
    identical = kept_rows == again_rows
    lines.append("identical: the training reproduces here" if identical else "not identical")
    return identical, lines


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("task")
    parser.add_argument("agent")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--points", type=int, default=1, help="curve intervals to train (eval_every frames each)")
    parser.add_argument("--zoo", type=Path, default=HERE / "study.yaml")
    parser.add_argument("--kept", type=Path, default=HERE / "runs", help="where the kept run is")
    args = parser.parse_args()
    matches = [c for c in load_zoo(args.zoo) if (c.task, c.agent, c.seed) == (args.task, args.agent, args.seed)]
    if not matches:
        raise SystemExit(f"{args.zoo} has no run {args.task} {args.agent} seed {args.seed}")
    config = matches[0]
    kept_dir = run_directory(args.kept, config.task, config.agent, config.seed, config.variant)
    if not (kept_dir / "curves.csv").is_file():  # before training: nothing to compare with
        raise SystemExit(f"no kept run to compare with at {kept_dir} (its curves.csv): give --kept DIR (the "
                         "committed runs, benchmarks/study/runs/, hold none until study-2.1's runs land)")
    with tempfile.TemporaryDirectory() as out:
        identical, lines = reproduce(config, args.points, args.kept, Path(out))
    print("\n".join(lines))
    return 0 if identical else 1


if __name__ == "__main__":
    sys.exit(main())
