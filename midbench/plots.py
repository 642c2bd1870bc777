"""The harness's pictures (PNG, matplotlib): RR_blind bars, learning curves, the rank scatter of
two tasks, returns on the main test building against the others, and top-down trajectories of an
agent's episodes.

Learning curves are read from run directories: ``config.json`` (with at least ``agent``,
``task`` and ``seed``) and ``curves.csv`` with columns ``frames,split,mean_return`` (split is
``train`` or ``test``), as ``midbench train`` writes them.
"""

from __future__ import annotations

import csv
import functools
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from midbench.envs.tasks import TASKS  # noqa: E402

from .compare import TaskComparison  # noqa: E402

SIGNIFICANT, OTHER, CONTROL = "#1b7837", "#8c8c8c", "#2166ac"


def plain_text(draw):
    """Agent, user and run names are anyone's strings: a picture draws them as typed, never as
    mathtext (``$x^{$`` would make the drawing raise, and a board's chart answer 500; issue 38)."""
    @functools.wraps(draw)
    def drawn(*args, **kwargs):
        with matplotlib.rc_context({"text.parse_math": False, "text.usetex": False}):
            return draw(*args, **kwargs)
    return drawn


@plain_text
def rr_bars(comparison: TaskComparison, path: str | Path) -> Path:
    """Horizontal bars of RR_blind with their intervals; significant agents green and starred. Where
    RR_blind is unstable (:attr:`TaskComparison.unstable`), the bars are mean returns from the task's
    r_min instead, and the title says why."""
    rows = comparison.rows[::-1]
    fig, ax = plt.subplots(figsize=(7, 0.35 * len(rows) + 1.5))
    y = np.arange(len(rows))
    colours = [CONTROL if r.agent == comparison.control else SIGNIFICANT if r.significant else OTHER for r in rows]
    if comparison.unstable:
        r_min = TASKS[comparison.task].r_min
        ax.barh(y, [r.mean_return - r_min for r in rows], left=r_min, color=colours)
        ax.axvline(r_min, color="black", linewidth=1)
        ax.set_xlabel(f"mean return (bars from the floor r_min = {r_min:g})")
        why = f"\nRR_blind is unstable ({_shortened(comparison.calibrate)} near r_min): mean return instead"
    else:
        ax.barh(y, [r.rr_blind for r in rows], color=colours)
        ax.errorbar([r.rr_blind for r in rows], y, xerr=[[r.rr_blind - r.rr_low for r in rows],
                                                          [r.rr_high - r.rr_blind for r in rows]],
                    fmt="none", ecolor="black", capsize=2, linewidth=0.8)
        ax.axvline(1.0, color="black", linestyle=":", linewidth=1)
        ax.set_xlabel("reward relative to blind (1 = blind), 95% bootstrap interval")
        why = ""
    ax.set_yticks(y, [_shortened(r.agent) + (" *" if r.significant else "") + (" (partial)" if r.partial else "")
                      for r in rows])
    for bar, row in zip(ax.patches, rows, strict=True):
        if row.partial:
            bar.set_hatch("//")
    ax.set_title(f"{comparison.task} {comparison.split}: * better than {comparison.control} "
                 f"(test {comparison.test}, BH Q = {comparison.q:g}){why}", fontsize=9)
    return _save(fig, path)


def read_curves(run_dir: str | Path) -> tuple[dict, dict[str, tuple[np.ndarray, np.ndarray]]]:
    """(config, {split: (frames, mean_return)}) of one run directory."""
    run_dir = Path(run_dir)
    config_path, curves_path = run_dir / "config.json", run_dir / "curves.csv"
    for required in (config_path, curves_path):
        if not required.is_file():
            raise ValueError(f"{run_dir} is not a run directory: it has no {required.name}")
    config = json.loads(config_path.read_text())
    curves: dict[str, list[tuple[float, float]]] = {}
    with curves_path.open() as f:
        for row in csv.DictReader(f):
            curves.setdefault(row["split"], []).append((float(row["frames"]), float(row["mean_return"])))
    return config, {s: tuple(np.array(c).T) for s, c in curves.items()}


