"""The shipped reference policies (``baselines/reference/policies/``, exported by the reference study)
are the agents whose results ship beside them: ``examples/zoo_agent.py`` on a shipped policy plays
the first episodes of the main test building exactly as the shipped results file says it did."""

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from midbench.baselines.config import run_directory
from midbench.baselines.sweep import load_zoo
from midbench.cli import main
from midbench.envs import splits
from midbench.envs.tasks import TASKS
from midbench.results import load

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = ROOT / "baselines" / "reference"
EXAMPLE = ROOT / "examples" / "zoo_agent.py"
EPISODES = 8  # one lockstep batch at `evaluate`'s default --batch, as the run's final evaluation began


def shipped_policies() -> list[tuple[str, str]]:
    """(task, agent directory) of every shipped policy that has a seed 0."""
    return sorted((p.parents[2].name, p.parents[1].name) for p in REFERENCE.glob("policies/*/*/seed0/model.zip"))


def replayed_policies() -> list[tuple[str, str]]:
    """Each kind of agent once a task (what it sees differs: zeros, pixels, a feature): scratch, blind
    and the first shipped feature agent."""
    first_feature = {}
    for task, agent_dir in shipped_policies():
        if agent_dir.startswith("feature-"):
            first_feature.setdefault(task, (task, agent_dir))
    return [p for p in shipped_policies() if p[1] in ("scratch", "blind")] + list(first_feature.values())


def test_scratch_and_blind_policies_ship_for_every_task():
    assert {(task, agent) for task in TASKS for agent in ("scratch", "blind")} <= set(shipped_policies())


def test_each_tasks_top_three_features_ship_once_the_study_has_chosen_them():
    """top_three.py gives a task's top three single features seeds 3 and 4 in study.yaml; their seed 0
    policies ship (reference.py exports them, or trains them again with --retrain)."""
    chosen = {(r.task, run_directory(Path(), r.task, r.agent, 0).parent.name)
              for r in load_zoo(ROOT / "benchmarks" / "study" / "study.yaml")
              if r.agent.startswith("feature:") and r.seed > 2}
    assert sorted(task for task, _ in chosen) == sorted(list(TASKS) * 3)  # the study has chosen on every task
    assert chosen <= set(shipped_policies())


@pytest.mark.slow
@pytest.mark.parametrize("task, agent_dir", replayed_policies())
def test_a_shipped_policy_replays_its_shipped_results(task, agent_dir, tmp_path, monkeypatch):
    runs = REFERENCE / "policies"
    agent = json.loads((runs / task / agent_dir / "seed0" / "config.json").read_text())["agent"]
    monkeypatch.setenv("MIDBENCH_RUNS", str(runs))
    monkeypatch.setenv("MIDBENCH_TASK", task)
    monkeypatch.setenv("MIDBENCH_AGENT", agent)
    main_building = splits.buildings(task, "test")[0]
    out = tmp_path / "replayed.json"
    result = CliRunner().invoke(main, ["evaluate", str(EXAMPLE), "--task", task, "--split", "test", "--seeds", "0",
                                       "--buildings", main_building, "--episodes", str(EPISODES), "--out", str(out)])
    assert result.exit_code == 0, result.output
    shipped = {(e["seed"], e["episode_id"]): e for e in load(REFERENCE / f"{task}_{agent_dir}_test.json").episodes}
    replayed = load(out, allow_partial=True).episodes
    assert len(replayed) == EPISODES
    assert [shipped[e["seed"], e["episode_id"]] for e in replayed] == replayed

