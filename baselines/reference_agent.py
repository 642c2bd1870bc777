"""A reference policy of the benchmark as an agent file, for the server's verified evaluations
(``midbench leaderboard verify-reference``): packed with one agent's exported runs
(``baselines/reference/policies/<task>/<agent>/``, each ``seed<k>/`` a run directory), it scores
every seed there under the zoo name the runs record. Only the agent protocol is used, so it runs in
the sandbox like any submitted agent."""

import json
from pathlib import Path

from midbench.baselines.zoo_agent import load_run

HERE = Path(__file__).resolve().parent
RUNS = next(p for p in sorted(HERE.iterdir()) if p.is_dir() and any(p.glob("seed*/config.json")))
SEEDS = sorted(int(p.name[4:]) for p in RUNS.glob("seed*") if (p / "config.json").is_file())
NAME = json.loads((RUNS / f"seed{SEEDS[0]}" / "config.json").read_text())["agent"]


def make_agent(seed):
    return load_run(RUNS / f"seed{seed}")
