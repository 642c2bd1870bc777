"""The precision learning check's analysis: does the bf16 fast path learn what fp32 learns?

    python3 benchmarks/precision/analyse.py runs/precision --out benchmarks/precision

For each agent, the seed means of the final val evaluation (every frozen val episode) in fp32 and
in bf16, compared with the harness's seed-level rank test (exact, two-sided: twice the smaller
one-sided p) and, as a parametric second opinion, Welch's t-test on the same seed means. Writes
``learning_check.md`` (the table), ``MidPlan_curves.png`` (both precisions' curves together) and a
copy of each run's small outputs (config.json, curves.csv, results_val.json) under ``runs/``.
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

import numpy as np
from scipy import stats

from midbench.plots import learning_curves
from midbench.results import ResultsError, load, merge
from midbench.scoring import min_seed_test_p, seed_rank_test

PRECISIONS = ("fp32", "bf16")
METRICS = ("return", "success", "spl")
ALPHA = 0.05


def seed_episodes(precision: str, run_dirs: list[Path]) -> dict[int, list[dict]]:
    """{seed: its val episodes} of one agent's runs in one precision, refused (ResultsError) where a
    seed is in two runs or two seeds are one sample (the same episodes): :func:`midbench.results.merge`."""
    try:
        return merge([load(run_dir / "results_val.json") for run_dir in run_dirs]).by_seed()
    except ResultsError as error:
        raise ResultsError(f"{precision}: {error}") from None


def seed_means(seeds: dict[int, list[dict]], metric: str) -> np.ndarray:
    return np.array([np.mean([float(e[metric]) for e in episodes]) for _, episodes in sorted(seeds.items())])


def two_sided_seed_test(x: np.ndarray, y: np.ndarray) -> float:
    return min(1.0, 2 * min(seed_rank_test(x, y), seed_rank_test(y, x)))


def runs_of(root: Path, precision: str, agent_dir: str) -> list[Path]:
    seeds = (root / precision / "MidPlan" / agent_dir).glob("seed*")
    return sorted(p for p in seeds if (p / "results_val.json").is_file())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", type=Path)
    parser.add_argument("--out", type=Path, default=Path(__file__).parent)
    args = parser.parse_args()
    agents = sorted({p.name for precision in PRECISIONS for p in (args.runs / precision / "MidPlan").glob("*")})
    lines = ["| agent | metric | fp32 seed means | bf16 seed means | fp32 mean | bf16 mean | seed rank test p "
             "(two-sided) | Welch t p | difference at 5 % |", "|---|---|---|---|---|---|---|---|---|"]
    all_runs = []
    for agent_dir in agents:
        runs = {precision: runs_of(args.runs, precision, agent_dir) for precision in PRECISIONS}
        all_runs += runs["fp32"] + runs["bf16"]
        if not runs["fp32"] or not runs["bf16"]:
            lines.append(f"| {agent_dir} | - | {len(runs['fp32'])} runs | {len(runs['bf16'])} runs | | | | | "
                         "unfinished |")
            continue
        seeds = {precision: seed_episodes(precision, runs[precision]) for precision in PRECISIONS}
        for metric in METRICS:
            x, y = seed_means(seeds["fp32"], metric), seed_means(seeds["bf16"], metric)
            p_rank = two_sided_seed_test(x, y)
            p_welch = float(stats.ttest_ind(x, y, equal_var=False).pvalue)
            verdict = "yes" if min(p_rank, p_welch) < ALPHA else "no"
            lines.append(f"| {agent_dir} | {metric} | {', '.join(f'{v:.3f}' for v in x)} | "
                         f"{', '.join(f'{v:.3f}' for v in y)} | {x.mean():.3f} | {y.mean():.3f} | {p_rank:.3f} | "
                         f"{p_welch:.3f} | {verdict} |")
        floor = min(1.0, 2 * min_seed_test_p(len(seeds["fp32"]), len(seeds["bf16"])))
        lines.append(f"| {agent_dir} | | {len(seeds['fp32'])} seeds | {len(seeds['bf16'])} seeds | | | smallest "
                     f"possible: {floor:.3f} | | |")
        for precision in PRECISIONS:
            for run_dir in runs[precision]:
                target = args.out / "runs" / precision / agent_dir / run_dir.name
                target.mkdir(parents=True, exist_ok=True)
                for name in ("config.json", "curves.csv", "results_val.json"):
                    shutil.copy2(run_dir / name, target / name)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "learning_check.md").write_text("\n".join(lines) + "\n")
    if all_runs:
        learning_curves(all_runs, args.out / "MidPlan_curves.png",
                        label=lambda config: f"{config['agent']} {config.get('compute', {}).get('precision', 'fp32')}")
    print("\n".join(lines))


if __name__ == "__main__":
    try:
        main()
    except ResultsError as error:
        raise SystemExit(f"analyse.py: {error}") from None
