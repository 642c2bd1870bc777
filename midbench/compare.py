"""`midbench compare RESULTS...`: calibrated rewards and FDR-controlled comparisons of agents.

Per task (and split): every agent's mean return over its seeds, RR_blind with a bootstrap
interval, success and SPL (or coverage), and a one-sided test of the agent against the control
(scratch by default) with Benjamini-Hochberg at level Q across the agents of that task. Across
tasks: each agent's IQM of per-seed RR_blind with a stratified bootstrap interval, and
rank-reversal tests between two tasks (the paper's Hypothesis III). Statistics: :mod:`.scoring`.
"""

from __future__ import annotations

import csv
import io
import json
import zlib
from dataclasses import asdict, dataclass, field, fields

import numpy as np

from midbench.envs.tasks import TASKS

from . import scoring
from .results import Results, frozen_episode_count, refuse_identical_seeds

UNSTABLE = "unstable: blind is close to r_min"
R_MIN = {name: spec.r_min for name, spec in TASKS.items()}


class CompareError(ValueError):
    """Results that cannot be compared, with the reason."""


@dataclass
class Row:
    agent: str
    seeds: int
    episodes: int
    mean_return: float
    rr_blind: float
    rr_low: float
    rr_high: float
    success: float | None
    spl: float | None
    coverage_m2: float | None
    p_value: float | None = None  # one-sided, against the control
    q_value: float | None = None  # BH-adjusted
    significant: bool = False
    note: str = ""
    partial: bool = False  # some seed lacks frozen episodes of the split (ranked after complete rows)


@dataclass
class TaskComparison:
    task: str
    split: str
    control: str
    calibrate: str
    test: str
    q: float
    rows: list[Row]
    warnings: list[str] = field(default_factory=list)

    @property
    def unstable(self) -> bool:
        """RR_blind cannot rank this task: blind's return is close to r_min (or below it, where the
        ratio turns over and the worst agents get the largest values)."""
        return any(UNSTABLE in row.note for row in self.rows)


Board = dict[tuple[str, str], dict[str, dict[int, list[dict]]]]  # (task, split) -> agent -> seed -> episodes


def collect(results: list[Results]) -> Board:
    """Group results by task and split, then agent and seed. Refused: the same seed of an agent twice
    (CompareError), two seeds of an agent with the same episodes (ResultsError: one sample, not two)."""
    board = group(results)
    for agents in board.values():
        for agent, seeds in agents.items():
            refuse_identical_seeds(agent, seeds)
    return board


def group(results: list[Results]) -> Board:
    """:func:`collect` without the check of seeds that play alike (for a caller that holds such an
    agent out rather than stop: the study's findings)."""
    board: Board = {}
    for r in results:
        agents = board.setdefault((r.task, r.split), {})
        seeds = agents.setdefault(r.agent, {})
        for seed, episodes in r.by_seed().items():
            if seed in seeds:
                raise CompareError(f"agent {r.agent!r} has seed {seed} twice on {r.task} {r.split}: "
                                   "each seed (trained policy) may appear in one results file only")
            seeds[seed] = episodes
    return board


def _per_seed(seeds: dict[int, list[dict]], metric: str) -> dict[int, np.ndarray]:
    return {s: np.array([float(e[metric]) for e in seeds[s]]) for s in sorted(seeds)}


def bootstrap_seed(seed: int, agent: str) -> list[int]:
    """The bootstrap's seed for one agent: its own stream, from ``seed`` and the agent's name, so
    an agent's interval does not move when other agents are added to (or left out of) a
    comparison, as entries come and go on the leaderboard."""
    return [seed, zlib.crc32(agent.encode())]


def seed_means(seeds: dict[int, list[dict]], metric: str = "return") -> np.ndarray:
    """Each seed's mean ``metric`` over its episodes, in seed order (the unit the seed tests compare)."""
    return np.array([np.mean([float(e[metric]) for e in seeds[s]]) for s in sorted(seeds)])


def ranked(agents: dict[str, dict[int, list[dict]]]) -> list[str]:
    """Agent names, best first: by the mean over seeds of each seed's mean return."""
    means = {a: seed_means(s).mean() for a, s in agents.items()}
    return sorted(means, key=lambda a: -means[a])