@plain_text
def learning_curves(run_dirs: list[str | Path], path: str | Path, label=lambda config: config["agent"],
                    splits: tuple[str, ...] = ("train", "test"), levels: dict[str, float] | None = None) -> Path:
    """Train (solid) and test (dashed) return against frames, one colour per agent (or per
    ``label(config)``: e.g. agent and precision), averaged over its runs (seeds) at the frames they share;
    ``splits`` picks the curves, ``levels`` draws named horizontal lines (e.g. a threshold)."""
    by_agent: dict[str, list] = {}
    task = None
    for run_dir in run_dirs:
        config, curves = read_curves(run_dir)
        task = config.get("task", task)
        by_agent.setdefault(label(config), []).append(curves)
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for k, (agent, runs) in enumerate(sorted(by_agent.items())):
        colour = f"C{k % 10}"
        for split, style in (("train", "-"), ("test", "--")):
            if split not in splits:
                continue
            frames, mean = mean_curve([r[split] for r in runs if split in r])
            if frames is not None:
                ax.plot(frames, mean, style, color=colour, label=f"{agent} {split} ({len(runs)} seeds)")
    if task in TASKS and TASKS[task].goal_reaching:  # where a policy that never reaches the goal ends
        ax.axhline(TASKS[task].r_min, color="0.6", lw=0.8, ls=":", label=f"r_min ({TASKS[task].r_min:g})")
    for k, (name, value) in enumerate((levels or {}).items()):
        ax.axhline(value, color="black", lw=0.8, ls=(0, (4, 2 + k)), label=name)
    ax.set_xlabel("environment frames")
    ax.set_ylabel("mean episode return")
    ax.set_title(f"{task or ''}: " + " vs ".join({"train": "train (solid)", "test": "test buildings (dashed)"}[s]
                                                 for s in splits))
    ax.legend(fontsize=7)
    return _save(fig, path)


def aligned_curves(curves):
    """Curves ((frames, returns) pairs) at the frames they all have: (frames, one row a curve);
    (None, None) if there are none."""
    if not curves:
        return None, None
    shared = sorted(set.intersection(*(set(frames.tolist()) for frames, _ in curves)))
    if not shared:
        return None, None
    return np.array(shared), np.array([np.interp(shared, frames, returns) for frames, returns in curves])


def mean_curve(curves):
    """The mean of curves ((frames, returns) pairs) at the frames they all have; (None, None) if none."""
    frames, values = aligned_curves(curves)
    return (None, None) if frames is None else (frames, values.mean(axis=0))


@plain_text
def rank_scatter(ranks_a: dict[str, int], ranks_b: dict[str, int], task_a: str, task_b: str,
                 path: str | Path) -> Path:
    """Each agent's rank on task A (x) and task B (y); an agent near (1, 1) would be universal."""
    common = sorted(set(ranks_a) & set(ranks_b))
    fig, ax = plt.subplots(figsize=(5.5, 5.5))
    x, y = [ranks_a[a] for a in common], [ranks_b[a] for a in common]
    ax.scatter(x, y, color=CONTROL)
    for a, xa, ya in zip(common, x, y, strict=True):
        ax.annotate(a, (xa, ya), fontsize=7, xytext=(3, 3), textcoords="offset points")
    ax.plot([1], [1], marker="v", color="red", markersize=10, linestyle="none", label="a universal agent")
    ax.set_xlabel(f"rank on {task_a} (1 = best)")
    ax.set_ylabel(f"rank on {task_b} (1 = best)")
    ax.invert_xaxis()
    ax.invert_yaxis()
    ax.legend(fontsize=7)
    return _save(fig, path)


@plain_text
def building_scatter(returns: dict[str, dict[str, tuple[float, float]]], path: str | Path) -> Path:
    """One panel a task: each agent's mean return on the main test building (x) against its mean over
    the other test buildings (y); ``returns`` maps task -> agent -> (main, others)."""
    fig, axes = plt.subplots(1, len(returns), figsize=(5 * len(returns), 4.5), squeeze=False)
    for ax, (task, by_agent) in zip(axes[0], returns.items(), strict=True):
        for agent, (main, others) in by_agent.items():
            ax.scatter(main, others, color=CONTROL, s=12)
            ax.annotate(_shortened(agent.removeprefix("feature:")), (main, others), fontsize=6, xytext=(2, 2),
                        textcoords="offset points")
        ax.set_xlabel("mean return, main test building")
        ax.set_ylabel("mean return, the other test buildings")
        ax.set_title(task)
    return _save(fig, path)


@plain_text
def trajectories(pictures: list[tuple[np.ndarray, str]], title: str, path: str | Path) -> Path:
    """A grid of top-down episode pictures (the env's ``rgb_array`` render at episode end)."""
    columns = min(2, len(pictures))
    rows = -(-len(pictures) // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(6 * columns, 3.3 * rows), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, (image, caption) in zip(axes.ravel(), pictures, strict=False):
        ax.imshow(image)
        ax.set_title(caption, fontsize=8)
    fig.suptitle(title, fontsize=10)
    return _save(fig, path)


def _shortened(label: str, limit: int = 32) -> str:
    """Axis labels stay readable: a long name keeps its start and end."""
    return label if len(label) <= limit else label[:limit // 2 - 1] + "..." + label[-(limit // 2 - 2):]


def _save(fig, path):
    """Write the figure as PNG to ``path`` (a file path, or a binary file object) and close it; its
    bounding box holds every label and title, however long."""
    fig.tight_layout()
    if not hasattr(path, "write"):
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, format="png", bbox_inches="tight")
    plt.close(fig)
    return path
