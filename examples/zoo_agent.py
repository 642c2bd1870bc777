"""A trained zoo run (``midbench train`` / ``midbench sweep``) as an agent for ``midbench evaluate``.

    MIDBENCH_RUNS=runs MIDBENCH_TASK=MidPlan MIDBENCH_AGENT=feature:normal \\
        midbench evaluate examples/zoo_agent.py --task MidPlan --split test

Each seed is the run ``$MIDBENCH_RUNS/<task>/<agent>/seed<seed>``: the seeds are the run
directories that exist. The agent steps episodes in batches (``act_batch``), encoding all frames
of a step in one call.
"""

import json
import os
from pathlib import Path

from midbench.baselines.config import run_directory
from midbench.baselines.zoo_agent import load_run

RUNS = Path(os.environ.get("MIDBENCH_RUNS", "runs"))
TASK = os.environ.get("MIDBENCH_TASK", "MidPlan")
AGENT = os.environ.get("MIDBENCH_AGENT", "scratch")  # the zoo name, e.g. feature:normal or encoder:my_cnn.py
SEEDS = sorted(int(p.name[4:]) for p in run_directory(RUNS, TASK, AGENT, 0).parent.glob("seed*")) or [0]
NAME, RESOLUTION = AGENT, 64
_first = run_directory(RUNS, TASK, AGENT, SEEDS[0]) / "config.json"
if _first.is_file() and json.loads(_first.read_text()).get("encoder"):  # an encoder file's runs: its name and frames
    _encoder = json.loads(_first.read_text())["encoder"]
    NAME, RESOLUTION = f"encoder:{_encoder['name']}", _encoder["resolution"]


def make_agent(seed):
    return load_run(run_directory(RUNS, TASK, AGENT, seed))