def _mean_of(seeds: dict[int, list[dict]], metric: str) -> float | None:
    values = [e[metric] for episodes in seeds.values() for e in episodes]
    return None if not values or values[0] is None else float(np.mean(values))


def partial_note(seeds: dict[int, list[dict]], frozen: int) -> str:
    """"partial: N of M episodes" where a seed of an agent misses some of the ``frozen`` episodes, else ""."""
    fewest = min(len(episodes) for episodes in seeds.values())
    return f"partial: {fewest} of {frozen} episodes" if fewest < frozen else ""


def compare_task(agents: dict[str, dict[int, list[dict]]], task: str, split: str, control: str = "scratch",
                 calibrate: str = "blind", q: float = 0.2, test: str = "seeds", reps: int = 2000,
                 seed: int = 0) -> TaskComparison:
    """Every agent of one task and split against ``control``: RR_blind with its bootstrap interval
    (``reps`` resamples of seed means, calibrated by ``calibrate`` and the task's r_min), success and
    SPL or coverage, and a one-sided ``test`` (:data:`~midbench.scoring.TESTS`) of each agent against
    the control with Benjamini-Hochberg at ``q`` over the agents. ``agents`` maps an agent name to
    its seeds' episode records (``{seed: [record, ...]}``). Rows are sorted by mean return (so by
    RR_blind where it is stable), partial results last; CompareError when the control or the
    calibration agent is missing."""
    for role, name in (("control", control), ("calibration", calibrate)):
        if name not in agents:
            raise CompareError(f"{task} {split}: the {role} agent {name!r} has no results; agents: {sorted(agents)}. "
                               "No reference results ship while study-2.1 runs: make scratch's and blind's under the "
                               "study's protocol (docs/scoring.md, \"Reference results of your own\"), or name another "
                               "agent with --control / --calibrate")
    if test not in scoring.TESTS:
        raise CompareError(f"test {test!r} is not allowed; allowed: {', '.join(scoring.TESTS)}")
    r_min = R_MIN[task]
    returns = {a: _per_seed(seeds, "return") for a, seeds in agents.items()}
    blind_means = np.array([v.mean() for v in returns[calibrate].values()])
    rows, warnings = [], _test_warnings(test, task, agents, control, q)
    frozen = frozen_episode_count(task, split)
    for name, seeds in sorted(agents.items()):
        agent_means = np.array([v.mean() for v in returns[name].values()])
        rr = scoring.relative_reward_interval(agent_means, blind_means, r_min, reps, bootstrap_seed(seed, name))
        missing = partial_note(seeds, frozen)
        notes = ([UNSTABLE] if rr.unstable else []) + ([missing] if missing else [])
        rows.append(Row(name, len(seeds), sum(len(e) for e in seeds.values()), float(agent_means.mean()),
                        rr.estimate, rr.low, rr.high, _mean_of(seeds, "success"), _mean_of(seeds, "spl"),
                        _mean_of(seeds, "coverage_m2"), note="; ".join(notes), partial=bool(missing)))
    tested = [row for row in rows if row.agent != control]
    p = [scoring.compare_agents(returns[row.agent], returns[control], test) for row in tested]
    adjusted, rejected = scoring.benjamini_hochberg(p, q)
    for row, p_value, q_value, significant in zip(tested, p, adjusted, rejected, strict=True):
        row.p_value, row.q_value, row.significant = float(p_value), float(q_value), bool(significant)
    # By return: the order of RR_blind where blind is above r_min (it is monotone in the return), and
    # still the right order where it is not (RR_blind's denominator is then negative).
    rows.sort(key=lambda row: (row.partial, -row.mean_return))
    return TaskComparison(task, split, control, calibrate, test, q, rows, warnings)


