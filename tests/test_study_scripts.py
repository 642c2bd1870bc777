"""The reference study's scripts (benchmarks/study/): keeping finished runs in the repository and
restoring them, and the compute projection from measured and study runs (made up here: study-2.0's
committed pilot, search and study runs were removed, issue 37, and study-2.1's have not landed)."""

import importlib.util
import json
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from click.testing import CliRunner

from midbench.baselines.config import REFERENCE_COMPUTE, RunConfig
from midbench.baselines.sweep import load_zoo
from midbench.cli import main

STUDY = Path(__file__).resolve().parents[1] / "benchmarks" / "study"


def _script(name: str):
    spec = importlib.util.spec_from_file_location(f"study_{name}", STUDY / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _run(root: Path, agent: str, seed: int, splits=("test", "val")) -> Path:
    run_dir = root / "MidNav" / agent / f"seed{seed}"
    run_dir.mkdir(parents=True)
    (run_dir / "config.json").write_text(json.dumps({"final_split": "both", "seed": seed}))
    (run_dir / "curves.csv").write_text("frames,split,mean_return,episodes\n")
    (run_dir / "compute.json").write_text('{"wall_seconds": {"training": 1.0}}')
    (run_dir / "model.zip").write_bytes(b"a checkpoint, never kept")
    for split in splits:
        (run_dir / f"results_{split}.json").write_text(json.dumps({"split": split, "episodes": []}))
    return run_dir


@pytest.fixture(scope="module")
def measured(tmp_path_factory) -> list[Path]:
    """Measured runs of every task (what budget.MEASURED names: a pilot's), one scratch and one
    feature agent a task, 0.01 s a frame, 2 s a curve point, 1 s an episode; and a random_actions run,
    which is not measured (it trains nothing)."""
    root = tmp_path_factory.mktemp("measured")
    for task in ("MidNav", "MidExplore", "MidPlan"):
        for agent in ("scratch", "feature:normal", "random_actions"):
            run_dir = root / task / agent.replace(":", "-") / "seed1001"
            run_dir.mkdir(parents=True)
            (run_dir / "config.json").write_text(json.dumps({"task": task, "agent": agent, "frames": 10000,
                                                             "eval_every": 1000}))
            (run_dir / "compute.json").write_text(json.dumps({"wall_seconds": {
                "training": 122.0, "test_curve_evaluation": 22.0, "final_evaluation": 40.0}}))
            (run_dir / "results_val.json").write_text(json.dumps({"episodes": [{}] * 40}))
    return [root]


def test_the_budget_says_what_to_measure_when_no_runs_measure_a_task(tmp_path):
    """study-2.0's pilot and search runs, the budget's measured runs, were removed: no traceback, the reason."""
    budget = _script("budget")
    with pytest.raises(SystemExit, match=r"no measured runs of MidExplore, MidNav, MidPlan under .*give --measured"):
        budget.table(STUDY / "study.yaml", [tmp_path / "none"], [], tmp_path / "none")


def _tiny_zoo(tmp_path: Path) -> list:
    """The runs of a zoo file of one 256-frame MidPlan scratch run (seed 0)."""
    zoo = tmp_path / "zoo.yaml"
    zoo.write_text(json.dumps({
        "frames": 256, "tasks": ["MidPlan"], "agents": ["scratch"], "seeds": [0],
        "run": {"eval_every": 128, "eval_episodes": 1, "checkpoint_every": 128, "final_split": "val",
                "final_episodes": 1},
        "ppo": {"n_envs": 2, "n_steps": 64, "batch_size": 64, "n_epochs": 1}}))
    return load_zoo(zoo)


def test_collect_keeps_finished_runs_small_files_and_restores_them(tmp_path):
    collect = _script("collect")
    runs, kept = tmp_path / "runs", tmp_path / "kept"
    _run(runs, "scratch", 0)
    _run(runs, "blind", 0, splits=("test",))  # val not scored yet: not finished
    assert collect.copy_runs(runs, kept) == [Path("MidNav/scratch/seed0")]
    assert sorted(p.name for p in (kept / "MidNav" / "scratch" / "seed0").iterdir()) == [
        "compute.json", "config.json", "curves.csv", "results_test.json", "results_val.json"]
    assert not (kept / "MidNav" / "blind").exists()
    assert collect.copy_runs(runs, kept) == []  # nothing new
    (runs / "MidNav" / "blind" / "seed0" / "results_val.json").write_text("{}")
    (runs / "MidNav" / "scratch" / "seed0" / "compute.json").write_text('{"wall_seconds": {"training": 2.0}}')
    assert collect.copy_runs(runs, kept) == [Path("MidNav/blind/seed0"), Path("MidNav/scratch/seed0")]
    fresh = tmp_path / "fresh"
    assert len(collect.copy_runs(kept, fresh)) == 2
    assert collect.finished_runs(fresh) == [fresh / "MidNav" / agent / "seed0" for agent in ("blind", "scratch")]
    no_curves = _run(runs, "random_actions", 0)  # it trains nothing: no curves.csv
    (no_curves / "curves.csv").unlink()
    assert collect.copy_runs(runs, kept) == [Path("MidNav/random_actions/seed0")]
    assert not (kept / "MidNav" / "random_actions" / "seed0" / "curves.csv").exists()


def test_the_budget_projection_counts_every_run_of_the_study(measured, tmp_path):
    budget = _script("budget")
    costs = budget.unit_costs(measured)
    rates = {"frame": 0.01, "curve_point": 2.0, "episode": 1.0}
    assert costs["MidNav"] == {**rates, "measured_runs": 2,
                               "families": {"scratch": {**rates, "measured_runs": 1},
                                            "feature": {**rates, "measured_runs": 1}}}
    assert set(costs) == {"MidNav", "MidExplore", "MidPlan"}
    runs = load_zoo(STUDY / "study.yaml")
    top_three_seeds = sum(r.agent.startswith("feature:") and r.seed >= 5 for r in runs)  # top_three.py adds them
    assert top_three_seeds in (0, 15, 30)  # MidNav's and MidExplore's, seeds 5-9
    sets = sum(r.agent.startswith(("max_coverage:", "random_set:")) for r in runs)
    assert sets in (0, 3 * 6 * 3)  # the cut: none, or seeds 0-2 once the budget holds them
    assert len(runs) == 3 * 25 * 5 + sets + top_three_seeds  # 25 agents x 5 seeds
    assert {(r.precision, r.device) for r in runs} == {("bf16", "cpu")}  # one learner, whatever the machine
    nav = next(r for r in runs if r.task == "MidNav" and r.agent == "scratch")
    cost = budget.run_cost(nav, costs)
    # the final evaluation scores MidNav's 375 test and 120 val episodes
    assert cost["final_evaluation"] == pytest.approx(495 * costs["MidNav"]["episode"])
    assert cost["training"] == pytest.approx(nav.frames * costs["MidNav"]["frame"])
    random_actions = next(r for r in runs if r.agent == "random_actions")
    assert budget.run_cost(random_actions, costs)["training"] == 0
    table = budget.table(STUDY / "study.yaml", measured, [], tmp_path / "no_study_runs_yet")
    assert f"| all | {len(runs)} |" in table and "| MidNav | " in table and " | 2 pilot/search runs | " in table
    if top_three_seeds < 30:  # some task's top three still to come: projected apart
        assert "Not in the file yet: the top three features' seeds 5-9 of " in table
    else:
        assert "top three features' seeds 5-9 are in the file" in table
        assert "Not in the file yet" not in table


def test_the_budget_says_which_tasks_top_three_are_still_to_be_added(measured):
    budget = _script("budget")
    study = load_zoo(STUDY / "study.yaml")
    before = [r for r in study if r.seed < 5]  # before top_three.py chose: the extra seeds are priced apart
    chosen = before + [replace(r, seed=seed) for r in before for seed in range(5, 10)
                       if r.task in ("MidNav", "MidExplore") and r.seed == 0
                       and r.agent in ("feature:normal", "feature:curvature", "feature:jigsaw")]
    assert "seeds 5-9 are in the file" in budget.top_three_line(chosen, 0.0)
    line = budget.top_three_line(before, 1800.0)
    assert line == ("Not in the file yet: the top three features' seeds 5-9 of MidNav, MidExplore, 15 runs a "
                    "task: 0.5 core-hours more.")  # MidPlan has no top three (H3's tasks)
    costs = budget.unit_costs(measured)
    features = [next(r for r in before if r.task == task and r.agent.startswith("feature:"))
                for task in ("MidNav", "MidExplore")]
    assert budget.pending_seconds(chosen, costs) == 0
    assert budget.pending_seconds(before, costs) == pytest.approx(
        15 * sum(sum(budget.run_cost(feature, costs).values()) for feature in features))


def test_another_agent_runs_under_the_studys_protocol():
    """`midbench sweep benchmarks/study/study.yaml --agents encoder:... --tasks ...`: a user's encoder
    trained exactly as the reference study's scratch and blind are (frames, PPO per task, learner)."""
    encoder = "encoder:examples/encoders/small_cnn.py"
    study = {(r.task, r.agent, r.seed): r for r in load_zoo(STUDY / "study.yaml")}
    mine = load_zoo(STUDY / "study.yaml", agents=[encoder, "scratch"], tasks=["MidPlan"])
    assert sorted((r.agent, r.seed) for r in mine) == sorted(
        [(encoder, s) for s in range(5)] + [("scratch", s) for s in range(5)])  # the study's seeds
    assert [r.seed for r in mine] == sorted(r.seed for r in mine)  # the study's order: seed by seed
    for run in mine:
        reference = study[("MidPlan", "scratch", 0)]
        assert (run.task, run.frames, run.eval_every, run.eval_episodes, run.ppo, run.protocol, run.precision,
                run.final_split) == (
            "MidPlan", reference.frames, reference.eval_every, 32, reference.ppo, "study-2.1", "bf16", "both")
    assert [r for r in mine if r.agent == "scratch"] == [study[("MidPlan", "scratch", s)] for s in range(5)]
    with pytest.raises(ValueError, match="has no task MidFoo; its tasks: MidNav, MidExplore, MidPlan"):
        load_zoo(STUDY / "study.yaml", tasks=["MidFoo"])
    listed = CliRunner().invoke(main, ["sweep", str(STUDY / "study.yaml"), "--agents", encoder, "--tasks",
                                       "MidNav, MidExplore", "--dry-run", "--out", "nowhere"])
    assert listed.exit_code == 0 and len(listed.output.splitlines()) == 10 and "MidPlan" not in listed.output
    search = CliRunner().invoke(main, ["sweep", str(STUDY / "search_2.1.yaml"), "--points", "lr3e-4_rs0.1",
                                       "--tasks", "MidExplore", "--agents", "scratch", "--dry-run", "--out", "nowhere"])
    assert search.exit_code == 0 and [line.split()[:2] for line in search.output.splitlines()] == [
        ["lr3e-4_rs0.1", "MidExplore"]] * 2  # its two seeds
    block = CliRunner().invoke(main, ["sweep", str(STUDY / "study.yaml"), "--tasks", "MidPlan", "--agents",
                                      "scratch", "--seeds", "1,3", "--dry-run", "--out", "nowhere"])
    assert block.exit_code == 0 and [line.split()[-5] for line in block.output.splitlines()] == ["1", "3"]
    assert [r.seed for r in load_zoo(STUDY / "study.yaml", ["scratch"], ["MidPlan"], seeds=[4])] == [4]
    with pytest.raises(ValueError, match="has no run of seed 12; its seeds: 0, 1, 2, 3, 4"):
        load_zoo(STUDY / "study.yaml", ["scratch"], ["MidPlan"], seeds=[1, 12])
    unknown = CliRunner().invoke(main, ["sweep", str(STUDY / "search_2.1.yaml"), "--points", "lr9", "--dry-run"])
    assert unknown.exit_code == 1 and "has no search point lr9; its search points: lr3e-4_vf1e-3," in unknown.output
    nothing = CliRunner().invoke(main, ["sweep", str(STUDY / "study.yaml"), "--agents", " , ", "--dry-run"])
    assert nothing.exit_code == 2 and "'--agents': names nothing" in nothing.output


def _study_scratch_run(root: Path, training: float) -> Path:
    """A study run of MidPlan scratch: 1,000 frames, 11 curve points in 22 s, 40 episodes scored in 40 s."""
    run_dir = root / "MidPlan" / "scratch" / "seed0"
    run_dir.mkdir(parents=True)
    (run_dir / "config.json").write_text(json.dumps({"task": "MidPlan", "agent": "scratch", "frames": 1000,
                                                     "eval_every": 100}))
    (run_dir / "compute.json").write_text(json.dumps({"wall_seconds": {
        "training": training, "test_curve_evaluation": 22.0, "final_evaluation": 40.0}}))
    for split, episodes in (("test", 30), ("val", 10)):  # the final evaluation scored both splits
        (run_dir / f"results_{split}.json").write_text(json.dumps({"episodes": [{}] * episodes}))
    return run_dir


def test_the_projection_takes_a_tasks_costs_from_the_studys_own_runs_once_it_has_them(measured, tmp_path):
    budget = _script("budget")
    _study_scratch_run(tmp_path, training=32.0)
    costs = budget.task_costs(measured, tmp_path)
    assert {k: v for k, v in costs["MidPlan"].items() if k != "families"} == {
        "frame": 0.01, "curve_point": 2.0, "episode": 1.0, "measured_runs": 1, "source": "study"}
    assert set(costs["MidPlan"]["families"]) == {"scratch", "feature"}  # the measured feature's rates stay
    assert costs["MidNav"]["source"] == "measured"  # no study run of MidNav under tmp_path
    planned = sum(run.task == "MidPlan" for run in load_zoo(STUDY / "study.yaml"))  # grows with top_three.py
    assert f"| MidPlan | {planned} | 1 study runs |" in budget.table(STUDY / "study.yaml", measured, [], tmp_path)


def test_a_run_is_priced_at_its_family_s_rates_where_the_study_has_runs_of_it(measured, tmp_path):
    """The study's MidPlan scratch trains at 0.05 s a frame, the measured feature at 0.01: a feature run
    costs the measured feature's rates, scratch the study's, a set (no run of its family) the task's."""
    budget = _script("budget")
    _study_scratch_run(tmp_path, training=72.0)
    costs = budget.task_costs(measured, tmp_path)
    runs = {r.agent: r for r in load_zoo(STUDY / "study.yaml") if r.task == "MidPlan" and r.seed == 0}
    frames = runs["scratch"].frames
    assert budget.run_cost(runs["scratch"], costs)["training"] == pytest.approx(0.05 * frames)
    assert budget.run_cost(runs["feature:normal"], costs)["training"] == pytest.approx(0.01 * frames)
    assert budget.cost_family("feature:normal") == "feature"
    assert budget.cost_family("max_coverage:k4") == "max_coverage:k4"
    priced_as_task = replace(runs["scratch"], agent="max_coverage:k4")
    assert budget.run_cost(priced_as_task, costs)["training"] == pytest.approx(0.05 * frames)  # the study's task rate


def test_the_projection_reports_each_kind_of_machine_s_rates_apart(measured, tmp_path):
    budget = _script("budget")
    for seed, kernels, training in ((0, None, 32.0), (1, "float32 on bf16 values", 62.0)):
        run_dir = tmp_path / "MidPlan" / "scratch" / f"seed{seed}"
        run_dir.mkdir(parents=True)
        hardware = ({"cpu_bf16": True, "cpu_amx": True, "cpu_capability": "AVX512"} if kernels is None  # recorded
                    else {"cpu_bf16": False, "cpu_amx": False, "cpu_capability": "AVX2", "bf16_kernels": kernels})
        (run_dir / "config.json").write_text(json.dumps({
            "task": "MidPlan", "agent": "scratch", "frames": 1000, "eval_every": 100,
            "compute": {"precision": "bf16", "hardware": hardware}}))
        (run_dir / "compute.json").write_text(json.dumps({"wall_seconds": {
            "training": training, "test_curve_evaluation": 22.0, "final_evaluation": 40.0}}))
        (run_dir / "results_test.json").write_text(json.dumps({"episodes": [{}] * 40}))
    amx, avx2 = "oneDNN's bf16 kernels on AMX", "float32 kernels on bf16 values on AVX2"
    assert budget.unit_costs([tmp_path], amx)["MidPlan"]["frame"] == 0.01  # the AMX run recorded no kernels
    assert budget.unit_costs([tmp_path], avx2)["MidPlan"]["frame"] == 0.04
    table = budget.table(STUDY / "study.yaml", measured, [], tmp_path)
    assert f"| {avx2} | MidPlan | 1 | 0.0400 | 2.0 | 1.00 |" in table
    assert f"| {amx} | MidPlan | 1 | 0.0100 | 2.0 | 1.00 |" in table
    left = len(load_zoo(STUDY / "study.yaml"))  # no run is finished: these have no results_val.json
    assert f"The {left} runs of the file still to go: " in table


def test_the_expected_cost_adds_what_finished_runs_spent_to_the_runs_to_go_at_one_machine_s_rates(measured,
                                                                                                    tmp_path):
    """The median rates price a run trained on a slow machine as if on a fast one; what it spent is
    counted as spent, and only the runs still to go are priced, at the machine's rates asked for."""
    budget = _script("budget")
    amx, avx2 = "oneDNN's bf16 kernels on AMX", "float32 kernels on bf16 values on AVX2"
    for seed, hardware, training in ((0, {"cpu_amx": True, "cpu_capability": "AVX512", "bf16_kernels": "onednn"},
                                      3600.0),
                                     (1, {"cpu_amx": False, "cpu_capability": "AVX2", "cpu_bf16": False,
                                          "bf16_kernels": "float32 on bf16 values"}, 36000.0)):
        run_dir = tmp_path / "MidPlan" / "scratch" / f"seed{seed}"
        run_dir.mkdir(parents=True)
        (run_dir / "config.json").write_text(json.dumps({
            "task": "MidPlan", "agent": "scratch", "frames": 61440, "eval_every": 6144,
            "compute": {"precision": "bf16", "hardware": hardware}}))
        (run_dir / "compute.json").write_text(json.dumps({"wall_seconds": {
            "training": training, "test_curve_evaluation": 0.0, "final_evaluation": 1800.0}}))
        for split in ("test", "val"):  # the study's runs score both splits: these two are finished
            (run_dir / f"results_{split}.json").write_text(json.dumps({"episodes": [{}] * 300}))
    assert budget.machine_kind(json.loads((tmp_path / "MidPlan/scratch/seed1/config.json").read_text())) == avx2
    runs = load_zoo(STUDY / "study.yaml")
    costs = budget.task_costs(measured, tmp_path)
    text = budget.expected_cost(runs, costs, tmp_path, 1.0, amx)
    spent = (3600 + 1800 + 36000 + 1800) / 3600
    rates = {**costs, **budget.unit_costs([tmp_path], amx)}
    left = [r for r in runs if not (r.task == "MidPlan" and r.agent == "scratch" and r.seed < 2)]
    to_go = (sum(sum(budget.run_cost(r, rates).values()) for r in left) + budget.pending_seconds(runs, rates)) / 3600
    assert f"the {spent:.1f} core-hours its 2 finished runs spent" in text
    assert f"plus {to_go:.1f} for the {len(runs) - 2} runs of the file still to go" in text
    assert f"at the rates of {amx}: **{spent + to_go:.1f} core-hours**" in text
    assert f"**{spent + to_go + 1.0:.1f}, " in text
    slow = next(r for r in runs if (r.task, r.agent, r.seed) == ("MidPlan", "scratch", 1))
    priced = sum(budget.run_cost(slow, costs).values()) / 3600
    assert (f"{avx2}: 1 finished, spent {(36000 + 1800) / 3600:.1f}, priced at {priced:.1f}"
            in budget.spent_by_machine(runs, costs, tmp_path))
    median = budget.expected_cost(runs, costs, tmp_path, 1.0)  # the runs to go at the two runs' median rates
    assert "at the median rates of the study's runs" in median and median != text


def test_spent_compute_counts_the_test_curves_once(tmp_path):
    budget = _script("budget")
    run_dir = _run(tmp_path, "scratch", 0)
    (run_dir / "compute.json").write_text(json.dumps({"wall_seconds": {
        "training": 100.0, "test_curve_evaluation": 20.0, "final_evaluation": 30.0}}))  # the curves inside training
    (run_dir / "results_val.json").write_text(json.dumps({"episodes": []}))
    assert budget.spent_seconds([tmp_path]) == 130.0


@pytest.mark.slow
def test_a_lost_checkpoint_is_trained_again_and_a_resumed_run_is_replaced(tmp_path):
    """On a fresh machine the kept runs have no checkpoints: reference.py --retrain trains a shipped
    policy's run again. Scoring the kept run's episodes, it gives its checkpoint only; scoring other
    ones (the kept run had resumed), it replaces the kept run. The budget counts both runs."""
    reference, budget = _script("reference"), _script("budget")
    expected = _tiny_zoo(tmp_path)
    runs, scratch = tmp_path / "runs", tmp_path / "retrained"
    reference.run_local(expected, runs)
    kept = runs / "MidPlan" / "scratch" / "seed0"
    (kept / "model.zip").unlink()  # what a fresh machine restores
    shipped = reference.policy_runs({("MidPlan", "scratch"): expected}, {}, expected)
    assert shipped == expected
    assert "has no model.zip" in reference.export_policies(shipped, runs, tmp_path / "none")[0]

    policies = tmp_path / "policies"
    notes = reference.retrain_lost(shipped, runs, policies, scratch, workers=1)
    assert notes == ["MidPlan scratch seed 0: trained again: the same episodes, its checkpoint taken"]
    record = json.loads((kept / "retrained.json").read_text())
    fresh = scratch / "MidPlan" / "scratch" / "seed0"
    assert record == {"identical": True,
                      "extra_wall_seconds": json.loads((fresh / "compute.json").read_text())["wall_seconds"]}
    assert (kept / "model.zip").read_bytes() == (fresh / "model.zip").read_bytes()
    assert reference.retrain_lost(shipped, runs, policies, scratch, workers=1) == []  # it has a checkpoint now
    first = budget.run_seconds(json.loads((kept / "compute.json").read_text())["wall_seconds"])
    assert budget.spent_seconds([runs]) == pytest.approx(first + budget.spent_seconds([scratch]))

    resumed = reference.load(kept / "results_val.json", allow_partial=True)  # as if it had resumed
    resumed.episodes[0]["return"] += 1.0
    reference.save(resumed, kept / "results_val.json")
    (kept / "compute.json").write_text('{"wall_seconds": {"training": 1000.0, "final_evaluation": 5.0}}')
    (kept / "model.zip").unlink()
    notes = reference.retrain_lost(shipped, runs, policies, scratch, workers=1)
    assert notes == ["MidPlan scratch seed 0: trained again: other episodes (the kept run had resumed, or trained "
                     "on another kind of machine), the new run replaces it"]
    for name in ("results_val.json", "curves.csv", "compute.json", "config.json", "model.zip"):
        assert (kept / name).read_bytes() == (fresh / name).read_bytes()
    assert json.loads((kept / "retrained.json").read_text()) == {
        "identical": False, "extra_wall_seconds": {"training": 1000.0, "final_evaluation": 5.0}}
    assert budget.spent_seconds([runs]) == pytest.approx(1005.0 + budget.spent_seconds([scratch]))
    exported = reference.export_policies(shipped, runs, policies)
    assert exported[0].endswith(str(policies / "MidPlan" / "scratch" / "seed0"))
    (kept / "model.zip").unlink()  # a fresh machine again: the policy ships, nothing to train
    assert reference.retrain_lost(shipped, runs, policies, scratch, workers=1) == []


def test_the_sweeps_clock_sets_wall_clock_times_cores_against_the_kept_runs(tmp_path, monkeypatch):
    budget = _script("budget")
    sweeps, kept = tmp_path / "sweeps.csv", tmp_path / "kept"
    assert "No sweep clock yet" in budget.clock_summary(budget.read_sweeps(sweeps))
    _run(kept, "scratch", 0)  # 1 s of training
    first = budget.clock("2026-01-01T10:00:00Z", 2, kept, sweeps)
    assert first["kept_seconds_at_start"] == first["kept_seconds_until"] == "1.0"
    _run(kept, "scratch", 1)
    budget.clock("2026-01-01T10:00:00Z", 2, kept, sweeps)  # the same start, later: its row moves on
    rows = budget.read_sweeps(sweeps)
    assert len(rows) == 1 and rows[0]["kept_seconds_until"] == "2.0" and rows[0]["until"] >= rows[0]["started"]
    rows = [{**rows[0], "started": "2026-12-18T10:00:00Z", "until": "2026-12-18T10:30:00Z"},  # two starts:
            {"started": "2026-12-18T11:00:00Z", "until": "2026-12-18T11:15:00Z", "workers": "2",
             "kept_seconds_at_start": "2.0", "kept_seconds_until": "1802.0"}]  # 1.5 core-hours paid
    summary = budget.clock_summary(rows)
    assert "2 sweep start(s)" in summary and "1.5 core-hours of wall clock x workers" in summary
    assert "hold 0.5 (33%)" in summary


@pytest.mark.slow
def test_reproduce_trains_a_kept_run_again_and_compares_its_first_curve_points(tmp_path):
    reproduce = _script("reproduce")
    config = _tiny_zoo(tmp_path)[0]
    kept = tmp_path / "kept"
    reproduce.train_run(config, kept, progress=False)  # the whole run, 256 frames
    assert reproduce.short_run(config, 1).frames == 128
    identical, lines = reproduce.reproduce(config, 1, kept, tmp_path / "again")
    assert identical and lines[-1] == "identical: the training reproduces here"
    assert [line.split(" |")[0] for line in lines[2:-1]] == ["0,test", "128,test"]  # no train episode ended yet
    curves = kept / "MidPlan" / "scratch" / "seed0" / "curves.csv"
    rows = curves.read_text().splitlines()
    changed = [row if not row.startswith("128,test,") else "128,test,99.0,1" for row in rows]
    assert changed != rows
    curves.write_text("\n".join(changed) + "\n")  # as if another machine had trained it
    identical, lines = reproduce.reproduce(config, 1, kept, tmp_path / "again2")
    assert not identical and lines[-2].endswith("<- differs") and lines[-1] == "not identical"
    assert lines[2].startswith("0,test") and "differs" not in lines[2]  # frame 0 still agrees


def _search_run(root: Path, point: str, seed: int, val_mean: float, entropy: float | None, task="MidNav") -> None:
    from midbench.results import save
    from scoring_helpers import made_up_results

    run_dir = root / point / task / "scratch" / f"seed{seed}"
    run_dir.mkdir(parents=True)
    save(made_up_results(task, "scratch", [seed], val_mean, seed_sd=0.0, episode_sd=0.01, rng_seed=seed),
         run_dir / "results_val.json")
    (run_dir / "curves.csv").write_text("frames,split,mean_return,episodes\n0,test,-8.0,32\n"
                                        "1024,train,-3.0,40\n1024,test,-4.0,32\n")
    (run_dir / "config.json").write_text(json.dumps({"task": task, "agent": "scratch", "seed": seed,
                                                     "variant": point, "frames": 1024}))
    (run_dir / "compute.json").write_text('{"wall_seconds": {"training": 10.0, "final_evaluation": 5.0}}')
    if entropy is not None:  # runs before study-2.1 have no learner.csv
        (run_dir / "learner.csv").write_text(f"frames,entropy,policy_gradient_loss\n1024,0.9,0.01\n2048,{entropy},-0.01\n")


def test_a_search_report_chooses_on_the_mean_of_a_point_s_seeds_and_keeps_every_seed(tmp_path):
    """Point a has the best single run (seed 2) but the worse mean: b is chosen; each seed's files are kept apart."""
    report = _script("report")
    zoo = tmp_path / "search.yaml"
    zoo.write_text(json.dumps({"frames": 1024, "tasks": ["MidNav"], "agents": ["scratch"], "seeds": [1, 2],
                               "run": {"eval_episodes": 32}, "search": {"a": {"ent_coef": 0.01}, "b": {}}}))
    runs, out = tmp_path / "runs", tmp_path / "out"
    for point, seed, mean, entropy in (("a", 1, -9.0, 0.5), ("a", 2, 3.0, 0.7), ("b", 1, 1.0, 0.2), ("b", 2, 2.0, None)):
        _search_run(runs, point, seed, mean, entropy)
    text = report.report(zoo, runs, out)
    assert "Chosen for MidNav (scratch's val return, mean over seeds): **b**" in text
    assert json.loads((out / "search_choice.json").read_text()) == {"MidNav": {"point": "b", "ppo": {}}}
    assert "| a | scratch | 2 |" in text and "| 0.700 | 0.50 |" in text
    assert "shows no test result" in text and "test return" not in text and "-4.000" not in text  # chosen on val
    kept = sorted(str(p.relative_to(out)) for p in out.glob("search/*/MidNav/scratch/seed*/*"))
    assert "search/a/MidNav/scratch/seed1/learner.csv" in kept and "search/b/MidNav/scratch/seed2/results_val.json" in kept
    assert "search/b/MidNav/scratch/seed2/learner.csv" not in kept and len(kept) == 4 * 5 - 1  # 5 small files a run
    again = report.report(zoo, out / "search", out)  # from the kept copies, as on a fresh clone
    assert again.split("## MidNav")[1].split("Compute")[0] == text.split("## MidNav")[1].split("Compute")[0]


def test_a_registered_rule_takes_the_candidate_unless_it_is_worse_by_more_than_one_se_on_some_task(tmp_path):
    """MidNav: candidate c lower by 0.5, SE sqrt(2/2 + 0) = 1 (sample variance 2): passes; MidExplore: lower
    by 1.0, SE sqrt(0.02/2 + 0.02/2) = 0.14: fails, so the control is chosen for both, though c has MidNav's
    best mean."""
    report = _script("report")
    zoo = tmp_path / "search.yaml"
    zoo.write_text(json.dumps({"frames": 1024, "tasks": ["MidNav", "MidExplore"], "agents": ["scratch"],
                               "seeds": [1, 2], "rule": {"control": "p", "candidate": "c"},
                               "search": {"p": {}, "c": {"reward_scale": 0.1}}}))
    runs, out = tmp_path / "runs", tmp_path / "out"
    for task, point, means in (("MidNav", "p", (1.0, 1.0)), ("MidNav", "c", (-0.5, 1.5)),
                               ("MidExplore", "p", (3.0, 3.2)), ("MidExplore", "c", (2.0, 2.2))):
        for seed, mean in zip((1, 2), means):
            _search_run(runs, point, seed, mean, 0.5, task)
    text = report.report(zoo, runs, out)
    choice = json.loads((out / "search_choice.json").read_text())
    midnav, midexplore = choice["MidNav"], choice["MidExplore"]
    assert midnav["point"] == midexplore["point"] == "p" and "Chosen by the rule, for every task: **p**" in text
    assert midnav["rule"]["passes"] and not midexplore["rule"]["passes"]
    assert midnav["rule"]["se"] == pytest.approx(1.0, abs=0.02)
    assert midexplore["rule"]["difference"] == pytest.approx(-1.0, abs=0.02)
    assert midexplore["rule"]["se"] == pytest.approx(np.sqrt(0.02), abs=0.02)
    shutil.rmtree(runs / "c" / "MidExplore" / "scratch" / "seed2")
    text = report.report(zoo, runs, out)
    assert "waits for every seed of both points" in text and json.loads((out / "search_choice.json").read_text()) == {}


@pytest.mark.slow
def test_the_learner_probes_measure_a_trained_run(tmp_path):
    """diagnose.py on a tiny blind MidPlan run: every loss term puts a gradient on the tower, and
    the value term's share is its norm over the policy term's; the episode probe's shares add up."""
    from midbench.baselines.config import PPOConfig, RunConfig
    from midbench.baselines.train import train_run

    diagnose = _script("diagnose")
    config = RunConfig(task="MidPlan", agent="blind", seed=1, frames=256, eval_every=256, eval_episodes=1,
                       checkpoint_every=256, final_split="val", final_episodes=1, precision="bf16",
                       ppo=PPOConfig(n_envs=2, n_steps=64, batch_size=64, n_epochs=1))
    run_dir = train_run(config, tmp_path, progress=False).parent
    (row,) = diagnose.gradient_norms(run_dir, rollouts=1)
    assert all(row[term] > 0 for term in ("policy", "value x vf_coef", "entropy x ent_coef"))
    assert row["value / policy"] == pytest.approx(row["value x vf_coef"] / row["policy"])
    probe = diagnose.episode_probe(run_dir, episodes=2)
    assert sum(probe["action shares"].values()) == pytest.approx(1.0) and probe["steps"] >= 2
    assert 0 < probe["entropy median"] <= probe["uniform entropy"]
    assert sum(b["episodes"] for b in probe["success by geodesic start distance (m)"].values()) == 2


def test_the_seeker_yardstick_reaches_crates_that_random_walks_miss():
    """diagnose.py seeker knows where the crate is: on 6 train episodes it succeeds on most."""
    probe = _script("diagnose").seeker_probe("MidNav", episodes=6)
    assert probe["episodes"] == 6 and probe["success"] >= 0.5


def test_the_seeker_yardstick_detours_on_midplan():
    """On MidPlan's train episodes the seeker that never detours pushes into the first obstacle;
    a detour a 4-frame stack can hold gets further on the same episodes."""
    diagnose = _script("diagnose")
    none, stack = (diagnose.seeker_probe("MidPlan", episodes=6, detour=d) for d in ("none", "stack"))
    assert stack["return"] > none["return"] and stack["success"] >= none["success"]
    with pytest.raises(ValueError, match="allowed: scripted, stack, observed, none"):
        diagnose.seeker_probe("MidPlan", episodes=1, detour="around")


def test_the_sighted_yardstick_knows_the_crate_only_while_it_sees_it():
    """diagnose.py seeker --sighted: spinning in place, it sees the crate on a few steps and
    finds at most the crates the all-knowing seeker finds on the same episodes."""
    diagnose = _script("diagnose")
    sighted, knowing = (diagnose.seeker_probe("MidNav", episodes=4, sighted=s) for s in (True, False))
    assert 0 < sighted["steps with the crate in view"] < 0.5
    assert sighted["success"] <= knowing["success"]


def test_returns_to_go_restart_after_each_done_and_leave_out_unfinished_episodes():
    rewards = np.array([[1.0, 2.0], [1.0, 2.0], [1.0, 2.0]])
    dones = np.array([[False, False], [True, False], [False, True]])
    returns, kept = _script("diagnose").returns_to_go(rewards, dones, gamma=0.5)
    assert returns[:, 0].tolist() == [1.5, 1.0, 1.0] and kept[:, 0].tolist() == [True, True, False]
    assert returns[:, 1].tolist() == [3.5, 3.0, 2.0] and kept[:, 1].tolist() == [True, True, True]


@pytest.mark.slow
def test_a_behaviour_clone_of_the_seeker_acts_like_it_and_ppo_trains_on_from_it(tmp_path):
    """diagnose.py clone: a clone fitted to the seeker's demonstrations picks the seeker's action on
    held-out steps far more often than the majority action would; a DAgger round adds the states
    the clone drives to; the clone is kept in a file, and a second probe loads it, warms its critic
    up without moving the policy (it plays the same episodes the same way), trains it by PPO, and
    plays copies of it moved by noise of PPO's step's size."""
    diagnose = _script("diagnose")
    rows, small = [], {"n_envs": 2, "n_steps": 64, "batch_size": 64, "n_epochs": 1}
    clone_file = tmp_path / "clone.pt"
    first = diagnose.clone_probe(demo_frames=1024, epochs=25, dagger=1, dagger_epochs=2, frames=0, episodes=1,
                                 ppo=small, clone_file=clone_file, report=rows.append)
    clone, dagger = first["clone"]
    assert clone["held-out accuracy"] > clone["majority action share"] + 0.2 and clone["success"] > 0.3
    assert dagger["dagger round"] == 1 and dagger["demonstration steps"] > clone["demonstration steps"]
    assert clone_file.is_file() and len(rows) == 4  # the seeker, two fits, one curve point
    again = diagnose.clone_probe(frames=4096, every=256, episodes=1, ppo=small, clone_file=clone_file,
                                 critic_warmup=128, noise=2, report=rows.append)
    assert again["clone"] == [{"loaded from": str(clone_file)}]
    assert [row["frames"] for row in again["curve"]] == [0, 256]  # the noise's draws replace PPO's further points
    same = ("success", "return", "collisions")
    assert {k: again["curve"][0][k] for k in same} == {k: first["curve"][0][k] for k in same}
    assert again["curve"][1]["last update"]["approx_kl"] >= 0
    assert {"greedy success", "greedy return"} <= set(again["curve"][1])
    assert [row["draw"] for row in again["noise"]] == [0, 1] and again["noise"][0]["weight change norm"] > 0
    assert again["ppo step norms"]["action_net.weight"] > 0


def test_the_noise_control_moves_each_tensor_as_far_as_ppo_did_in_a_random_direction():
    diagnose = _script("diagnose")
    start = {"a": torch.zeros(3, 4), "b": torch.ones(5)}
    norms = {"a": 0.5, "b": 2.0}
    first, again, other = (diagnose.perturbed(start, norms, seed) for seed in (0, 0, 1))
    for name in start:
        assert float((first[name] - start[name]).norm()) == pytest.approx(norms[name], rel=1e-5)
        assert torch.equal(first[name], again[name]) and not torch.allclose(first[name], other[name])


class _Leaning:
    """An agent that prefers forward (0.6), then left (0.3), then right (0.1), whatever it sees."""

    def probabilities(self, observations, episode_starts):
        return np.array([[0.6, 0.3, 0.1]])


def test_play_samples_the_distribution_or_takes_its_most_probable_action():
    diagnose = _script("diagnose")
    sampled, _ = diagnose.play(_Leaning(), "MidPlan", 2)
    greedy, probabilities = diagnose.play(_Leaning(), "MidPlan", 2, greedy=True)
    assert set(np.concatenate([r["actions"] for r in greedy])) == {0} and len(probabilities) > 0
    actions = np.concatenate([r["actions"] for r in sampled])
    assert 0.45 < np.mean(actions == 0) < 0.75 and np.mean(actions == 1) > 0.15


def test_the_observed_detour_is_a_function_of_what_blind_sees():
    """diagnose.py's ``observed`` seeker decides from the 4 stacked targets alone: in the training
    envs its every action is ``observed_detour`` of the policy's own observation (so a clone of it
    can be exact, and DAgger's labels are consistent), and it turns left after a blocked step,
    walks on after three left turns with the target on its right, and homes otherwise."""
    import math

    from midbench.baselines.config import PPOConfig, RunConfig
    from midbench.baselines.train import _new_model
    from midbench.baselines.vec import make_training_env

    diagnose = _script("diagnose")
    config = RunConfig(task="MidPlan", agent="blind", seed=6, ppo=PPOConfig(n_envs=2, n_steps=64, batch_size=64))
    model = _new_model(config, make_training_env("MidPlan", diagnose.parse_agent("blind"), None, 2, 6))
    demos = diagnose.demonstrations(model, "observed", 1024)
    assert len(demos["actions"]) > 100
    assert [diagnose.observed_detour(t) for t in demos["target"]] == demos["actions"].tolist()

    def stack(*frames):
        return np.array([[0.0, 0.0, 0.0]] * (4 - len(frames)) + [[r, math.cos(b), math.sin(b)] for r, b in frames]).ravel()

    assert diagnose.observed_detour(stack((5, 0.05))) == 0 and diagnose.observed_detour(stack((5, 0.5))) == 1
    assert diagnose.observed_detour(stack((5, 0.05), (5, 0.05))) == 1  # blocked: the first left turn
    assert diagnose.observed_detour(stack((5, 0.05), (5, -0.19), (5, -0.43), (5, -0.67))) == 0  # walks on
    assert diagnose.observed_detour(stack((5, -0.67), (4.9, -0.69), (4.8, -0.71), (4.7, -0.73))) == 2  # homes


def test_clone_s_ppo_fields_take_each_field_s_type_and_refuse_unknown_ones():
    diagnose = _script("diagnose")
    assert diagnose._ppo_fields(["learning_rate=3e-4", "n_epochs=4"]) == {"learning_rate": 3e-4, "n_epochs": 4}
    for bad in ("lr=3e-4", "learning_rate="):
        with pytest.raises(SystemExit, match="expected FIELD=VALUE with FIELD one of learning_rate"):
            diagnose._ppo_fields([bad])


def test_train_warns_where_its_learner_is_not_the_reference_studys():
    """The study's files name the learner `REFERENCE_COMPUTE` says (one fact, held in two places),
    and a run that resolves to another precision or device is told so."""
    for name in ("study.yaml", "pilot_2.1.yaml", "search_2.1.yaml", "search_2.1_at_F.yaml"):
        assert {(r.precision, r.device) for r in load_zoo(STUDY / name)} == {REFERENCE_COMPUTE}, name
    assert RunConfig(task="MidNav", agent="scratch", precision="bf16", device="cpu").learner_warning() is None
    warning = RunConfig(task="MidNav", agent="scratch", precision="fp32", device="cpu").learner_warning()
    assert "fp32/cpu" in warning and "bf16/cpu" in warning and "not with the reference board" in warning
