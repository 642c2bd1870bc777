"""`midbench compare` and `midbench plot` on results files of made-up agents with known effects."""

import dataclasses
import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from midbench import compare as cmp
from midbench.cli import main
from midbench.results import load, save

from scoring_helpers import made_up_results

SEEDS = range(5)


@pytest.fixture
def board_files(tmp_path):
    """MidNav and MidExplore val results: 'semantic' is best on MidNav, 'geometric' on MidExplore."""
    effects = {"MidNav": {"scratch": -6, "blind": -7, "semantic": -1, "geometric": -4, "same": -6},
               "MidExplore": {"scratch": 5, "blind": 3, "semantic": 6, "geometric": 12, "same": 5}}
    paths = []
    for task, agents in effects.items():
        for agent, mean in agents.items():
            paths.append(save(made_up_results(task, agent, SEEDS, mean), tmp_path / f"{task}_{agent}.json"))
    return paths


def test_known_effects_are_found_and_calibrated(board_files):
    board = cmp.collect([load(p) for p in board_files])
    nav = cmp.compare_task(board[("MidNav", "val")], "MidNav", "val")
    rows = {r.agent: r for r in nav.rows}
    assert rows["blind"].rr_blind == pytest.approx(1.0)
    assert rows["semantic"].significant and rows["geometric"].significant
    assert not rows["same"].significant and rows["scratch"].p_value is None
    assert rows["semantic"].rr_low <= rows["semantic"].rr_blind <= rows["semantic"].rr_high
    assert rows["semantic"].p_value == pytest.approx(1 / 252)  # all 5 seeds above all of scratch's
    assert nav.rows[0].agent == "semantic"  # sorted by RR_blind
    reversals = cmp.rank_reversals(board, "MidNav", "MidExplore", "val", exclude=("scratch", "blind"))
    pair = next(r for r in reversals if (r.agent_a, r.agent_b) == ("semantic", "geometric"))
    assert pair.significant
    aggregate = {a.agent: a for a in cmp.aggregate_iqm(board, "val")}
    assert aggregate["blind"].iqm == pytest.approx(1.0, abs=0.2) and aggregate["blind"].tasks == 2


def test_an_agents_interval_does_not_move_when_other_agents_come_or_go(board_files):
    """The leaderboard's case: someone else's submission must not change an entry's interval."""
    board = cmp.collect([load(p) for p in board_files])
    agents = board[("MidNav", "val")]

    def intervals(names):
        comparison = cmp.compare_task({n: agents[n] for n in names}, "MidNav", "val")
        return {r.agent: (r.rr_low, r.rr_high) for r in comparison.rows}

    everyone = intervals(agents)
    # "same" sorts after "geometric" and before "scratch": leaving out "geometric" shifts its index.
    assert intervals(["scratch", "blind", "same"])["same"] == everyone["same"]
    assert intervals(["scratch", "blind", "semantic"])["semantic"] == everyone["semantic"]
    aggregate = {a.agent: (a.low, a.high) for a in cmp.aggregate_iqm(board, "val")}
    fewer = {k: {n: v for n, v in agents_.items() if n != "geometric"} for k, agents_ in board.items()}
    assert {a.agent: (a.low, a.high) for a in cmp.aggregate_iqm(fewer, "val")}["same"] == aggregate["same"]
    other_seed = cmp.compare_task(agents, "MidNav", "val", seed=1)
    assert {r.agent: (r.rr_low, r.rr_high) for r in other_seed.rows}["same"] != everyone["same"]


def test_compare_cli_writes_table_csv_json_markdown(board_files, tmp_path):
    out = {k: tmp_path / f"out.{k}" for k in ("csv", "json", "md")}
    result = CliRunner().invoke(main, ["compare", *map(str, board_files), "--reversal", "MidNav,MidExplore",
                                       "--csv", str(out["csv"]), "--json", str(out["json"]),
                                       "--markdown", str(out["md"])])
    assert result.exit_code == 0, result.output
    assert "MidNav val: against scratch" in result.output and "RR_blind" in result.output
    assert "rank reversal semantic (MidNav) vs geometric (MidExplore)" in result.output
    assert "IQM of per-seed RR_blind" in result.output
    assert out["csv"].read_text().splitlines()[0].startswith("task,split,control,test,q,agent")
    document = json.loads(out["json"].read_text())
    assert {c["task"] for c in document["comparisons"]} == {"MidNav", "MidExplore"}
    assert "**semantic**" in out["md"].read_text()


