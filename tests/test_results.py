"""The results schema round-trips and refuses tampered, foreign, incomplete and malformed files."""

import dataclasses
import json

import orjson
import pytest
from click.testing import CliRunner

from midbench.cli import main
from midbench.results import Results, ResultsError, checksum, expected_episodes, load, merge, parse, save, valid_agent_name

from scoring_helpers import made_up_results


@pytest.fixture
def saved(tmp_path):
    return save(made_up_results("MidPlan", "agent_a", [0, 1], mean=-5.0), tmp_path / "a.json")


def _rewrite(path, change):
    document = json.loads(path.read_text())
    change(document)
    document["checksum"] = checksum(document)
    path.write_bytes(orjson.dumps(document))
    return path


def test_round_trip(saved):
    results = load(saved)
    original = made_up_results("MidPlan", "agent_a", [0, 1], mean=-5.0)
    assert results.episodes == original.episodes and results.seeds == [0, 1] and results.agent == "agent_a"
    assert results.values("return")[1].shape == (len(expected_episodes("MidPlan", "val")),)
    assert not list(saved.parent.glob(".*partial"))  # the temporary file is gone


def test_tampered_file_fails_its_checksum(saved):
    document = json.loads(saved.read_text())
    document["episodes"][3]["return"] += 1.0
    saved.write_text(json.dumps(document))
    with pytest.raises(ResultsError, match="fails its checksum"):
        load(saved)
    saved.write_text(saved.read_text()[:-200])
    with pytest.raises(ResultsError, match="not JSON"):
        load(saved)


@pytest.mark.parametrize("change, message", [
    (lambda d: d.update(benchmark_version="1.0"), "benchmark version 1.0; this MidBench is version 2.1"),
    (lambda d: d.update(benchmark_version="2.0"), "benchmark version 2.0; this MidBench is version 2.1"),
    (lambda d: d.update(split_hash="0" * 64), "another MidPlan val split"),
    (lambda d: d.update(split="train"), "split 'train' is not allowed"),
    (lambda d: d.update(schema="other/2"), "schema 'other/2'"),
    (lambda d: d.update(task="MidFly"), "task 'MidFly'"),
    (lambda d: d["episodes"].pop(), "seed 1 lacks 1 of the 120 frozen val episodes"),
    (lambda d: d["episodes"].append(dict(d["episodes"][0])), "appears twice for seed 0"),
    (lambda d: d.update(seeds=[0, 0]), "duplicate seeds"),
    (lambda d: d["episodes"][0].update(seed=7), "seed 7, not one of the file's seeds"),
    (lambda d: d["episodes"][0].update(episode_id="made-up"), "is not a frozen val episode"),
    (lambda d: d["episodes"][0].update({"return": "high"}), "return must be float, not str"),
    (lambda d: d["episodes"][0].update(success=1), "success must be bool or null, not int"),
    (lambda d: d["episodes"][0].update(extra=1), "fields this schema does not know"),
    (lambda d: d["episodes"][0].pop("length"), "lacks the fields"),
    (lambda d: d.update(agent="x" * 200), "agent name must be 1 to 80"),
    (lambda d: d.update(agent="\u0455cratch"), "letters from one script"),  # a Cyrillic s in "scratch"
    (lambda d: d.update(agent="\uff53cratch"), "in NFKC form"),  # a fullwidth s
    (lambda d: d.update(agent="\u0455\u0441\u0433\u0430\u0442\u0441\u04bb"), "look-alike of a control's name"),  # all Cyrillic
    (lambda d: d.update(agent="Bl1nd"), "look-alike of a control's name"),
])
def test_inconsistent_files_are_refused_with_the_reason(saved, change, message):
    with pytest.raises(ResultsError, match=message):
        load(_rewrite(saved, change))


def _first(document, **changes):
    document["episodes"][0].update(changes)


@pytest.mark.parametrize("change, message", [
    (lambda d: _first(d, length=0), r"length 0 is outside 1 to 400 \(MidPlan's step limit\)"),
    (lambda d: _first(d, length=401), r"length 401 is outside 1 to 400"),
    (lambda d: _first(d, collisions=-1), r"collisions -1 is outside 0 to the episode's length"),
    (lambda d: _first(d, spl=1.5, success=True), r"spl 1.5 is outside \[0, 1\]"),
    (lambda d: _first(d, success=None), r"gives \['spl'\]; MidPlan episodes give exactly success, spl"),
    (lambda d: _first(d, coverage_m2=3.0), r"MidPlan episodes give exactly success, spl \(the others null\)"),
    (lambda d: _first(d, success=False, spl=0.5), r"spl 0.5 without success"),
    (lambda d: _first(d, **{"return": 1e308}), r"return 1e\+308 is outside what .* steps .*allow on MidPlan"),
    (lambda d: _first(d, **{"return": 25.0, "success": False, "spl": 0.0, "length": 10, "collisions": 0}),
     r"return 25.0 is outside what 10 steps allow on MidPlan: \[-3, 0.5\]"),
    (lambda d: d.update(seeds=[-1, 0, 1]), r"seeds must be a non-empty list of integers of at least 0"),
    (lambda d: d.update(created="x" * 100_000), r"created is 100000 characters; at most 64"),
])
def test_numbers_the_task_cannot_produce_are_refused(saved, change, message):
    with pytest.raises(ResultsError, match=message):
        load(_rewrite(saved, change))


def test_explore_episodes_give_coverage_only(tmp_path):
    results = made_up_results("MidExplore", "agent_a", [0], mean=3.0)
    assert load(save(results, tmp_path / "e.json")).episodes[0]["coverage_m2"] >= 0
    with pytest.raises(ResultsError, match=r"MidExplore episodes give exactly coverage_m2"):
        load(_rewrite(save(results, tmp_path / "s.json"), lambda d: _first(d, success=True)))
    with pytest.raises(ResultsError, match=r"coverage_m2 -1.0 is negative"):
        load(_rewrite(save(results, tmp_path / "c.json"), lambda d: _first(d, coverage_m2=-1.0)))


