"""The reference study's findings (issue 12): ``benchmarks/study/README.md`` and its pictures, from
the study's runs, by one command.

    python3 benchmarks/study/findings.py [--runs benchmarks/study/runs] [--zoo benchmarks/study/study.yaml]
                                         [--out benchmarks/study]

It reads every finished run of the zoo file (config, curves, compute, and the results on the complete
test split and on val), so it can be run while the study goes on: the runs still missing are listed
first, and a finding whose runs have not landed says so instead of giving a number. Sections:

- **H1, sample efficiency**: frames each agent needs for its test curve (the main test building's
  first episodes at every curve point, ``eval_every`` frames apart) to reach 90 % of the way from
  scratch's untrained level to scratch's best (the paper's measure, "90 % of scratch's best", made
  well defined for negative returns); per seed, against scratch's seeds with the exact seed rank
  test, BH at Q = 0.2. Where scratch's mean test curve rises no more than twice its standard error
  across seeds, scratch does not learn that building within the run, and no agent is called faster
  (there is no level to reach).
- **H2, generalization**: ``midbench compare --control scratch --calibrate blind --q 0.2`` on the
  complete test split; the gap between the train buildings' return and the test split's.
- **H3, no universal feature**: rank reversals between MidNav and MidExplore among each task's top
  three single features (chosen on val, once: top_three.py's choice, which then gets seeds 5-9;
  tested on test; the paper chose and tested on test), and the rank-vs-rank scatter.
- **Max-coverage**: k = 2, 3, 4 against the best single feature (chosen on val), random sets of
  the same size and scratch.
- **Universality across buildings**: Spearman's rho between the features' returns on the main test
  building and on the other nine.
- **The paper side by side**, and **compute spent**.

Every test is one-sided on seed means (:func:`midbench.scoring.seed_rank_test`), the study's unit of
replication; a family of tests is Benjamini-Hochberg-adjusted at Q = 0.2, as ``midbench compare``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy import stats

from midbench import compare as cmp
from midbench import plots
from midbench.baselines.config import RunConfig, run_directory
from midbench.baselines.sweep import is_finished, load_zoo
from midbench.envs import splits
from midbench.envs.tasks import TASKS
from midbench.results import ResultsError, load, refuse_identical_seeds
from midbench.scoring import (
    benjamini_hochberg,
    min_seed_test_p,
    non_inferiority_p,
    seed_bootstrap_difference,
    seed_rank_test,
    tost_p,
)

sys.path.insert(0, str(Path(__file__).parent))  # the study's sibling scripts
from budget import (  # noqa: E402
    BUDGET_CORE_HOURS,
    MEASURED,
    SPENT,
    SWEEPS,
    clock_summary,
    expected_cost,
    machine_kind,
    read_sweeps,
    run_seconds,
    spent_seconds,
    task_costs,
)
from reference import EXTRA_SEEDS, TOP, chosen_top, runs_to_add, seed_list  # noqa: E402

HERE = Path(__file__).parent
Q = 0.2  # the paper's FDR level
ALPHA = 0.05  # the level of the paper's single tests (rank reversal): p <= ALPHA is significant
H1_FRACTION = 0.9
# study-2.1's verdicts (PROTOCOL.md, "What the findings may say"): "reproduced" needs a positive test, or an
# equivalence or non-inferiority test against this margin: a tenth of the distance between random actions'
# mean test return and the best agent's on that task, in return units.
MARGIN_FRACTION = 0.1
RHO_FLOOR = 0.5  # universality is reproduced when Spearman's rho's 95 % interval lies above this
PRIOR_CONTROLS = ("random_projection", "pixels")  # controls for claims about mid-level priors
NAV, EXPLORE = "MidNav", "MidExplore"
# What the paper reports (its main text and supplement), for the side-by-side table.
PAPER = {
    "significant": {"MidNav": (17, 22), "MidExplore": (4, 22), "MidPlan": (19, 22)},  # (better, compared)
    "best": {"MidNav": "class_object", "MidExplore": "depth_euclidean"},
    "rho": {"MidNav": 0.93, "MidExplore": 0.85},
}


# --- the runs -------------------------------------------------------------------------------------
@dataclass
class Run:
    config: RunConfig
    directory: Path
    curves: dict[str, tuple[np.ndarray, np.ndarray]]
    seconds: dict[str, float]
    features: tuple[str, ...]
    machine: str  # the kind of machine it trained on (machine_kind)


@dataclass
class Study:
    expected: list[RunConfig]
    runs: list[Run]
    board: cmp.Board  # (task, split) -> agent -> seed -> episodes
    directory: Path  # the runs (<task>/<agent>/seed<k>); beside them the sweep's clock (sweeps.csv, run.sh)
    # (task, agent) -> why its runs count in no finding (two seeds with the same episodes: held_out)
    held_out: dict[tuple[str, str], str] = field(default_factory=dict)
    held_runs: list[Run] = field(default_factory=list)

    def tasks(self) -> list[str]:
        return list(dict.fromkeys(c.task for c in self.expected))

    def agents(self, task: str, split: str = "test") -> dict[str, dict[int, list[dict]]]:
        return self.board.get((task, split), {})

    def runs_of(self, task: str, agent: str) -> list[Run]:
        return [r for r in self.runs if r.config.task == task and r.config.agent == agent]

    def landed(self, task: str) -> set[tuple[str, int]]:
        return {(r.config.agent, r.config.seed) for r in self.runs + self.held_runs if r.config.task == task}

    def pending(self, task: str) -> int:
        """Runs top_three.py will add to the zoo file (the top three single features' extra seeds), until it has."""
        return runs_to_add(self.expected, task)

    def expected_runs(self) -> int:
        """Every run the study will have: the zoo file's and those top_three.py will add."""
        return len(self.expected) + sum(map(self.pending, self.tasks()))

    def finished(self, task: str, which=lambda agent: True) -> tuple[int, int]:
        """(finished, expected) runs of ``task``, of the agents ``which`` accepts (every single feature
        among them: the runs top_three.py will add count as expected)."""
        expected = [c for c in self.expected if c.task == task and which(c.agent)]
        done = self.landed(task)
        return sum((c.agent, c.seed) in done for c in expected), len(expected) + self.pending(task)

    def features_complete(self, task: str) -> bool:
        """Whether every single feature's run of ``task`` has landed, the top three's extra seeds
        aside: what "best", "top three" and "universal" need before they mean anything (and the
        findings on them stay "so far" until the extra seeds land)."""
        chosen, done = set(chosen_top(self.expected, task)), self.landed(task)
        first = [c for c in self.expected if c.task == task and is_single_feature(c.agent)
                 and not (c.agent in chosen and c.seed in EXTRA_SEEDS)]
        return bool(first) and all((c.agent, c.seed) in done for c in first)


def read_study(zoo: Path, runs: Path) -> Study:
    expected = load_zoo(zoo)
    found, results = [], []
    for config in expected:
        if not is_finished(config, runs):
            continue
        directory = run_directory(runs, config.task, config.agent, config.seed, config.variant)
        # random_actions trains nothing: no curves
        recorded, curves = (plots.read_curves(directory) if (directory / "curves.csv").is_file()
                            else (json.loads((directory / "config.json").read_text()), {}))
        seconds = json.loads((directory / "compute.json").read_text())["wall_seconds"]
        found.append(Run(config, directory, curves, seconds, tuple(recorded.get("features") or ()),
                         machine_kind(recorded)))
        results += [load(directory / f"results_{split}.json") for split in config.final_splits]
    board = cmp.group(results)
    held_out = hold_out_alike_seeds(board)
    held = [(r.config.task, r.config.agent) in held_out for r in found]
    return Study(expected, [r for r, h in zip(found, held) if not h], board, runs, held_out,
                 [r for r, h in zip(found, held) if h])


def hold_out_alike_seeds(board: cmp.Board) -> dict[tuple[str, str], str]:
    """Take out of ``board`` each agent two of whose seeds have the same episodes on a split (one
    sample, or two runs that play alike: a shared seed, policies collapsed onto one action), on
    every split of its task; returns (task, agent) -> the reason. It counts in no finding, and the
    status says so, until someone finds out why."""
    held = {}
    for (task, split), agents in board.items():
        for agent, seeds in agents.items():
            try:
                refuse_identical_seeds(agent, seeds)
            except ResultsError as error:
                held.setdefault((task, agent), f"{split}: {error}")
    for (task, _), agents in board.items():
        for held_task, agent in held:
            if held_task == task:
                agents.pop(agent, None)
    return held


def mean_return(study: Study, task: str, split: str, agent: str) -> float:
    """The mean over seeds of each seed's mean return."""
    return float(cmp.seed_means(study.agents(task, split)[agent]).mean())


def margin(study: Study, task: str) -> float | None:
    """The task's equivalence margin (:data:`MARGIN_FRACTION`), or None before random actions and
    another agent have finished."""
    agents = study.agents(task)
    if "random_actions" not in agents or len(agents) < 2:
        return None
    best = max(mean_return(study, task, "test", agent) for agent in agents)
    return MARGIN_FRACTION * (best - mean_return(study, task, "test", "random_actions")) or None


def difference(study: Study, task: str, agent: str, other: str) -> str:
    """``agent``'s mean test return minus ``other``'s, with its 95 % seed-bootstrap interval."""
    agents = study.agents(task)
    x, y = cmp.seed_means(agents[agent]), cmp.seed_means(agents[other])
    found = seed_bootstrap_difference(x, y, seed=cmp.bootstrap_seed(0, f"{task}/{agent}/{other}"))
    if min(len(x), len(y)) < 2:
        return f"{found.estimate:+.2f} (one seed: no interval)"
    return f"{found.estimate:+.2f} [{found.low:+.2f}, {found.high:+.2f}]"


def is_single_feature(agent: str) -> bool:
    return agent.startswith("feature:")


PAPER_CONTROLS = ("blind", "pixels", "random_projection")  # the paper's tables: its features and these


def in_papers_tables(agent: str) -> bool:
    return is_single_feature(agent) or agent in PAPER_CONTROLS


def single_features(agents) -> list[str]:
    return sorted(a for a in agents if is_single_feature(a))


def top_on_val(study: Study, task: str, count: int = TOP) -> list[str]:
    """The ``count`` single features with the highest mean val return (chosen on val, never on test),
    among top_three.py's choice once it has made it (the choice is made once), else among all."""
    val = study.agents(task, "val")
    candidates = chosen_top(study.expected, task) or single_features(val)
    return cmp.ranked({a: val[a] for a in candidates if a in val})[:count]


def _fmt(value, digits: int = 2) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    if isinstance(value, float) and math.isinf(value):
        return "never"
    return f"{value:.{digits}f}" if isinstance(value, float) else str(value)


def _p(value: float) -> str:
    return f"{value:.3f}"


# --- status ---------------------------------------------------------------------------------------
def status(study: Study) -> list[str]:
    lines = ["## Status", "", "| task | runs finished | of | still to run |", "|---|---:|---:|---|"]
    extra = seed_list(EXTRA_SEEDS)
    for task in study.tasks():
        done, seeds = study.landed(task), {}
        for c in study.expected:
            if c.task == task:
                seeds.setdefault(c.agent, []).append(c.seed)
        partly = [f"{a} ({', '.join(str(s) for s in ss if (a, s) not in done)})" for a, ss in seeds.items()
                  if any((a, s) in done for s in ss) and not all((a, s) in done for s in ss)]
        untouched = [a for a, ss in seeds.items() if not any((a, s) in done for s in ss)]
        if len(untouched) == len(seeds):
            untouched = [f"not started ({len(seeds)} agents)"]
        elif untouched:
            untouched = [f"{len(untouched)} agent{'s' * (len(untouched) > 1)} not started: {', '.join(untouched)}"]
        later = [f"the top three single features' seeds {extra} ({study.pending(task)} runs: top_three.py adds them "
                 "once every single feature has finished)"] if study.pending(task) else []
        todo = "; ".join(partly + untouched + later) or "nothing"
        lines.append(f"| {task} | {len(done)} | {study.finished(task)[1]} | {cmp._markdown_escape(todo)} |")
    lines.append("")
    for (task, agent), why in sorted(study.held_out.items()):
        lines += [f"**Held out of every finding: {cmp._markdown_escape(agent)} on {task}** "
                  f"({cmp._markdown_escape(why)})", ""]
    return lines


# --- H1: sample efficiency ------------------------------------------------------------------------
def frames_to_reach(frames: np.ndarray, returns: np.ndarray, level: float) -> float:
    """The first curve point's frames at which the return is at least ``level``; inf if none is."""
    reached = np.nonzero(np.asarray(returns) >= level)[0]
    return float(np.asarray(frames)[reached[0]]) if len(reached) else math.inf


@dataclass
class Level:
    """Scratch's test curve for H1: the level agents must reach, from its untrained start to its best."""
    level: float
    start: float
    best: float
    noise: float  # twice the median standard error of scratch's mean curve across its seeds

    @property
    def informative(self) -> bool:
        """Whether scratch's curve rises above its own noise (else it does not learn the test
        building within the run, and frames to a level between start and best mean nothing)."""
        return self.best - self.start > self.noise


def h1_level(scratch_curves: list[tuple[np.ndarray, np.ndarray]]) -> Level:
    """``H1_FRACTION`` of the way from scratch's mean test curve at its first point (the untrained
    policy) to that curve's best point."""
    frames, per_seed = plots.aligned_curves(scratch_curves)
    mean = per_seed.mean(axis=0)
    start, best = float(mean[0]), float(mean.max())
    error = per_seed.std(axis=0, ddof=1) / math.sqrt(len(per_seed)) if len(per_seed) > 1 else np.zeros(len(frames))
    return Level(start + H1_FRACTION * (best - start), start, best, 2 * float(np.median(error)))


@dataclass
class Speed:
    agent: str
    frames: list[float]  # per seed, to the level (inf: never within the run)
    p_value: float  # one-sided: fewer frames than scratch
    q_value: float = 1.0
    significant: bool = False


def sample_efficiency(study: Study, task: str) -> tuple[Level, list[Speed]] | None:
    """Scratch's level, and each trained agent's frames to it with its test against scratch (BH
    over the agents); None without scratch's runs."""
    scratch = study.runs_of(task, "scratch")
    if not scratch:
        return None
    level = h1_level([r.curves["test"] for r in scratch])
    agents = dict.fromkeys(r.config.agent for r in study.runs if r.config.task == task and "test" in r.curves)
    needed = {a: [frames_to_reach(*r.curves["test"], level.level) for r in study.runs_of(task, a)] for a in agents}
    speeds = [Speed(a, f, seed_rank_test(-np.array(f), -np.array(needed["scratch"])))
              for a, f in needed.items() if a != "scratch"]
    adjusted, rejected = benjamini_hochberg([s.p_value for s in speeds], Q)
    for speed, q_value, significant in zip(speeds, adjusted, rejected, strict=True):
        speed.q_value, speed.significant = float(q_value), bool(significant)
    speeds.append(Speed("scratch", needed["scratch"], math.nan, math.nan))
    return level, sorted(speeds, key=lambda s: (np.median(s.frames), s.agent))


def curve_points(study: Study) -> str:
    """What the zoo file's test curves are, e.g. "32 episodes every 10,240 frames" (each shape its runs have)."""
    shapes = sorted({(c.eval_episodes, c.eval_every) for c in study.expected})
    return "; ".join(f"{episodes} episodes every {every:,} frames" for episodes, every in shapes)


def h1_section(study: Study, out: Path) -> tuple[list[str], dict]:
    lines = ["## H1: sample efficiency", "",
             f"Frames each agent's test curve (the main test building's first {curve_points(study)}) "
             f"needs to reach {H1_FRACTION:.0%} of the way from scratch's untrained level to scratch's best "
             "(mean over scratch's seeds); per seed, \"never\" if not within the run. p: one-sided seed rank "
             f"test that the agent needs fewer frames than scratch; BH at Q = {Q:g} over the agents. "
             "The test curve has few episodes a point, so a single point can cross the level by luck.", ""]
    facts = {}
    for task in study.tasks():
        found = sample_efficiency(study, task)
        if found is None:
            lines += [f"### {task}", "", "Not yet: no finished scratch run.", ""]
            continue
        level, speeds = found
        faster = [s.agent for s in speeds if s.significant]
        if len(speeds) > 1:
            facts[task] = {"faster": len(faster), "tested": len(speeds) - 1, "finished": study.finished(task),
                           "informative": level.informative}
        picture = _h1_curves(study, task, level.level, out / "figures" / f"h1_{task}.png")
        verdict = (f"Faster than scratch at Q = {Q:g}: {len(faster)} of {len(speeds) - 1} "
                   f"({', '.join(faster) or 'none'})." if level.informative else
                   f"**Scratch's test curve does not rise above its noise** (a rise of {level.best - level.start:.2f}, "
                   f"twice its standard error across seeds being {level.noise:.2f}): it does not learn this "
                   "building within the run, so the frames to a level between its start and its best say nothing, "
                   "and no agent is called faster. The table is shown as measured.")
        lines += [f"### {task}", "", f"Scratch: {level.start:.2f} untrained, best {level.best:.2f}; the level: "
                  f"**{level.level:.2f}**. {verdict}", "", f"![{task} test curves]({picture.relative_to(out)})", "",
                  "| agent | seeds | median frames | per seed | p | q |", "|---|---:|---:|---|---:|---:|"]
        for s in speeds:
            name = f"**{s.agent}**" if s.significant else s.agent
            lines.append(f"| {cmp._markdown_escape(name)} | {len(s.frames)} | {_fmt(float(np.median(s.frames)), 0)} | "
                         f"{', '.join(_fmt(f, 0) for f in s.frames)} | {_fmt(s.p_value, 3)} | {_fmt(s.q_value, 3)} |")
        lines.append("")
    return lines, facts


def _h1_curves(study: Study, task: str, level: float, path: Path) -> Path:
    shown = ["scratch", "blind", *top_on_val(study, task), "max_coverage:k4"]
    run_dirs = [r.directory for a in shown for r in study.runs_of(task, a)]
    path.parent.mkdir(parents=True, exist_ok=True)
    return plots.learning_curves(run_dirs, path, splits=("test",), levels={f"H1 level ({level:.2f})": level})


# --- H2: generalization ---------------------------------------------------------------------------
def h2_section(study: Study, out: Path) -> tuple[list[str], dict]:
    lines = ["## H2: generalization", "",
             f"`midbench compare --control scratch --calibrate blind --q {Q:g}` on the complete test split "
             "(the default seed test: each seed's mean over the split's episodes). Train vs test: the "
             "training rollouts' return at the run's last curve point against the test split's mean return.", ""]
    facts = {}
    for task in study.tasks():
        agents = study.agents(task)
        if not {"scratch", "blind"} <= set(agents):
            lines += [f"### {task} (test)", "", "Not yet: needs finished scratch and blind runs.", ""]
            continue
        comparison = cmp.compare_task(agents, task, "test", control="scratch", calibrate="blind", q=Q)
        unstable = any(r.agent == "blind" and r.note.startswith("unstable") for r in comparison.rows)
        # the paper's count: its tables' agents against scratch, in a BH family of their own
        tables = cmp.compare_task({a: e for a, e in agents.items() if a == "scratch" or in_papers_tables(a)}, task,
                                  "test", control="scratch", calibrate="blind", q=Q)
        significant = [r.agent for r in tables.rows if r.significant]
        tested = {r.agent: r.p_value for r in tables.rows if r.agent != "scratch"}
        # the family the count will have: the paper's tables' agents with no run yet join it (BH's m grows)
        unseen = {c.agent for c in study.expected if c.task == task and in_papers_tables(c.agent)
                  and c.agent not in agents and (task, c.agent) not in study.held_out}
        family = {**tested, **dict.fromkeys(unseen, 1.0)}
        moving = (seeds_to_come(study, task) & set(tested)) | unseen  # their p (so BH's threshold) can move
        val = study.agents(task, "val")  # the best single feature is chosen on val, tested on test
        best = cmp.ranked({a: val[a] for a in single_features(val)}) if study.features_complete(task) else []
        facts[task] = {"significant": len(significant), "compared": len(tested), "moving": len(moving),
                       "family": len(family), "at_least": found_better_if(family, moving, 1.0),
                       "at_most": found_better_if(family, moving, 0.0),
                       "best": (best or [None])[0], "unstable": unstable, "finished": study.finished(task),
                       "feature_runs": study.finished(task, is_single_feature),
                       "beat_controls": _controls_beaten(agents), **_paper_best(study, task, best)}
        lines.append(cmp.to_markdown([comparison]))
        lines += _effect_table(study, task)
        if unstable:
            lines += [f"Blind is at or below r_min ({TASKS[task].r_min:g}) on {task}, so RR_blind is not a usable "
                      "scale here (PROTOCOL.md): read the return, success and SPL columns; the rows are ordered by "
                      "return.", ""]
        else:
            picture = plots.rr_bars(comparison, out / "figures" / f"h2_{task}.png")
            lines += [f"![{task} RR_blind]({picture.relative_to(out)})", ""]
        lines += _gap_table(study, task)
    return lines, facts


def _controls_beaten(agents: dict) -> dict[str, tuple[int, int]]:
    """control -> (single features better at BH Q = 0.2, features compared): one family over both controls."""
    pairs = [(f, c) for c in PRIOR_CONTROLS if c in agents for f in single_features(agents)]
    ps = [seed_rank_test(cmp.seed_means(agents[f]), cmp.seed_means(agents[c])) for f, c in pairs]
    rejected = benjamini_hochberg(ps, Q)[1]
    return {c: (sum(r for (_, other), r in zip(pairs, rejected, strict=True) if other == c),
                sum(other == c for _, other in pairs)) for c in PRIOR_CONTROLS if c in agents}


def _paper_best(study: Study, task: str, ranked_features: list[str]) -> dict:
    """The paper's best feature against ours (the best on val), on test: where they differ, TOST at the
    margin and our best's one-sided seed test; where the paper's is ours, its one-sided seed test
    against our second best on val."""
    paper, agents, limit = f"feature:{PAPER['best'].get(task)}", study.agents(task), margin(study, task)
    if len(ranked_features) < 2 or paper not in agents:
        return {}
    if ranked_features[0] == paper:
        return {"paper_beats_runner_up_p": seed_rank_test(cmp.seed_means(agents[paper]),
                                                          cmp.seed_means(agents[ranked_features[1]]))}
    ours, theirs = cmp.seed_means(agents[ranked_features[0]]), cmp.seed_means(agents[paper])
    return {"paper_best_difference": difference(study, task, paper, ranked_features[0]),
            "paper_best_tost_p": tost_p(theirs, ours, limit) if limit else None,
            "best_beats_paper_p": seed_rank_test(ours, theirs)}


def _effect_table(study: Study, task: str) -> list[str]:
    """Every agent's mean test return minus scratch's and the two prior controls', with 95 % seed-bootstrap
    intervals (seed means; seeds resampled within each agent)."""
    agents = study.agents(task)
    others = [a for a in ("scratch", *PRIOR_CONTROLS) if a in agents]
    lines = ["Effect sizes: mean test return minus the control's, 95 % seed-bootstrap interval.", "",
             "| agent | seeds | " + " | ".join(f"- {o}" for o in others) + " |", "|---|---:|" + "---|" * len(others)]
    for agent in cmp.ranked(agents):
        cells = ["" if agent == o else difference(study, task, agent, o) for o in others]
        lines.append(f"| {agent} | {len(agents[agent])} | " + " | ".join(cells) + " |")
    return lines + [""]


def _gap_table(study: Study, task: str) -> list[str]:
    lines = ["| agent | train return (last curve point) | test return (test split) | gap |", "|---|---:|---:|---:|"]
    for agent in dict.fromkeys(["scratch", "blind", *top_on_val(study, task), "max_coverage:k4"]):
        runs = [r for r in study.runs_of(task, agent) if "train" in r.curves]
        if not runs:
            continue
        train = float(np.mean([r.curves["train"][1][-1] for r in runs]))
        test = mean_return(study, task, "test", agent)
        lines.append(f"| {agent} | {train:.2f} | {test:.2f} | {train - test:.2f} |")
    return lines + [""]


# --- H3: rank reversal ----------------------------------------------------------------------------
def h3_section(study: Study, out: Path) -> tuple[list[str], dict]:
    lines = ["## H3: no universal feature", ""]
    nav, explore = study.agents(NAV), study.agents(EXPLORE)
    features = sorted(set(single_features(nav)) & set(single_features(explore)))
    tops = (top_on_val(study, NAV), top_on_val(study, EXPLORE))
    if not (study.features_complete(NAV) and study.features_complete(EXPLORE)):
        return lines + ["Not yet: needs every single feature's runs on both MidNav and MidExplore (the top three "
                        "are chosen among all of them).", ""], {}
    reversals = cmp.rank_reversals(study.board, NAV, EXPLORE, "test", chosen=tops)
    tests = [p for r in reversals for p in (r.p_a, r.p_b)]
    both = [r for r in reversals if r.significant]
    ranks = {task: cmp.rank_positions({(task, "test"): {a: study.agents(task)[a] for a in features}}, task, "test")
             for task in (NAV, EXPLORE)}
    universal = [f for f in features if ranks[NAV][f] <= TOP and ranks[EXPLORE][f] <= TOP]
    picture = plots.rank_scatter(ranks[NAV], ranks[EXPLORE], NAV, EXPLORE, out / "figures" / "h3_ranks.png")
    lines += [f"Top three single features on val: MidNav {', '.join(tops[0])}; MidExplore {', '.join(tops[1])}. "
              f"For each pair (a from MidNav's, b from MidExplore's), two one-sided seed tests on the test split: "
              f"a beats b on MidNav, b beats a on MidExplore. {sum(p <= ALPHA for p in tests)} of {len(tests)} tests "
              f"at {ALPHA:g}; {len(both)} of {len(reversals)} pairs reversed in both directions. Single features in "
              f"the top three of both tasks on test: {', '.join(universal) or 'none'}. (The paper's figure speaks of "
              "60 pairwise tests between the three best features of each task without saying how they add up to "
              "60; its supplement's table tests features against the other task's best, BH at Q = 0.2, on ten "
              "seeds. These are the 3 x 3 pairs in both directions.)", "",
              f"![ranks]({picture.relative_to(out)})", "",
              "| MidNav's | MidExplore's | p (better on MidNav) | p (better on MidExplore) | reversed |",
              "|---|---|---:|---:|---|"]
    lines += [f"| {r.agent_a} | {r.agent_b} | {_p(r.p_a)} | {_p(r.p_b)} | {'yes' if r.significant else ''} |"
              for r in reversals]
    counts = [study.finished(task, is_single_feature) for task in (NAV, EXPLORE)]
    finished = (sum(done for done, _ in counts), sum(expected for _, expected in counts))
    if finished[0] < finished[1]:
        seeds = min(len(study.agents(task)[f]) for task, top in zip((NAV, EXPLORE), tops, strict=True) for f in top)
        more = seeds + len(EXTRA_SEEDS)
        lines += ["", f"So far: {finished[0]} of {finished[1]} single-feature runs, the top three's seeds "
                  f"{seed_list(EXTRA_SEEDS)} among those still to land. With {seeds} seeds a side a "
                  f"seed test's smallest p is {min_seed_test_p(seeds, seeds):.3g}; with {more}, "
                  f"{min_seed_test_p(more, more):.3g}."]
    return lines + [""], {"tests": len(tests), "at_alpha": sum(p <= ALPHA for p in tests), "pairs": len(reversals),
                          "reversed": len(both), "universal": universal, "finished": finished}


# --- max-coverage ---------------------------------------------------------------------------------
COVERAGE_SETS = ("max_coverage:k2", "max_coverage:k3", "max_coverage:k4")


def _in_coverage(agent: str) -> bool:
    """Whether the max-coverage findings rest on the agent's runs."""
    return is_single_feature(agent) or agent.startswith(("max_coverage:", "random_set:")) or agent == "scratch"


def _same_size_random(agent: str) -> str:
    """``max_coverage:k3`` -> ``random_set:k3``, its control."""
    return agent.replace("max_coverage:", "random_set:")


def _coverage_tests(agents: dict, sets: list[str], best: str) -> dict[tuple[str, str], tuple[float, float, bool]]:
    """(set, other) -> (p, q, rejected): one-sided seed tests that each set beats the best single feature,
    the random sets of its size and scratch, BH over them all."""
    pairs = [(agent, other) for agent in sets for other in (best, _same_size_random(agent), "scratch")
             if other in agents]
    ps = [seed_rank_test(cmp.seed_means(agents[a]), cmp.seed_means(agents[o])) for a, o in pairs]
    adjusted, rejected = benjamini_hochberg(ps, Q)
    return {pair: (p, q, r) for pair, p, q, r in zip(pairs, ps, adjusted, rejected, strict=True)}


def _coverage_row(study: Study, task: str, agent: str, best: str, tests: dict) -> str:
    means = cmp.seed_means(study.agents(task)[agent])
    used = sorted({", ".join(r.features) for r in study.runs_of(task, agent)})
    cells = []
    for other in (best, _same_size_random(agent), "scratch"):
        found = tests.get((agent, other))
        cells.append(f"{_p(found[0])}, {_p(found[1])}{' *' if found[2] else ''}" if found else "")
    return (f"| {agent} | {cmp._markdown_escape(' / '.join(used))} | {len(means)} | "
            f"{means.mean():.2f} ({means.std(ddof=1) if len(means) > 1 else math.nan:.2f}) | "
            + " | ".join(cells) + " |")


def _coverage_facts(study: Study, task: str, best: str) -> dict:
    agents, k4 = study.agents(task), "max_coverage:k4"
    ran = k4 in agents
    limit = margin(study, task)
    facts = {"best": best, "best_return": mean_return(study, task, "test", best),
             "finished": study.finished(task, _in_coverage), "margin": limit,
             "k4": mean_return(study, task, "test", k4) if ran else None}
    if ran:
        k4_means, best_means = cmp.seed_means(agents[k4]), cmp.seed_means(agents[best])
        facts |= {"difference": difference(study, task, k4, best),
                  "k4_below_best_p": seed_rank_test(best_means, k4_means),
                  "k4_non_inferior_p": non_inferiority_p(k4_means, best_means, limit) if limit else None}
    return facts


def coverage_section(study: Study) -> tuple[list[str], dict]:
    lines = ["## Max-coverage feature sets", "",
             "Each max-coverage set of k features against the best single feature (chosen on val), random sets of "
             "the same size (each seed of `random_set:k<k>` draws its own set) and scratch: mean test return (seed "
             f"standard deviation) and one-sided seed tests that the set is better, BH at Q = {Q:g} over a "
             "task's tests.", ""]
    facts = {}
    for task in study.tasks():
        agents = study.agents(task)
        sets = [a for a in COVERAGE_SETS if a in agents]
        best = top_on_val(study, task, 1) if study.features_complete(task) else []
        if not sets or not best or "scratch" not in agents:
            lines += [f"### {task}", "", "Not yet: needs the max-coverage runs, every single feature's and "
                      "scratch's.", ""]
            continue
        tests = _coverage_tests(agents, sets, best[0])
        shown = [*sets, *map(_same_size_random, sets), best[0], "scratch"]
        lines += [f"### {task}", "", "| agent | features | seeds | test return (SD) | p, q vs best single | "
                  "p, q vs random set | p, q vs scratch |", "|---|---|---:|---:|---|---|---|"]
        lines += [_coverage_row(study, task, agent, best[0], tests) for agent in shown if agent in agents]
        lines.append("")
        facts[task] = _coverage_facts(study, task, best[0])
    return lines, facts


# --- universality across buildings ---------------------------------------------------------------
def building_returns(agents: dict[str, dict[int, list[dict]]], task: str) -> dict[str, tuple[float, float]]:
    """Per agent: (mean return on the main test building, mean of its per-building means on the other nine)."""
    main, *others = splits.buildings(task, "test")
    out = {}
    for agent, seeds in agents.items():
        episodes = [e for s in seeds.values() for e in s]
        per_building = {b: np.mean([e["return"] for e in episodes if e["building"] == b]) for b in [main, *others]}
        out[agent] = (float(per_building[main]), float(np.mean([per_building[b] for b in others])))
    return out


def spearman_interval(rho: float, n: int, level: float = 0.95) -> tuple[float, float]:
    """Spearman's rho's interval by Fisher's z with Fieller, Hartley & Pearson's (1957) variance
    1.06 / (n - 3) (n items ranked); no information, (-1, 1), with three items or fewer."""
    if n <= 3:
        return -1.0, 1.0
    half = stats.norm.ppf((1 + level) / 2) * math.sqrt(1.06 / (n - 3))
    z = math.atanh(min(max(rho, -0.999999), 0.999999))
    return math.tanh(z - half), math.tanh(z + half)


def universality_section(study: Study, out: Path) -> tuple[list[str], dict]:
    lines = ["## Universality across test buildings", "",
             "Spearman's rho between the single features' mean returns on the main test building and on the other "
             "nine test buildings (the paper: 0.93 navigation, 0.85 exploration).", "",
             "| task | features | rho | p |", "|---|---:|---:|---:|"]
    facts, found = {}, {}
    for task in study.tasks():
        agents = {a: s for a, s in study.agents(task).items() if a.startswith("feature:")}
        if len(agents) < 3:
            lines.append(f"| {task} | {len(agents)} | not yet | |")
            continue
        found[task] = building_returns(agents, task)
        rho, p = stats.spearmanr([m for m, _ in found[task].values()], [o for _, o in found[task].values()])
        finished = study.finished(task, is_single_feature)
        if study.features_complete(task):
            facts[task] = {"rho": float(rho), "finished": finished,
                           **dict(zip(("low", "high"), spearman_interval(float(rho), len(agents)), strict=True))}
        so_far = "" if finished[0] == finished[1] else " (so far)"
        lines.append(f"| {task} | {len(agents)}{so_far} | {rho:.2f} | {p:.3g} |")
    if found:
        picture = plots.building_scatter(found, out / "figures" / "universality.png")
        lines += ["", f"![universality]({picture.relative_to(out)})"]
    return lines + [""], facts


# --- the paper side by side, compute --------------------------------------------------------------
def seeds_to_come(study: Study, task: str) -> set[str]:
    """The agents of ``task`` with seeds still to land: theirs, or scratch's (then every agent's test
    can move), or, until top_three.py has chosen the top three for their seeds 5-9, any single feature."""
    done = study.landed(task)
    agents = {c.agent for c in study.expected if c.task == task}
    waiting = {c.agent for c in study.expected if c.task == task and (c.agent, c.seed) not in done}
    if study.pending(task):
        waiting |= {a for a in agents if is_single_feature(a)}
    return agents if "scratch" in waiting else waiting


def found_better_if(p_values: dict[str, float], moving: set[str], p: float) -> int:
    """How many agents Benjamini-Hochberg at Q finds better than scratch were the p of each agent in
    ``moving`` ``p`` (the others' as they are): 1.0 and 0.0 bound what the seeds still to come can make
    of the count, since lowering one p never takes a rejection away (it can add others' past the agents
    lowered: BH's threshold rises)."""
    return int(benjamini_hochberg([p if a in moving else v for a, v in p_values.items()], Q)[1].sum())


def same_share_p(paper: tuple[int, int], ours: tuple[int, int]) -> float:
    """Two-sided Fisher's exact p-value of the paper's share of agents better than scratch and ours
    being the same, each count ``(better, compared)``: a yardstick for "the same share", not a test
    of the agents (they are not independent draws)."""
    table = [[paper[0], paper[1] - paper[0]], [ours[0], ours[1] - ours[0]]]
    return float(stats.fisher_exact(table)[1])


# A row of the side-by-side table: (finding, the paper's, MidBench's or None while it waits, what the data say
# (one of SAID), (done, expected) runs behind a count or None where it waits for all).
Row = tuple[str, str, str | None, str, tuple[int, int] | None]
COUNTED = f"agents of the paper's tables better than scratch (test, Q = {Q:g})"
SAID = ("reproduced", "not reproduced", "inconclusive", "cannot be measured")


def said(reproduced: bool, contradicted: bool = False) -> str:
    """A verdict from two tests: one that supports the paper (a positive test, equivalence or
    non-inferiority) and one that contradicts it; neither is "inconclusive", never "reproduced"."""
    return "reproduced" if reproduced else "not reproduced" if contradicted else "inconclusive"


def verdict(got: str | None, said_: str, finished: tuple[int, int] | None) -> str:
    if got is None:
        return "not yet"
    if finished is None or finished[0] == finished[1]:
        return said_
    return f"{said_} so far ({finished[0]} of {finished[1]} runs)"


def _count_rows(h2: dict) -> list[Row]:
    """The share of agents better than scratch: two shares of 22 cannot be shown equal, so the row is
    "not reproduced" when Fisher's test tells them apart, else inconclusive. While agents have seeds
    to come (or no run yet), the count can end anywhere from ``at_least`` to ``at_most`` of ``family``
    agents: Fisher's test must tell every count in that range from the paper's."""
    rows = []
    for task, paper in PAPER["significant"].items():
        got = h2.get(task)
        if not got:
            rows.append((f"{task}: {COUNTED}", f"{paper[0]} of {paper[1]}", None, said(False), None))
            continue
        better, compared = got["significant"], got["compared"]
        p = same_share_p(paper, (better, compared))
        family = got["family"]
        p_most = max(same_share_p(paper, (k, family)) for k in range(got["at_least"], got["at_most"] + 1))
        shown = f"{better} of {compared} (p same share: {p:.2g})"
        if got["moving"]:
            shown += (f"; {got['moving']} with runs to come, so it can end from {got['at_least']} to "
                      f"{got['at_most']} of {family} (the largest p same share in that range: {p_most:.2g})")
        rows.append((f"{task}: {COUNTED}", f"{paper[0]} of {paper[1]}", shown, said(False, p_most <= ALPHA),
                     got["finished"]))
    return rows


def _control_rows(h2: dict) -> list[Row]:
    rows = []
    for task, got in h2.items():
        for control, (better, compared) in got.get("beat_controls", {}).items():
            rows.append((f"{task}: single features better than {control} (test, Q = 0.2)", "most",
                         f"{better} of {compared}", said(better > compared / 2), got["feature_runs"]))
    return rows


def _speed_rows(h1: dict) -> list[Row]:
    rows = []
    for task in (NAV, EXPLORE):
        got, name = h1.get(task), f"{task}: agents faster than scratch (H1)"
        if got and not got["informative"]:
            rows.append((name, "several", "scratch's test curve is flat", "cannot be measured", got["finished"]))
        else:
            rows.append((name, "several", f"{got['faster']} of {got['tested']}" if got else None,
                         said(bool(got) and got["faster"] > 0), got["finished"] if got else None))
    return rows


def _best_rows(h2: dict) -> list[Row]:
    rows = []
    for task, paper in PAPER["best"].items():
        found = h2.get(task) or {}
        got = found.get("best")
        equivalent, beaten, ahead = (found.get(key) is not None and found[key] <= ALPHA for key in (
            "paper_best_tost_p", "best_beats_paper_p", "paper_beats_runner_up_p"))
        shown = got and (f"{got} (p better than the second on val: {_p(found['paper_beats_runner_up_p'])})"
                         if "paper_beats_runner_up_p" in found else
                         f"{got} (the paper's best minus ours: {found.get('paper_best_difference') or 'not run'})")
        rows.append((f"{task}: best single feature (chosen on val, tested on test)", paper, shown or None,
                     said(equivalent or ahead, beaten), h2[task]["feature_runs"] if got else None))
    return rows


def _reversal_rows(h3: dict) -> list[Row]:
    got = (f"{h3['reversed']} of {h3['pairs']} pairs reversed; top three on both: "
           f"{', '.join(h3['universal']) or 'none'}") if h3 else None
    return [("No universal feature (rank reversal MidNav / MidExplore)", "reversals; none top on both", got,
             said(bool(h3) and h3["reversed"] > 0 and not h3["universal"]), h3.get("finished"))]


def _coverage_rows(coverage: dict) -> list[Row]:
    rows = []
    for task, found in coverage.items():
        if found["k4"] is None:
            continue
        name = f"{task}: max-coverage k4 nearly matches or beats the best single feature"
        if found["margin"] is None:  # no margin before random actions has finished: "not yet"
            rows.append((name, "yes", None, "inconclusive", None))
            continue
        rows.append((name, "yes", f"k4 - {found['best']}: {found['difference']} (p k4 not worse by the margin "
                     f"{found['margin']:.2f}: {_p(found['k4_non_inferior_p'])}; p best > k4: "
                     f"{_p(found['k4_below_best_p'])})",
                     said(found["k4_non_inferior_p"] <= ALPHA, found["k4_below_best_p"] <= ALPHA), found["finished"]))
    return rows


def _rho_rows(rho: dict) -> list[Row]:
    rows = []
    for task, paper in PAPER["rho"].items():
        got = rho.get(task)
        rows.append((f"{task}: rho main vs other test buildings", f"{paper:.2f}",
                     None if got is None else f"{got['rho']:.2f} [{got['low']:.2f}, {got['high']:.2f}]",
                     said(got is not None and got["low"] > RHO_FLOOR, got is not None and got["high"] < RHO_FLOOR),
                     got and got["finished"]))
    return rows


def side_by_side(h1: dict, h2: dict, h3: dict, coverage: dict, rho: dict) -> list[str]:
    rows = (_count_rows(h2) + _control_rows(h2) + _speed_rows(h1) + _best_rows(h2) + _reversal_rows(h3)
            + _coverage_rows(coverage) + _rho_rows(rho))
    lines = ["## The paper side by side", "",
             "What the paper reports (main text; the supplement's tables of features vs scratch) and what this study "
             "measured. The paper's tables of features vs scratch hold its single features, pixels, random "
             "projection and blind; the counts here are over the same agents, Benjamini-Hochberg over them alone (the "
             "H2 tables below hold every agent). **\"Reproduced\" needs a positive test**: agents significantly "
             "better (BH at Q = 0.2; for the controls, a majority of the single features), a TOST equivalence or a "
             f"non-inferiority test at {ALPHA:g} against the task's margin (a tenth of the distance between random "
             "actions' and the best agent's mean test return), or Spearman's rho's 95 % interval above "
             f"{RHO_FLOOR:g}. \"Not reproduced\" needs a test against the paper's finding (Fisher's exact test of "
             f"the shares, our best feature or the best single feature significantly above the paper's best or k4, "
             f"rho's interval below {RHO_FLOOR:g}). Neither is \"inconclusive\": a test that fails to reject is "
             "not evidence either way. Differences are seed means with 95 % seed-bootstrap intervals. A finding whose "
             "runs have not all landed is marked \"so far\", with the runs it rests on: a count, the task's; the "
             "others, the single features' (and for max-coverage the sets' and scratch's), the top three's seeds "
             f"{seed_list(EXTRA_SEEDS)} among them before top_three.py adds them. Best feature, rank reversal, "
             "max-coverage and universality wait for every single feature's first seeds.", "",
             "| finding | paper | MidBench | |", "|---|---|---|---|"]
    lines += [f"| {name} | {paper} | {_fmt(got)} | {verdict(got, said_, finished)} |"
              for name, paper, got, said_, finished in rows]
    return lines + [""]


def compute_section(study: Study) -> list[str]:
    by_phase: dict[str, float] = {}
    for run in study.runs:
        for phase, seconds in run.seconds.items():
            by_phase[phase] = by_phase.get(phase, 0.0) + seconds
    spent = spent_seconds([run.directory for run in study.runs]) / 3600  # with runs trained again
    before = spent_seconds(SPENT) / 3600
    lines = ["## Compute", "",
             "Wall seconds of one torch thread a run, two runs at a time (`compute.json`), so core-seconds; "
             "training includes its test-curve evaluations (also shown apart).", "",
             f"The study's {len(study.runs)} finished runs: {spent:.1f} core-hours ("
             + ", ".join(f"{phase.replace('_', ' ')} {s / 3600:.1f}" for phase, s in sorted(by_phase.items()))
             + f"). Search, pilot and runs set aside (PROTOCOL.md): {before:.1f}. Together {spent + before:.1f} of "
             f"the {BUDGET_CORE_HOURS:g} budgeted."]
    if study.runs and len(study.runs) < study.expected_runs():
        costs = task_costs(MEASURED, study.directory)
        unpriced = [task for task in study.tasks() if task not in costs]
        if unpriced:  # no study run of the task yet, and no measured one (budget.MEASURED) to price it from
            lines += ["", f"The expected cost waits for a finished run of {', '.join(unpriced)} (the study's, or a "
                      "measured one: `python3 benchmarks/study/budget.py --measured DIR`)."]
        else:
            lines += ["", expected_cost(study.expected, costs, study.directory, before)
                      + " (`python3 benchmarks/study/budget.py` prices the runs to go per task and per machine.)"]
    return lines + ["", machines_summary(study), "", clock_summary(read_sweeps(study.directory / SWEEPS.name)), ""]


def _kinds_by_agent(study: Study, task: str) -> list[list[tuple[str, float]]]:
    """Per agent whose seeds trained on two kinds of machine or more: (kind, the run's mean test return
    minus the agent's mean over its seeds) for each run (random actions, which computes nothing, apart)."""
    board, by_agent = study.agents(task), {}
    for run in study.runs:
        agent, seed = run.config.agent, run.config.seed
        if run.config.task == task and agent != "random_actions" and seed in board.get(agent, {}):
            seed_mean = float(np.mean([e["return"] for e in board[agent][seed]]))
            by_agent.setdefault(agent, []).append((run.machine, seed_mean))
    centred = []
    for rows in by_agent.values():
        if len({kind for kind, _ in rows}) > 1:
            mean = np.mean([value for _, value in rows])
            centred.append([(kind, float(value - mean)) for kind, value in rows])
    return centred


def kind_residuals(study: Study, task: str) -> dict[str, list[float]]:
    """Kind of machine -> the residuals of :func:`_kinds_by_agent`'s runs that trained on it."""
    residuals: dict[str, list[float]] = {}
    for rows in _kinds_by_agent(study, task):
        for kind, value in rows:
            residuals.setdefault(kind, []).append(value)
    return residuals


def kind_effect_p(by_agent: list[list[tuple[str, float]]], permutations: int = 2000, seed: int = 0) -> float:
    """p that the kinds of machine differ: the between-kind spread of the residuals (sum over kinds of
    n_k x their mean squared) against its distribution with the kind labels shuffled within each agent.
    A stratified permutation test, because one agent's residuals sum to zero: a pooled rank test (such as
    Kruskal-Wallis) on them rejects too often when agents have few seeds."""
    labels = [np.array([kind for kind, _ in rows]) for rows in by_agent]
    values = np.concatenate([[value for _, value in rows] for rows in by_agent])
    kinds = sorted(set(np.concatenate(labels)))

    def spread(label_sets) -> float:
        flat = np.concatenate(label_sets)
        return sum(values[flat == k].sum() ** 2 / (flat == k).sum() for k in kinds if (flat == k).any())

    rng = np.random.default_rng(seed)
    observed = spread(labels)
    at_least = sum(spread([rng.permutation(lab) for lab in labels]) >= observed - 1e-12 for _ in range(permutations))
    return (1 + at_least) / (1 + permutations)


def kinds_section(study: Study) -> tuple[list[str], dict]:
    lines = ["## Machine kinds", "",
             "Each run's mean test return minus its agent's mean over seeds, by the kind of machine it trained on "
             "(agents whose seeds trained on two kinds or more). The seeds of every agent are spread over the "
             "kinds alike (`shuffle:` in study.yaml runs the study seed by seed), so the kinds should not differ; "
             "a permutation test that shuffles the kinds among each agent's runs tests it.", "",
             "| task | kind | runs | mean residual (SE) | p (kinds differ) |", "|---|---|---:|---:|---:|"]
    facts = {}
    for task in study.tasks():
        by_agent = _kinds_by_agent(study, task)
        groups = dict(sorted(kind_residuals(study, task).items()))
        if by_agent:
            facts[task] = kind_effect_p(by_agent)
        for i, (kind, r) in enumerate(groups.items()):
            se = np.std(r, ddof=1) / math.sqrt(len(r)) if len(r) > 1 else math.nan
            lines.append(f"| {task} | {kind} | {len(r)} | {np.mean(r):+.3f} ({se:.3f}) | "
                         f"{'' if i else _p(facts[task])} |")
        if not groups:
            lines.append(f"| {task} | - | 0 | - | no agent on two kinds yet |")
    flagged = [task for task, p in facts.items() if p <= ALPHA]
    lines += ["", (f"**A kind effect on {', '.join(flagged)}** (p <= {ALPHA:g}, each task on its own): read those "
                   "tasks' differences between agents with care, and look at the runs by kind." if flagged else
                   f"No kind effect at {ALPHA:g} on any task with runs on two kinds."), ""]
    return lines, facts


def machines_summary(study: Study) -> str:
    """How many runs (and core-hours) trained on each kind of machine (PROTOCOL.md, "One learner on
    every machine"); random actions, which compute nothing, apart."""
    counts: dict[str, list[float]] = {}
    for run in study.runs:
        kind = "no network (random actions)" if run.config.agent == "random_actions" else run.machine
        counts.setdefault(kind, []).append(run_seconds(run.seconds) / 3600)
    parts = [f"{len(hours)} with {kind} ({sum(hours):.1f} core-hours)"
             for kind, hours in sorted(counts.items())]
    return ("bf16 products by machine (`compute.hardware` in each config.json; the same "
            "arithmetic, float32 accumulation and one rounding, up to the order of summation): "
            + "; ".join(parts) + ".")


def report(study: Study, out: Path) -> str:
    h1_lines, h1 = h1_section(study, out)
    h2_lines, h2 = h2_section(study, out)
    h3_lines, h3 = h3_section(study, out)
    coverage_lines, coverage = coverage_section(study)
    rho_lines, rho = universality_section(study, out)
    head = ["# The reference study: findings", "",
            "Generated by `python3 benchmarks/study/findings.py` from the study's committed runs "
            "(`benchmarks/study/runs/`; protocol: `PROTOCOL.md`). Do not edit by hand.", ""]
    body = (status(study) + side_by_side(h1, h2, h3, coverage, rho) + h1_lines + h2_lines + h3_lines
            + coverage_lines + rho_lines + kinds_section(study)[0] + compute_section(study))
    return "\n".join(head + body).rstrip() + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=Path, default=HERE / "runs", help="the study's runs (<task>/<agent>/seed<k>)")
    parser.add_argument("--zoo", type=Path, default=HERE / "study.yaml")
    parser.add_argument("--out", type=Path, default=HERE, help="where README.md and figures/ go")
    args = parser.parse_args()
    study = read_study(args.zoo, args.runs)
    text = report(study, args.out)
    (args.out / "README.md").write_text(text)
    print(f"wrote {args.out / 'README.md'} ({len(study.runs)} of {study.expected_runs()} runs)")


if __name__ == "__main__":
    main()