def test_pooled_test_is_labelled_and_too_few_seeds_warned(tmp_path):
    paths = [save(made_up_results("MidPlan", a, seeds, m), tmp_path / f"{a}.json")
             for a, seeds, m in (("scratch", [0, 1], -10), ("blind", [0, 1], -12), ("one_seed", [0], -2))]
    result = CliRunner().invoke(main, ["compare", *map(str, paths), "--test", "pooled"])
    assert result.exit_code == 0, result.output
    assert "ignores that episodes of one seed are correlated" in result.output
    result = CliRunner().invoke(main, ["compare", *map(str, paths)])
    assert "one_seed (1 seeds) vs scratch (2 seeds): the smallest possible p is 0.333" in result.output
    assert "can never be significant" in result.output


def test_agents_whose_smallest_p_is_above_q_over_m_are_warned_in_one_line_and_can_still_be_significant(tmp_path):
    """3 seeds against 3: the seed test's smallest p is 1/20 = 0.05, above Q/m = 0.2/11, yet BH's step-up
    makes all ten better agents significant together, as the warning says."""
    agents = {"scratch": -10, "blind": -12, **{f"better{k}": -2 for k in range(10)}}
    paths = [save(made_up_results("MidNav", a, range(3), m), tmp_path / f"{a}.json") for a, m in agents.items()]
    board = cmp.collect([load(p) for p in paths])
    comparison = cmp.compare_task(board[("MidNav", "val")], "MidNav", "val")
    weak = [w for w in comparison.warnings if "Q/m" in w]
    assert len(weak) == 1 and weak[0].startswith("MidNav: 11 agents (better0, better1,")
    assert "the smallest possible p is 0.05 > Q/m = 0.0182" in weak[0]
    assert weak[0].endswith("significant only if many other agents are too")
    better = [r for r in comparison.rows if r.agent.startswith("better")]
    assert len(better) == 10 and all(r.significant and r.p_value == pytest.approx(0.05) for r in better)


def test_bad_comparisons_are_refused_with_the_reason(tmp_path, board_files):
    only = save(made_up_results("MidPlan", "semantic", [0, 1], -3), tmp_path / "semantic.json")
    result = CliRunner().invoke(main, ["compare", str(only)])
    assert result.exit_code == 1 and "the control agent 'scratch' has no results" in result.output
    twice = save(made_up_results("MidNav", "semantic", [4], -1), tmp_path / "again.json")
    result = CliRunner().invoke(main, ["compare", *map(str, board_files), str(twice)])
    assert result.exit_code == 1 and "has seed 4 twice" in result.output
    # seed 4 of 'semantic' again under the name seed 5, in a file of its own: one sample, not two
    semantic = load(next(p for p in board_files if p.name == "MidNav_semantic.json"))
    again = [{**e, "seed": 5} for e in semantic.episodes if e["seed"] == 4]
    copy = save(dataclasses.replace(semantic, episodes=again, seeds=[5]), tmp_path / "copy.json")
    result = CliRunner().invoke(main, ["compare", *map(str, board_files), str(copy)])
    assert result.exit_code == 1 and "seeds 4 and 5 of semantic have the same episodes" in result.output
    result = CliRunner().invoke(main, ["compare"])
    assert result.exit_code == 2 and "at least one results file" in result.output
    result = CliRunner().invoke(main, ["compare", *map(str, board_files), "--seed", "-1"])
    assert result.exit_code == 2 and "'--seed': -1 is not in the range x>=0" in result.output


