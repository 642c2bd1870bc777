"""The study's findings report (benchmarks/study/findings.py) on a made-up study whose answers are
known: semantic features lead on MidNav and geometric ones on MidExplore, the features learn faster
than scratch, and every agent ranks the same on every test building."""

import dataclasses
import functools
import importlib.util
import json
import math
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

from midbench.results import load, save

from scoring_helpers import made_up_results

STUDY = Path(__file__).resolve().parents[1] / "benchmarks" / "study"
SEMANTIC = ("class_object", "segment_semantic", "class_scene")
GEOMETRIC = ("depth_euclidean", "reshading", "room_layout")
# (MidNav mean return, MidExplore mean return, frames scale of the test curve's rise)
AGENTS = {"scratch": (-6.0, 2.0, 40_000), "blind": (-7.0, 1.8, 40_000),
          **{f"feature:{f}": (2.0 - k, 2.6 + 0.3 * k, 8_000) for k, f in enumerate(SEMANTIC)},
          **{f"feature:{f}": (-1.0 - k, 4.5 - 0.3 * k, 8_000) for k, f in enumerate(GEOMETRIC)},
          "max_coverage:k2": (0.5, 3.5, 10_000), "random_set:k2": (-3.0, 2.5, 20_000),
          "random_actions": (-9.0, 1.0, 1)}
SEEDS = (0, 1, 2)
BEST = "best single feature (chosen on val, tested on test)"  # a row of the side-by-side table


