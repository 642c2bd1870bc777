"""A trained zoo run (``midbench train`` / ``midbench sweep``) as an agent for ``midbench evaluate``.

    MIDBENCH_RUNS=runs MIDBENCH_TASK=MidPlan MIDBENCH_AGENT=feature:normal \\
        midbench evaluate examples/zoo_agent.py --task MidPlan --split test

Each seed is the run ``$MIDBENCH_RUNS/<task>/<agent>/seed<seed>``: the seeds are the run
directories that exist. The agent steps episodes in batches (``act_batch``), encoding all frames
of a step in one call.
"""

import os
from pathlib import Path

from midbench.baselines.config import run_directory
from midbench.baselines.zoo_agent import load_run

RUNS = Path(os.environ.get("MIDBENCH_RUNS", "runs"))
TASK = os.environ.get("MIDBENCH_TASK", "MidPlan")
NAME = os.environ.get("MIDBENCH_AGENT", "scratch")
SEEDS = sorted(int(p.name[4:]) for p in run_directory(RUNS, TASK, NAME, 0).parent.glob("seed*")) or [0]


def make_agent(seed):
    return load_run(run_directory(RUNS, TASK, NAME, seed))