def test_markdown_escapes_submitted_names(tmp_path):
    paths = [save(made_up_results("MidNav", a, [0, 1], m), tmp_path / f"{k}.json")
             for k, (a, m) in enumerate((("scratch", -6), ("blind", -7), ("<script>x|y</script>", -2)))]
    board = cmp.collect([load(p) for p in paths])
    markdown = cmp.to_markdown([cmp.compare_task(board[("MidNav", "val")], "MidNav", "val")])
    assert "<script>" not in markdown and "&lt;script>x\\|y&lt;/script>" in markdown
    assert "&gt;" not in markdown


def _is_png(path):
    return path.is_file() and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 2000


def test_pictures(board_files, tmp_path):
    runner = CliRunner()
    nav = [str(p) for p in board_files if "MidNav" in p.name]
    result = runner.invoke(main, ["plot", "bars", *nav, "--out", str(tmp_path / "bars.png")])
    assert result.exit_code == 0, result.output
    assert _is_png(tmp_path / "bars.png")
    result = runner.invoke(main, ["plot", "ranks", *map(str, board_files), "--split", "val",
                                  "--out", str(tmp_path / "ranks.png")])
    assert result.exit_code == 0, result.output
    assert _is_png(tmp_path / "ranks.png")
    for k, agent in enumerate(("scratch", "scratch", "normal")):
        run = tmp_path / f"run{k}"
        run.mkdir()
        (run / "config.json").write_text(json.dumps({"agent": agent, "task": "MidNav", "seed": k}))
        (run / "curves.csv").write_text("frames,split,mean_return\n" + "".join(
            f"{f},{s},{-5 + f / 1000 + (s == 'train')}\n" for f in (0, 1000, 2000) for s in ("train", "test")))
    result = runner.invoke(main, ["plot", "curves", *(str(tmp_path / f"run{k}") for k in range(3)),
                                  "--out", str(tmp_path / "curves.png")])
    assert result.exit_code == 0, result.output
    assert _is_png(tmp_path / "curves.png")
    result = runner.invoke(main, ["plot", "curves", str(tmp_path), "--out", str(tmp_path / "x.png")])
    assert result.exit_code == 1 and "is not a run directory" in result.output
    examples = Path(__file__).resolve().parent.parent / "examples"
    result = runner.invoke(main, ["plot", "trajectories", str(examples / "scripted_agent.py"), "--task", "MidPlan",
                                  "--split", "val", "--episodes", "2", "--out", str(tmp_path / "paths.png")])
    assert result.exit_code == 0, result.output
    assert _is_png(tmp_path / "paths.png")


def test_partial_rows_are_marked_and_ranked_after_complete_ones(tmp_path):
    full = [made_up_results("MidNav", a, [0, 1], m) for a, m in (("scratch", -6), ("blind", -7))]
    partial = made_up_results("MidNav", "lucky", [0, 1], 5)
    kept = {e["episode_id"] for e in partial.episodes[:15]}
    partial.episodes = [e for e in partial.episodes if e["episode_id"] in kept]
    paths = [save(r, tmp_path / f"{r.agent}.json") for r in full + [partial]]
    result = CliRunner().invoke(main, ["compare", *map(str, paths), "--markdown", str(tmp_path / "t.md")])
    assert result.exit_code == 1 and "--allow-partial" in result.output
    comparison = cmp.compare_task(cmp.collect([load(p, allow_partial=True) for p in paths])[("MidNav", "val")],
                                  "MidNav", "val")
    assert [r.agent for r in comparison.rows][-1] == "lucky"  # the best return, but partial: last
    row = comparison.rows[-1]
    assert row.partial and "partial: 15 of 120 episodes" in row.note
    assert not any(r.partial for r in comparison.rows[:-1])
    assert "partial: 15 of 120 episodes" in cmp.table(comparison) and "partial" in cmp.to_markdown([comparison])
    result = CliRunner().invoke(main, ["plot", "bars", *map(str, paths), "--allow-partial", "--out",
                                       str(tmp_path / "bars.png")])
    assert result.exit_code == 0, result.output and _is_png(tmp_path / "bars.png")