@functools.cache
def _script(name: str):
    spec = importlib.util.spec_from_file_location(f"study_{name}", STUDY / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def _findings():
    return _script("findings")


def _write_run(root: Path, task: str, agent: str, seed: int, mean: float, scale: float) -> None:
    run_dir = root / task / agent.replace(":", "-") / f"seed{seed}"
    run_dir.mkdir(parents=True)
    for split in ("test", "val"):
        results = made_up_results(task, agent, [seed], mean, seed_sd=0.1, episode_sd=0.5, split=split,
                                  rng_seed=seed)
        save(results, run_dir / f"results_{split}.json")
    start = -8.0 if task == "MidNav" else 1.0
    rows = ["frames,split,mean_return,episodes", f"0,test,{start},8"]
    for frames in range(6144, 61441, 6144):
        level = start + (mean - start) * (1 - math.exp(-frames / scale))
        rows += [f"{frames},train,{level + 1.0},30", f"{frames},test,{level},8"]
    if agent != "random_actions":  # it trains nothing, so it has no curves
        (run_dir / "curves.csv").write_text("\n".join(rows) + "\n")
    # seed 0 recorded as before bf16_kernels existed (on AMX), seed 1 on AVX-512's bf16 instructions without
    # AMX, seed 2 on a CPU without oneDNN's bf16 kernels
    hardware = [{"cpu_bf16": True, "cpu_amx": True, "cpu_capability": "AVX512"},
                {"cpu_bf16": True, "cpu_amx": False, "cpu_capability": "AVX512", "bf16_kernels": "onednn"},
                {"cpu_bf16": False, "cpu_amx": False, "cpu_capability": "AVX2",
                 "bf16_kernels": "float32 on bf16 values"}][seed % 3]
    (run_dir / "config.json").write_text(json.dumps({"task": task, "agent": agent, "seed": seed, "features": [],
                                                     "frames": 61440, "eval_every": 6144,
                                                     "compute": {"precision": "bf16", "hardware": hardware}}))
    (run_dir / "compute.json").write_text(json.dumps({"wall_seconds": {"training": 360.0, "final_evaluation": 90.0}}))


@pytest.fixture(scope="module")
def made_up_study(tmp_path_factory):
    root = tmp_path_factory.mktemp("study")
    zoo = root / "zoo.yaml"
    zoo.write_text(json.dumps({"frames": 61440, "tasks": ["MidNav", "MidExplore"], "agents": list(AGENTS),
                               "seeds": list(SEEDS), "run": {"eval_every": 6144, "final_split": "both"}}))
    for agent, (nav, explore, scale) in AGENTS.items():
        for seed in SEEDS:
            if agent == "random_set:k2" and seed == 2:
                continue  # one run still to go
            _write_run(root / "runs", "MidNav", agent, seed, nav, scale)
            _write_run(root / "runs", "MidExplore", agent, seed, explore, scale)
    findings = _findings()
    study = findings.read_study(zoo, root / "runs")
    text = findings.report(study, root / "out")
    return findings, study, text, root / "out", zoo


def test_frames_to_reach_is_the_first_point_at_the_level():
    findings = _findings()
    frames, returns = np.array([0, 10, 20, 30]), np.array([-5.0, -2.0, 1.0, 0.0])
    assert findings.frames_to_reach(frames, returns, 0.5) == 20
    assert findings.frames_to_reach(frames, returns, -5.0) == 0
    assert findings.frames_to_reach(frames, returns, 2.0) == math.inf
    # 90 % of the way from the untrained level to the best point, also for negative returns
    level = findings.h1_level([(frames, np.array([-10.0, -6.0, -4.0, -5.0]))])
    assert (level.start, level.best) == (-10.0, -4.0) and level.level == pytest.approx(-4.6)


def test_a_count_of_agents_better_than_scratch_reproduces_only_the_same_share():
    """The paper's 4 of 22 on exploration is not reproduced by most agents beating scratch, nor its
    19 of 22 on planning by a few; 17 of 22 is matched by 15 of 17."""
    findings = _findings()
    assert findings.same_share_p((17, 22), (15, 17)) > findings.ALPHA
    assert findings.same_share_p((4, 22), (15, 17)) < 0.001
    assert findings.same_share_p((19, 22), (4, 16)) < 0.001
    assert findings.same_share_p((5, 10), (5, 10)) == pytest.approx(1.0)


def test_a_flat_scratch_curve_gives_no_h1_level():
    """Scratch seeds whose test curve only wanders: its best point is above its start by noise alone."""
    findings = _findings()
    frames = np.arange(0, 61441, 6144)
    wandering = [(frames, 2.8 + 0.3 * np.random.default_rng(seed).standard_normal(len(frames))) for seed in range(5)]
    rising = [(frames, r - 8 * np.exp(-frames / 20_000)) for frames, r in wandering]
    assert not findings.h1_level(wandering).informative
    assert findings.h1_level(rising).informative


def test_the_report_lists_what_is_missing(made_up_study):
    _, study, text, *_ = made_up_study
    assert len(study.runs) == len(study.expected) - 2
    assert ("| MidNav | 32 | 48 | random_set:k2 (2); the top three single features' seeds 5-9 (15 runs: "
            "top_three.py adds them once every single feature has finished) |") in text


def test_the_compute_section_counts_the_runs_of_each_kind_of_machine(made_up_study):
    findings, _, text, *_ = made_up_study
    assert ("18 with float32 kernels on bf16 values on AVX2 (2.2 core-hours); 6 with no network (random actions) "
            "(0.8 core-hours); 20 with oneDNN's bf16 kernels on AMX (2.5 core-hours); 20 with oneDNN's bf16 "
            "kernels on AVX512 (2.5 core-hours).") in text
    # 64 runs of 450 s spent; still to go: random_set:k2's seed 2 on both tasks and the top three's extra seeds
    assert "Expected cost of the study: the 8.0 core-hours its 64 finished runs spent" in text
    assert "for the 2 runs of the file still to go and the top three's seeds not in it yet" in text
    assert findings.machine_kind({"task": "MidNav"}) == "fp32 on an unrecorded CPU"  # 1.0's runs recorded no compute
    assert "No sweep clock yet" in text  # the clock beside its runs, not the study's own


def test_oneDNN_emulating_bf16_on_avx512_is_another_kind_of_machine():
    """An AVX-512 CPU without bf16 instructions (Cascade Lake) still gets oneDNN's bf16 kernels, emulated."""
    findings = _findings()

    def kind(**hardware):
        return findings.machine_kind({"compute": {"precision": "bf16", "hardware": {
            "cpu_capability": "AVX512", "cpu_amx": False, "bf16_kernels": "onednn", **hardware}}})
    assert kind(cpu_bf16=True) == "oneDNN's bf16 kernels on AVX512"
    assert kind(cpu_bf16=False) == "oneDNN's bf16 kernels on AVX512 without bf16 instructions"


def test_h1_finds_the_fast_learners(made_up_study):
    findings, study, text, *_ = made_up_study
    level, speeds = findings.sample_efficiency(study, "MidNav")
    assert level.informative
    by_agent = {s.agent: s for s in speeds}
    assert all(by_agent[f"feature:{f}"].significant for f in SEMANTIC + GEOMETRIC)
    assert not by_agent["blind"].significant
    assert max(np.median(by_agent[f"feature:{f}"].frames) for f in SEMANTIC) < np.median(by_agent["scratch"].frames)
    assert "main test building's first 8 episodes every 6,144 frames" in text  # the zoo file's curve, not a constant


def test_h2_h3_and_the_side_by_side_say_what_the_data_say(made_up_study):
    _, _, text, out, _ = made_up_study
    # the top three's seeds 5-9 are still to come: 18 of the single features' 33 runs
    # chosen on val, ahead of the second on val on test (3 seeds a side: the seed test's smallest p)
    assert (f"| MidNav: {BEST} | class_object | feature:class_object (p better than the second on val: 0.050) | "
            "reproduced so far (18 of 33 runs) |") in text
    assert (f"| MidExplore: {BEST} | depth_euclidean | feature:depth_euclidean (p better than the second on val: "
            "0.050) | reproduced so far (18 of 33 runs) |") in text
    assert "9 of 9 pairs reversed in both directions" in text
    assert "With 3 seeds a side a seed test's smallest p is 0.05; with 8, 7.77e-05." in text
    assert "Single features in the top three of both tasks on test: none." in text
    for picture in ("h1_MidNav.png", "h2_MidNav.png", "h3_ranks.png", "universality.png"):
        assert (out / "figures" / picture).stat().st_size > 10_000


def test_findings_about_the_best_features_wait_for_every_single_feature(made_up_study, tmp_path):
    findings, study, text, _, zoo = made_up_study
    # the paper's tables' agents alone: blind and the six features, not max-coverage, random sets or actions
    counted = "agents of the paper's tables better than scratch (test, Q = 0.2)"
    # shares that Fisher's test cannot tell apart are not shown equal: inconclusive, not reproduced
    assert f"| MidNav: {counted} | 17 of 22 | 6 of 7 (p same share: 1); 6 with runs to come" in text
    assert next(line for line in text.splitlines() if f"MidNav: {counted}" in line).endswith("| inconclusive so far "
                                                                                              "(32 of 48 runs) |")
    # 6 of 7 against the paper's 4 of 22, but the top three's seeds 5-9 could still make it 0 of 7
    explore = next(line for line in text.splitlines() if f"MidExplore: {counted}" in line)
    assert explore.startswith(f"| MidExplore: {counted} | 4 of 22 | 6 of 7 (p same share: 0.0026); 6 with runs to "
                              "come, so it can end from 0 to 6 of 7 (the largest p same share in that range: 1) | "
                              "inconclusive so far"), explore
    assert "reproduced so far (32 of 48 runs)" in text  # random_set:k2's last seed, the top three's seeds 5-9
    runs = tmp_path / "runs"
    shutil.copytree(study.runs[0].directory.parents[2], runs)
    shutil.rmtree(runs / "MidNav" / "feature-class_object" / "seed2")
    partial = findings.report(findings.read_study(zoo, runs), tmp_path / "out")
    assert f"| MidNav: {BEST} | class_object | - | not yet |" in partial
    assert "| MidNav: rho main vs other test buildings | 0.93 | - | not yet |" in partial
    assert "Not yet: needs every single feature's runs on both MidNav and MidExplore" in partial
    explore_best = (f"| MidExplore: {BEST} | depth_euclidean | feature:depth_euclidean (p better than the second on "
                    "val: 0.050) | reproduced so far (18 of 33 runs) |")
    assert explore_best in partial


def test_the_seeds_to_come_bound_the_count_both_ways():
    """b's p of 0.15 passes no BH threshold with a and c at 0.5, but would with them at 0: the count can
    grow past the agents whose p moves; c's 0.1 passes with b at 0.05 (BH's threshold is then 0.13) but
    not with b at 1."""
    findings = _findings()
    assert findings.found_better_if({"a": 0.5, "b": 0.15, "c": 0.5}, {"a", "c"}, 0.0) == 3
    assert findings.found_better_if({"a": 0.5, "b": 0.15, "c": 0.5}, set(), 0.0) == 0
    assert findings.found_better_if({"a": 0.01, "b": 0.5, "c": 0.5}, {"b", "c"}, 1.0) == 1
    assert findings.found_better_if({"a": 0.5, "b": 0.05, "c": 0.1}, set(), 1.0) == 2
    assert findings.found_better_if({"a": 0.5, "b": 0.05, "c": 0.1}, {"b"}, 1.0) == 0


def test_the_agents_whose_tests_can_still_move_are_those_with_runs_to_come(tmp_path):
    """On a task without extra seeds: blind's and the feature's seed 1 to come moves them alone; scratch's
    seed 1 to come moves every agent (their tests are against it)."""
    findings = _findings()
    zoo = tmp_path / "zoo.yaml"
    zoo.write_text(json.dumps({"frames": 61440, "tasks": ["MidPlan"], "seeds": [0, 1],
                               "agents": ["scratch", "blind", "feature:normal", "pixels"]}))
    expected = findings.load_zoo(zoo)

    def moving(*landed):
        runs = [findings.Run(c, tmp_path, {}, {}, (), "AVX2") for c in expected if (c.agent, c.seed) in landed]
        return findings.seeds_to_come(findings.Study(expected, runs, {}, tmp_path), "MidPlan")

    seed0 = [(a, 0) for a in ("scratch", "blind", "feature:normal", "pixels")]
    assert moving(*seed0, ("scratch", 1), ("pixels", 1)) == {"blind", "feature:normal"}
    assert moving(*seed0, ("blind", 1), ("feature:normal", 1), ("pixels", 1)) == {
        "scratch", "blind", "feature:normal", "pixels"}
    assert moving(*seed0, *[(a, 1) for a, _ in seed0]) == set()


def test_a_count_is_not_reproduced_only_if_every_count_the_seeds_to_come_allow_differs():
    findings = _findings()
    finished = {"finished": (48, 48)}

    def row(**count):
        return findings._count_rows({"MidExplore": {**finished, **count}})[1]

    done = row(significant=6, compared=7, family=7, moving=0, at_least=6, at_most=6)
    assert done[2] == "6 of 7 (p same share: 0.0026)" and done[3] == "not reproduced"
    waiting = row(significant=6, compared=7, family=7, moving=3, at_least=3, at_most=7)
    assert waiting[2].endswith("; 3 with runs to come, so it can end from 3 to 7 of 7 (the largest p same share in "
                               "that range: 0.31)") and waiting[3] == "inconclusive"


def test_a_count_at_the_seed_test_s_floor_is_no_evidence_against_the_paper(made_up_study, tmp_path):
    """With one seed against scratch's three the seed test's smallest p is 1/4, above Q: no feature can be
    found better yet, so MidNav's 0 of 7 against the paper's 17 of 22 is inconclusive, not "not reproduced"."""
    findings, study, _, _, zoo = made_up_study
    runs = tmp_path / "runs"
    shutil.copytree(study.runs[0].directory.parents[2], runs)
    for feature in (*SEMANTIC, *GEOMETRIC):
        for seed in (1, 2):
            shutil.rmtree(runs / "MidNav" / f"feature-{feature}" / f"seed{seed}")
    text = findings.report(findings.read_study(zoo, runs), tmp_path / "out")
    row = next(line for line in text.splitlines() if line.startswith("| MidNav: agents of the paper's tables"))
    assert "| 0 of 7 (p same share: 0.00051); 6 with runs to come, so it can end from 0 to 6 of 7" in row, row
    assert row.endswith("| inconclusive so far (20 of 48 runs) |"), row  # was "not reproduced so far"


def test_an_agent_two_of_whose_seeds_play_alike_is_held_out_and_named(made_up_study, tmp_path):
    """Blind's seed 1 on MidNav is seed 0's episodes again: one sample (or two runs that collapsed
    alike). The report is still written, blind on MidNav counts in no finding, and the status says why."""
    findings, study, _, _, zoo = made_up_study
    runs = tmp_path / "runs"
    shutil.copytree(study.runs[0].directory.parents[2], runs)
    for split in ("test", "val"):
        seed0 = load(runs / "MidNav" / "blind" / "seed0" / f"results_{split}.json")
        copy = dataclasses.replace(seed0, episodes=[{**e, "seed": 1} for e in seed0.episodes], seeds=[1])
        save(copy, runs / "MidNav" / "blind" / "seed1" / f"results_{split}.json")
    held = findings.read_study(zoo, runs)
    assert list(held.held_out) == [("MidNav", "blind")]
    assert "blind" not in held.agents("MidNav") and "blind" in held.agents("MidExplore")
    assert held.finished("MidNav") == study.finished("MidNav")  # landed, not missing
    text = findings.report(held, tmp_path / "out")
    assert ("**Held out of every finding: blind on MidNav** (test: seeds 0 and 1 of blind have the same episodes, "
            "record for record") in text


def test_max_coverage_is_reproduced_by_non_inferiority_and_contradicted_by_a_significant_shortfall(
        made_up_study, tmp_path):
    """k4 above the best single feature on MidNav: not worse by the margin (a tenth of best minus random
    actions), reproduced. Below it on every seed on MidExplore, which with three seeds a side is the seed
    test's smallest p (1/20): significantly below at 0.05, not reproduced. Level with it but noisy on a
    third copy: neither test decides, inconclusive."""
    findings, study, _, _, zoo = made_up_study
    runs = tmp_path / "runs"
    shutil.copytree(study.runs[0].directory.parents[2], runs)
    for seed in SEEDS:
        _write_run(runs, "MidNav", "max_coverage:k4", seed, 3.0, 8_000)
        _write_run(runs, "MidExplore", "max_coverage:k4", seed, 2.0, 8_000)
    config = json.loads(zoo.read_text())
    config["agents"].append("max_coverage:k4")
    (tmp_path / "zoo.yaml").write_text(json.dumps(config))
    text = findings.report(findings.read_study(tmp_path / "zoo.yaml", runs), tmp_path / "out")
    row = "max-coverage k4 nearly matches or beats the best single feature | yes |"
    nav = next(line for line in text.splitlines() if line.startswith(f"| MidNav: {row}"))
    explore = next(line for line in text.splitlines() if line.startswith(f"| MidExplore: {row}"))
    assert "k4 - feature:class_object: +1.0" in nav and "(p k4 not worse by the margin 1.20" in nav
    assert nav.split("|")[-2].strip().startswith("reproduced so far (")
    assert "k4 - feature:depth_euclidean: -2.7" in explore and "p best > k4: 0.050)" in explore
    assert explore.split("|")[-2].strip().startswith("not reproduced so far (")
    for seed, mean in zip(SEEDS, (0.0, 2.0, 4.0), strict=True):  # MidNav's best is 2.0
        shutil.rmtree(runs / "MidNav" / "max_coverage-k4" / f"seed{seed}")
        _write_run(runs, "MidNav", "max_coverage:k4", seed, mean, 8_000)
    text = findings.report(findings.read_study(tmp_path / "zoo.yaml", runs), tmp_path / "out")
    nav = next(line for line in text.splitlines() if line.startswith(f"| MidNav: {row}"))
    assert nav.split("|")[-2].strip().startswith("inconclusive so far (")


def test_the_prior_controls_are_beaten_by_most_single_features_and_every_agent_has_its_effect_sizes(
        made_up_study, tmp_path):
    findings, study, _, _, zoo = made_up_study
    runs = tmp_path / "runs"
    shutil.copytree(study.runs[0].directory.parents[2], runs)
    for seed in SEEDS:  # random projection below every single feature on MidNav; pixels above all but one
        _write_run(runs, "MidNav", "random_projection", seed, -5.0, 20_000)
        _write_run(runs, "MidNav", "pixels", seed, 1.5, 20_000)
    config = json.loads(zoo.read_text())
    config["agents"] += ["random_projection", "pixels"]
    config["tasks"] = ["MidNav"]
    (tmp_path / "zoo.yaml").write_text(json.dumps(config))
    text = findings.report(findings.read_study(tmp_path / "zoo.yaml", runs), tmp_path / "out")
    assert ("| MidNav: single features better than random_projection (test, Q = 0.2) | most | 6 of 6 | "
            "reproduced") in text
    assert "| MidNav: single features better than pixels (test, Q = 0.2) | most | 1 of 6 | inconclusive" in text
    effects = text.split("Effect sizes:")[1].split("\n\n![")[0]
    assert "| agent | seeds | - scratch | - random_projection | - pixels |" in effects
    row = next(line for line in effects.splitlines() if line.startswith("| feature:class_object |"))
    estimate, interval = row.split("|")[3].split(" [")
    assert float(estimate) == pytest.approx(8.0, abs=0.3)
    low, high = map(float, interval.rstrip("] ").split(", "))
    assert low < float(estimate) < high


def test_a_verdict_needs_a_test_for_it():
    findings = _findings()
    assert findings.said(True) == "reproduced" and findings.said(True, True) == "reproduced"
    assert findings.said(False, True) == "not reproduced" and findings.said(False) == "inconclusive"
    low, high = findings.spearman_interval(0.9, 20)
    assert 0.7 < low < 0.8 and 0.95 < high < 0.97  # Fisher's z, variance 1.06 / 17
    assert findings.spearman_interval(1.0, 3) == (-1.0, 1.0)


def test_universality_is_high_when_every_building_ranks_alike(made_up_study, tmp_path):
    findings, study, *_ = made_up_study
    returns = findings.building_returns({a: s for a, s in study.agents("MidNav").items()
                                         if a.startswith("feature:")}, "MidNav")
    assert len(returns) == 6
    _, rho = findings.universality_section(study, tmp_path)
    assert rho["MidNav"]["rho"] > 0.9 and rho["MidExplore"]["rho"] > 0.9
    assert rho["MidNav"]["low"] > findings.RHO_FLOOR
    assert (tmp_path / "figures" / "universality.png").is_file()


def test_reference_entries_are_whole_agents_written_once(made_up_study, tmp_path):
    reference = _script("reference")
    _, study, _, _, zoo = made_up_study
    runs = study.runs[0].directory.parents[2]
    expected = reference.load_zoo(zoo)
    complete = reference.complete_agents(expected, runs)
    assert ("MidNav", "random_set:k2") not in complete and ("MidNav", "scratch") in complete
    merged = reference.merged_results(complete, runs)
    written = reference.write_results(merged, tmp_path)
    assert len(written) == 2 * 2 * 10  # two tasks, two splits, the ten whole agents
    merged_file = reference.load(tmp_path / "MidNav_feature-class_object_test.json")
    assert merged_file.seeds == [0, 1, 2] and merged_file.agent == "feature:class_object"
    assert reference.write_results(merged, tmp_path) == []  # nothing gained seeds
    stand_in = tmp_path / "MidNav_scratch_val.json"  # the same seeds, other episodes: a file from elsewhere
    reference.save(made_up_results("MidNav", "scratch", [0, 1, 2], -1.0, rng_seed=99), stand_in)
    assert reference.write_results(merged, tmp_path) == [stand_in]
    assert reference.load(stand_in).episodes == merged["MidNav", "scratch", "val"].episodes
    assert reference.top_features(merged, "MidExplore", expected) == [
        "feature:depth_euclidean", "feature:reshading", "feature:room_layout"]
    shipped = reference.policy_runs(complete, merged, expected)
    # every seed of scratch and blind, seed 0 of the top three
    assert [(c.agent, c.seed) for c in shipped if c.task == "MidExplore"] == [
        ("scratch", 0), ("scratch", 1), ("scratch", 2), ("blind", 0), ("blind", 1), ("blind", 2),
        ("feature:depth_euclidean", 0), ("feature:reshading", 0), ("feature:room_layout", 0)]
    notes = reference.export_policies(shipped, runs, tmp_path / "policies")
    assert len(notes) == 2 * (3 + 3 + 3) and all("has no model.zip" in n for n in notes)  # made-up runs


def test_the_top_three_get_their_extra_seeds_in_the_zoo_file_once(made_up_study, tmp_path):
    top_three = _script("top_three")
    _, study, _, _, _ = made_up_study
    runs = study.runs[0].directory.parents[2]
    zoo = tmp_path / "study.yaml"
    agents = ", ".join(f'"{a}"' for a in AGENTS)
    zoo.write_text("# the made-up study, with comments that must stay\nframes: 61440\ntasks:\n"
                   "  MidNav:\n    extra_seeds: {scratch: [3, 4]}   # scratch's extra seeds\n"
                   "  MidExplore:\n    ppo: {n_epochs: 4}\n    extra_seeds: {scratch: [3, 4]}\n"
                   f"agents: [{agents}]\nseeds: [0, 1, 2]\nrun: {{eval_every: 6144, final_split: both}}\n")
    before = len(top_three.load_zoo(zoo))
    due = top_three.chosen(zoo, runs)
    assert due == {"MidNav": [f"feature:{f}" for f in SEMANTIC], "MidExplore": [f"feature:{f}" for f in GEOMETRIC]}
    assert top_three.write(zoo, due) == 30
    text = zoo.read_text()
    assert "# scratch's extra seeds" in text and "ppo: {n_epochs: 4}" in text
    assert '    extra_seeds: {scratch: [3, 4], "feature:depth_euclidean": [5, 6, 7, 8, 9], "feature:reshading": ' \
           '[5, 6, 7, 8, 9], "feature:room_layout": [5, 6, 7, 8, 9]}\n' in text
    runs_now = top_three.load_zoo(zoo)
    assert len(runs_now) == before + 30
    assert {r.seed for r in runs_now if r.agent == "feature:class_object"} == {0, 1, 2, 5, 6, 7, 8, 9}
    assert top_three.chosen(zoo, runs) == {}  # chosen once: a second pass adds nothing
    with pytest.raises(ValueError, match="no '    extra_seeds"):
        top_three.with_extra_seeds("tasks:\n  MidNav: {}\n", {"MidNav": ["feature:normal"]})


@pytest.mark.slow
def test_the_top_three_are_chosen_once_and_their_extra_seeds_make_the_findings_final(made_up_study, tmp_path):
    """top_three.py gives MidNav's semantic and MidExplore's geometric top three seeds 5-9, which then
    land far worse on every split. The choice stands (the report's and the shipped policies' top three stay
    the chosen ones, though others now rank higher on val), and the best feature, rank reversal and
    universality are final once those seeds are in."""
    findings, study, _, _, _ = made_up_study
    top_three, reference = _script("top_three"), _script("reference")
    runs = tmp_path / "runs"
    shutil.copytree(study.runs[0].directory.parents[2], runs)
    zoo = tmp_path / "study.yaml"
    agents = ", ".join(f'"{a}"' for a in AGENTS)
    zoo.write_text("frames: 61440\ntasks:\n  MidNav:\n    extra_seeds: {}\n  MidExplore:\n    extra_seeds: {}\n"
                   f"agents: [{agents}]\nseeds: [0, 1, 2]\nrun: {{eval_every: 6144, final_split: both}}\n")
    due = top_three.chosen(zoo, runs)
    assert due == {"MidNav": [f"feature:{f}" for f in SEMANTIC], "MidExplore": [f"feature:{f}" for f in GEOMETRIC]}
    top_three.write(zoo, due)
    waiting = findings.report(findings.read_study(zoo, runs), tmp_path / "out")
    assert (f"| MidNav: {BEST} | class_object | feature:class_object (p better than the second on val: 0.050) | "
            "reproduced so far (18 of 33 runs) |") in waiting  # the chosen three's seeds 5-9: in the file, not landed
    for task, chosen, mean in (("MidNav", SEMANTIC, -20.0), ("MidExplore", GEOMETRIC, 0.0)):
        for feature in chosen:
            for seed in reference.EXTRA_SEEDS:
                _write_run(runs, task, f"feature:{feature}", seed, mean, 8_000)
    landed = findings.read_study(zoo, runs)
    assert findings.top_on_val(landed, "MidNav") == [f"feature:{f}" for f in SEMANTIC]
    expected = reference.load_zoo(zoo)
    merged = reference.merged_results(reference.complete_agents(expected, runs), runs)
    assert reference.top_features(merged, "MidNav", expected) == [f"feature:{f}" for f in SEMANTIC]
    text = findings.report(landed, tmp_path / "out")
    # class_object's five seeds: (3 x 2 + 2 x -20) / 5 = -6.8, below depth_euclidean's -1
    # worse on average, but with class_object's two kinds of seeds the seed test cannot tell: inconclusive
    assert (f"| MidNav: {BEST} | class_object | feature:depth_euclidean (the paper's best minus "
            "ours: -4.53 [-8.97, -0.04]) | inconclusive |") in text
    assert "Top three single features on val: MidNav feature:class_object, feature:segment_semantic, " \
           "feature:class_scene;" in text
    assert "So far:" not in text and "seeds 5-9 (15 runs" not in text
    assert "| MidNav: rho main vs other test buildings | 0.93 | " in text
    assert "rho main vs other test buildings | 0.93 | -" not in text
    rho_row = next(line for line in text.splitlines() if line.startswith("| MidNav: rho main vs other"))
    assert rho_row.endswith("| reproduced |")  # final: no "so far" once the extra seeds are in


def test_a_kind_of_machine_that_shifts_every_agent_s_return_is_found(made_up_study, tmp_path):
    """The made-up seeds differ by noise alone: no kind effect. Seed 2 (the AVX2 kind) one higher for
    every agent: found on that task."""
    findings, study, text, _, zoo = made_up_study
    assert "No kind effect at 0.05 on any task with runs on two kinds." in text
    residuals = findings.kind_residuals(study, "MidNav")
    assert len(residuals) == 3 and all(abs(np.mean(r)) < 0.2 for r in residuals.values())
    runs = tmp_path / "runs"
    shutil.copytree(study.runs[0].directory.parents[2], runs)
    for agent, (nav, _, scale) in AGENTS.items():
        if agent not in ("random_actions", "random_set:k2"):
            shutil.rmtree(runs / "MidNav" / agent.replace(":", "-") / "seed2")
            _write_run(runs, "MidNav", agent, 2, nav + 1.0, scale)
    _, facts = findings.kinds_section(findings.read_study(zoo, runs))
    assert facts["MidNav"] < 0.01 and facts["MidExplore"] > 0.05


def test_the_kind_test_holds_its_level_where_agents_have_two_seeds():
    """Residuals of an agent with two seeds are +-d/2: a pooled rank test rejects about three times too
    often there (a reviewer's simulation); shuffling the kinds within each agent holds 0.05."""
    findings = _findings()
    rng = np.random.default_rng(5)
    rejected = []
    for _ in range(150):
        by_agent = []
        for _ in range(30):
            a, b = rng.normal(0, 1, 2)
            by_agent.append([("AMX", (a - b) / 2), ("AVX2", (b - a) / 2)])
        rejected.append(findings.kind_effect_p(by_agent, permutations=199, seed=1) <= 0.05)
    assert np.mean(rejected) < 0.1
    shifted = [[("AMX", r + 0.5), ("AVX2", -r - 0.5)] for r in rng.normal(0, 0.3, 30)]
    assert findings.kind_effect_p(shifted, permutations=199) <= 0.01