def _test_warnings(test: str, task: str, agents, control: str, q: float) -> list[str]:
    warnings = []
    m = len(agents) - 1
    if test == "pooled":
        warnings.append("pooled Mann-Whitney U on episodes (the paper's test) ignores that episodes of one seed are "
                        "correlated: its false-positive rate can be far above its level; use the default for claims")
    n_control = len(agents[control])
    weak: dict[float, list[str]] = {}  # the smallest possible p -> agents that reach it
    for name, seeds in sorted(agents.items()):
        if name == control:
            continue
        if test == "seeds":
            floor = scoring.min_seed_test_p(len(seeds), n_control)
            if floor > q:
                warnings.append(f"{task}: {name} ({len(seeds)} seeds) vs {control} ({n_control} seeds): the smallest "
                                f"possible p is {floor:.3g} > Q = {q:g}, so it can never be significant; add seeds")
            elif floor > q / m:
                weak.setdefault(floor, []).append(name)
        elif test == "datta-satten" and len(seeds) + n_control < 10:
            warnings.append(f"{task}: {name} vs {control}: {len(seeds) + n_control} seeds in all; the Datta-Satten "
                            "test is asymptotic and wants about ten or more")
    for floor, names in sorted(weak.items()):  # one line for many agents (a study has dozens)
        who = names[0] if len(names) == 1 else f"{len(names)} agents ({', '.join(names)})"
        warnings.append(f"{task}: {who} vs {control}: the smallest possible p is {floor:.3g} > Q/m = "
                        f"{q / m:.3g}, so under Benjamini-Hochberg it is significant only if many other agents "
                        "are too")
    return warnings


# --- across tasks ---------------------------------------------------------------------------------
@dataclass
class Aggregate:
    agent: str
    tasks: int
    iqm: float
    low: float
    high: float


def aggregate_iqm(board: Board, split: str, calibrate: str = "blind", reps: int = 2000,
                  seed: int = 0) -> list[Aggregate]:
    """Per agent: IQM of per-seed RR_blind over the tasks it has, stratified bootstrap by task."""
    scores: dict[str, list[np.ndarray]] = {}
    for (task, s), agents in sorted(board.items()):
        if s != split or calibrate not in agents:
            continue
        blind = np.mean([v.mean() for v in _per_seed(agents[calibrate], "return").values()])
        for name, seeds in agents.items():
            means = np.array([v.mean() for v in _per_seed(seeds, "return").values()])
            scores.setdefault(name, []).append(scoring.relative_reward(means, blind, R_MIN[task]))
    out = []
    for name, per_task in sorted(scores.items()):
        interval = scoring.stratified_bootstrap_iqm(per_task, reps, bootstrap_seed(seed, name))
        out.append(Aggregate(name, len(per_task), interval.estimate, interval.low, interval.high))
    return sorted(out, key=lambda a: -a.iqm)


@dataclass
class Reversal:
    task_a: str
    task_b: str
    agent_a: str  # better on task_a
    agent_b: str  # better on task_b
    p_a: float  # p that agent_a beats agent_b on task_a
    p_b: float  # p that agent_b beats agent_a on task_b
    significant: bool  # both, at level alpha


def rank_reversals(board: Board, task_a: str, task_b: str, split: str, top: int = 3, alpha: float = 0.05,
                   test: str = "seeds", exclude: tuple[str, ...] = (),
                   chosen: tuple[list[str], list[str]] | None = None) -> list[Reversal]:
    """Rank reversal (paper, Hypothesis III): for each of the ``top`` agents of task A and of task B
    (by mean return, among agents on both tasks), test that A's agent beats B's on A and B's beats
    A's on B, one-sided each. A reversal is significant when both tests are at ``alpha``. (Picking
    the top agents on the same data makes these tests optimistic, as they were in the paper;
    ``chosen`` gives the two lists instead, e.g. the top agents on another split.)"""
    agents_a, agents_b = board.get((task_a, split)), board.get((task_b, split))
    if agents_a is None or agents_b is None:
        raise CompareError(f"rank reversal needs results of both {task_a} and {task_b} on {split}")
    common = sorted((set(agents_a) & set(agents_b)) - set(exclude))
    if chosen is not None and not set(chosen[0]) | set(chosen[1]) <= set(common):
        raise CompareError(f"rank reversal: {sorted(set(chosen[0]) | set(chosen[1]) - set(common))} lack results "
                           f"of both {task_a} and {task_b} on {split}")
    ra = {a: _per_seed(agents_a[a], "return") for a in common}
    rb = {a: _per_seed(agents_b[a], "return") for a in common}
    best_a, best_b = chosen or (ranked({a: agents_a[a] for a in common})[:top],
                                ranked({a: agents_b[a] for a in common})[:top])
    out = []
    for a in best_a:
        for b in best_b:
            if a == b:
                continue
            p_a = scoring.compare_agents(ra[a], ra[b], test)
            p_b = scoring.compare_agents(rb[b], rb[a], test)
            out.append(Reversal(task_a, task_b, a, b, p_a, p_b, bool(p_a <= alpha and p_b <= alpha)))
    return out