def test_the_seed_checks_are_linear_in_the_number_of_seeds(saved):
    import time

    document = json.loads(saved.read_text())
    document["seeds"] = list(range(40_000)) + [7]
    document["checksum"] = checksum(document)
    start = time.perf_counter()
    with pytest.raises(ResultsError, match=r"duplicate seeds \[7\]"):
        parse(orjson.dumps(document))
    assert time.perf_counter() - start < 5  # the quadratic check took 24 s on the server


def test_nan_and_infinities_are_refused(saved):
    text = saved.read_text()
    first_return = json.loads(text)["episodes"][0]["return"]
    for bad in ("NaN", "Infinity", "1e999"):
        with pytest.raises(ResultsError, match="finite numbers"):
            parse(text.replace(repr(first_return), bad, 1))


def test_partial_results_load_only_when_allowed(saved):
    path = _rewrite(saved, lambda d: d.update(episodes=d["episodes"][:10]))
    with pytest.raises(ResultsError, match=r"lacks .* \(first missing: [a-z]+_val_\d\d/\d+\); to look at partial "
                                           r"results anyway, pass --allow-partial"):
        load(path)
    assert len(load(path, allow_partial=True).episodes) == 10


def test_saving_refuses_results_that_would_not_load(tmp_path):
    results = made_up_results("MidNav", "agent_b", [0], mean=-1.0)
    results.episodes[0]["return"] = float("nan")
    with pytest.raises(ResultsError):
        save(results, tmp_path / "b.json")
    assert not list(tmp_path.iterdir())


def test_one_agents_per_seed_files_merge_into_one_and_mismatches_are_refused(tmp_path):
    whole = made_up_results("MidNav", "feature:normal", [0, 1, 2], -5.0)
    per_seed = []
    for seed in (2, 0, 1):  # any order: the merged file is in seed order
        part = [e for e in whole.episodes if e["seed"] == seed]
        per_seed.append(save(Results("MidNav", "val", "feature:normal", part, [seed]), tmp_path / f"s{seed}.json"))
    out = tmp_path / "merged" / "normal.json"
    merged = CliRunner().invoke(main, ["merge-results", *map(str, per_seed), "--out", str(out)])
    assert merged.exit_code == 0 and "seeds [0, 1, 2]" in merged.output
    assert load(out).episodes == whole.episodes and load(out).seeds == [0, 1, 2]
    other = save(made_up_results("MidNav", "scratch", [3], -6.0), tmp_path / "scratch.json")
    refusals = {"different agents (feature:normal, scratch)": [per_seed[0], other],
                "seed(s) 2 of feature:normal are in more than one file": [per_seed[0], per_seed[0]],
                "is one of the files being merged": [per_seed[0], per_seed[1], "--out", per_seed[1]]}
    for message, arguments in refusals.items():
        refused = CliRunner().invoke(main, ["merge-results", *map(str, arguments)])
        assert refused.exit_code == 1 and message in refused.output, refused.output
    assert load(per_seed[1]).seeds == [0]  # the refused --out was left as it was
    seed0 = load(per_seed[1])
    copy = dataclasses.replace(seed0, episodes=[{**e, "seed": 3} for e in seed0.episodes], seeds=[3])
    with pytest.raises(ResultsError, match="seeds 0 and 3 of feature:normal have the same episodes"):
        merge([seed0, copy])  # seed 0's episodes again, named seed 3: one sample, not two


def test_partial_per_seed_files_merge_into_a_partial_file_only_when_asked(tmp_path, monkeypatch):
    """A `--quick` sweep's runs score a few episodes: merge-results refuses them, says how, and with
    --allow-partial writes results/<agent>_<task>_<split>_partial.json (never the complete name)."""
    whole = made_up_results("MidNav", "feature:normal", [0, 1], -5.0)
    per_seed = [save(Results("MidNav", "val", "feature:normal", [e for e in whole.episodes if e["seed"] == seed][:3],
                             [seed]), tmp_path / f"s{seed}.json") for seed in (0, 1)]
    monkeypatch.chdir(tmp_path)
    refused = CliRunner().invoke(main, ["merge-results", *map(str, per_seed)])
    assert refused.exit_code == 1 and "pass --allow-partial to compare, plot bars or merge-results" in refused.output
    merged = CliRunner().invoke(main, ["merge-results", *map(str, per_seed), "--allow-partial"])
    assert merged.exit_code == 0 and "(partial: not for a board)" in merged.output, merged.output
    out = tmp_path / "results" / "feature_normal_MidNav_val_partial.json"
    assert load(out, allow_partial=True).seeds == [0, 1] and len(load(out, allow_partial=True).episodes) == 6
    with pytest.raises(ResultsError, match="lacks"):
        load(out)


def test_skeletons_match_look_alikes_and_only_them():
    from midbench.names import skeleton

    same = [("scratch", "\u0455\u0441\u0433\u0430\u0442\u0441\u04bb"), ("alice", "ALICE"), ("bobl", "bob1"), ("bIind", "blind"),
            ("rn", "m"), ("a_b", "a-b"), ("pixels", "\u0440i\u0445\u0435ls")]
    assert all(skeleton(a) == skeleton(b) for a, b in same)
    assert len({skeleton(n) for n in ("scratch", "blind", "pixels", "random_actions", "random_projection", "alice")}) == 6
    assert valid_agent_name("scratch") and valid_agent_name("feature:normal") and valid_agent_name("\u0441\u0435\u0442\u044c")
