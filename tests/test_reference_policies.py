"""The reference directory (``baselines/reference/``) and its policies. What ships there is checked
as it lands: every results file loads under the current benchmark version with no two seeds of an
agent the same sample, and every policy directory is a loadable run. (Nothing ships while the
reference study study-2.1 runs, issue 37: study-2.0's files were removed; the checks are held
against a wrong directory of their own so that they are real when files land.) The machinery:
``examples/zoo_agent.py`` on an exported policy plays the episodes its run's results file says it did."""

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from midbench.baselines.config import PPOConfig, RunConfig
from midbench.baselines.train import train_run
from midbench.baselines.zoo_agent import export_run, load_run
from midbench.cli import main
from midbench.cli_leaderboard import reference_results
from midbench.envs import splits
from midbench.results import Results, ResultsError, checksum, load, merge, save

from scoring_helpers import made_up_results

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = ROOT / "baselines" / "reference"
EXAMPLE = ROOT / "examples" / "zoo_agent.py"
EPISODES = 2  # a building's first chunk: the run's final evaluation and `evaluate` step it in the same slots
TINY_PPO = PPOConfig(n_envs=2, n_steps=64, batch_size=64, n_epochs=1)


def problems(directory: Path) -> list[str]:
    """What is wrong with a reference directory: results files that do not load (another benchmark
    version or split, a bad checksum, missing episodes), an agent's seeds that are one sample
    (:func:`midbench.results.merge` refuses them), policy directories that are not loadable runs."""
    found = []
    for path in sorted(directory.glob("*.json")):
        try:
            results = load(path)
            merge([Results(results.task, results.split, results.agent, [e for e in results.episodes if e["seed"] == s],
                           [s], results.benchmark_version, results.split_hash) for s in results.seeds])
        except ResultsError as error:
            found.append(f"{path.name}: {error}")
    for run_dir in sorted(p for p in directory.glob("policies/*/*/seed*") if p.is_dir()):
        try:
            load_run(run_dir)
        except (ValueError, KeyError, OSError) as error:
            found.append(f"{run_dir.relative_to(directory)}: {error}")
    return found


def _tiny_run(tmp_path: Path, task: str, agent: str, seed: int = 0) -> Path:
    config = RunConfig(task=task, agent=agent, seed=seed, frames=128, eval_every=128, eval_episodes=1,
                       checkpoint_every=128, final_split="val", final_episodes=EPISODES, ppo=TINY_PPO)
    return train_run(config, tmp_path / "runs", progress=False).parent


def test_the_reference_directory_ships_with_its_readme_and_the_package_finds_it():
    assert reference_results().resolve() == REFERENCE.resolve()
    assert "study-2.1" in (REFERENCE / "README.md").read_text()


def test_what_ships_in_the_reference_directory_loads_and_is_what_it_says():
    assert problems(REFERENCE) == []


def test_the_check_of_the_reference_directory_finds_a_wrong_one(tmp_path):
    wrong = tmp_path / "reference"
    wrong.mkdir()
    save(made_up_results("MidNav", "scratch", [0, 1, 2], -6.0), wrong / "MidNav_scratch_val.json")
    assert problems(wrong) == []  # a right file
    old = json.loads((wrong / "MidNav_scratch_val.json").read_text())
    old["benchmark_version"] = "1.0"  # a file of another benchmark version (as study-2.0's are under 2.1)
    old["checksum"] = checksum(old)
    (wrong / "MidPlan_blind_val.json").write_text(json.dumps(old))
    one = made_up_results("MidNav", "random_actions", [0], -9.0)
    twice = one.episodes + [{**e, "seed": 1} for e in one.episodes]  # seed 1 the same sample as seed 0
    save(Results("MidNav", "val", "random_actions", twice, [0, 1]), wrong / "MidNav_random_actions_val.json")
    not_a_run = wrong / "policies" / "MidNav" / "scratch" / "seed0"
    not_a_run.mkdir(parents=True)
    (not_a_run / "config.json").write_text(json.dumps({"agent": "scratch", "seed": 0, "features": []}))
    found = problems(wrong)
    assert len(found) == 3, found
    assert "MidNav_random_actions_val.json: seeds 0 and 1 of random_actions have the same episodes" in found[0]
    assert found[1].startswith("MidPlan_blind_val.json: ") and "is for benchmark version 1.0" in found[1]
    assert found[2] == f"policies/MidNav/scratch/seed0: {not_a_run} has no trained model (model.zip); " \
                       "finish or resume its training first"


@pytest.mark.slow
@pytest.mark.parametrize("task, agent", [("MidNav", "scratch"), ("MidPlan", "blind"), ("MidPlan", "feature:normal")])
def test_an_exported_policy_replays_its_runs_results(task, agent, tmp_path, monkeypatch):
    """Each kind of agent once (what it sees differs: frames, zeros, a feature), in the layout
    reference.py ships, <task>/<agent>/seed<k>, played by examples/zoo_agent.py. (Not MidExplore:
    its 1,000-step episodes make this ten minutes here; the export is the same for every task.)"""
    run_dir = _tiny_run(tmp_path, task, agent)
    policies = tmp_path / "policies"
    export_run(run_dir, policies / task / run_dir.parent.name / "seed0")
    assert problems(tmp_path) == []
    monkeypatch.setenv("MIDBENCH_RUNS", str(policies))
    monkeypatch.setenv("MIDBENCH_TASK", task)
    monkeypatch.setenv("MIDBENCH_AGENT", agent)
    main_building = splits.buildings(task, "val")[0]
    out = tmp_path / "replayed.json"
    result = CliRunner().invoke(main, ["evaluate", str(EXAMPLE), "--task", task, "--split", "val", "--seeds", "0",
                                       "--buildings", main_building, "--episodes", str(EPISODES), "--out", str(out)])
    assert result.exit_code == 0, result.output
    recorded = load(run_dir / "results_val.json", allow_partial=True).episodes
    recorded = {(e["seed"], e["episode_id"]): e for e in recorded}
    replayed = load(out, allow_partial=True).episodes
    assert len(replayed) == EPISODES
    assert [recorded[e["seed"], e["episode_id"]] for e in replayed] == replayed