def rank_positions(board: Board, task: str, split: str) -> dict[str, int]:
    """1-based rank of each agent on a task by mean return (1 = best)."""
    return {a: k + 1 for k, a in enumerate(ranked(board[(task, split)]))}


# --- output formats -------------------------------------------------------------------------------
COLUMNS = tuple(f.name for f in fields(Row))


def _fmt(value) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else ""
    if isinstance(value, float):
        return f"{value:.3g}" if abs(value) < 1e-3 and value != 0 else f"{value:.3f}"
    return str(value)


def table(comparison: TaskComparison) -> str:
    """The terminal table of one task; significant agents are marked with *."""
    headers = ["agent", "seeds", "return", "RR_blind [95% CI]", "success", "SPL", "coverage m2", "p", "q", "sig",
               "note"]
    lines = []
    for row in comparison.rows:
        lines.append([row.agent, str(row.seeds), _fmt(row.mean_return),
                      f"{row.rr_blind:.3f} [{row.rr_low:.3f}, {row.rr_high:.3f}]", _fmt(row.success), _fmt(row.spl),
                      _fmt(row.coverage_m2), _fmt(row.p_value), _fmt(row.q_value),
                      "*" if row.significant else ("control" if row.agent == comparison.control else ""), row.note])
    widths = [max(len(h), *(len(line[i]) for line in lines)) for i, h in enumerate(headers)]
    title = (f"{comparison.task} {comparison.split}: against {comparison.control}, calibrated by "
             f"{comparison.calibrate}, test {comparison.test}, BH at Q = {comparison.q:g}")
    out = [title, "  ".join(h.ljust(w) for h, w in zip(headers, widths, strict=True))]
    out += ["  ".join(c.ljust(w) for c, w in zip(line, widths, strict=True)).rstrip() for line in lines]
    out += [f"warning: {w}" for w in comparison.warnings]
    return "\n".join(out)


def to_records(comparisons: list[TaskComparison]) -> list[dict]:
    return [{"task": c.task, "split": c.split, "control": c.control, "test": c.test, "q": c.q, **asdict(row)}
            for c in comparisons for row in c.rows]


def to_csv(comparisons: list[TaskComparison]) -> str:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=["task", "split", "control", "test", "q", *COLUMNS], lineterminator="\n")
    writer.writeheader()
    writer.writerows(to_records(comparisons))
    return buffer.getvalue()


def to_json(comparisons: list[TaskComparison], aggregates: list[Aggregate], reversals: list[Reversal]) -> str:
    return json.dumps({"comparisons": [{**{k: v for k, v in asdict(c).items() if k != "rows"},
                                        "rows": [asdict(r) for r in c.rows]} for c in comparisons],
                       "aggregate_iqm": [asdict(a) for a in aggregates],
                       "rank_reversals": [asdict(r) for r in reversals]}, indent=1)


def _markdown_escape(text: str) -> str:
    """Table cells stay cells and names cannot open HTML tags; '>' reads as itself."""
    return text.replace("|", "\\|").replace("<", "&lt;")


def to_markdown(comparisons: list[TaskComparison]) -> str:
    out = []
    for c in comparisons:
        out += [f"### {c.task} ({c.split})", "",
                f"Against {c.control}, calibrated by {c.calibrate}; test {c.test}, Benjamini-Hochberg at Q = {c.q:g}; "
                "**bold**: significant.", "",
                "| agent | seeds | return | RR_blind [95% CI] | success | SPL | coverage m² | p | q | note |",
                "|---|---:|---:|---|---:|---:|---:|---:|---:|---|"]
        for r in c.rows:
            name = _markdown_escape(r.agent)
            name = f"**{name}**" if r.significant else name
            out.append(f"| {name} | {r.seeds} | {_fmt(r.mean_return)} | {r.rr_blind:.3f} [{r.rr_low:.3f}, "
                       f"{r.rr_high:.3f}] | {_fmt(r.success)} | {_fmt(r.spl)} | {_fmt(r.coverage_m2)} | "
                       f"{_fmt(r.p_value)} | {_fmt(r.q_value)} | {_markdown_escape(r.note)} |")
        out += [""] + [f"> warning: {_markdown_escape(w)}" for w in c.warnings] + [""]
    return "\n".join(out)
