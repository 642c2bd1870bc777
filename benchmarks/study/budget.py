"""What the study costs: core-hours projected from measured runs, and what is already spent.

    python3 benchmarks/study/budget.py [ZOO] [--measured DIR ...] [--spent DIR ...] [--done RUNS]
    python3 benchmarks/study/budget.py --clock STARTED --workers N     # run.sh: the sweep's clock

For each task of the zoo file (default ``study.yaml``), the cost of one run is built from the
study's own finished runs of that task (``--done``, default the committed copies under ``runs/``)
once it has any, and before that from the ``--measured`` runs (default: study-2.1's searches, as
``report.py`` keeps them in ``search_2.1/`` and ``search_2.1_at_F/``; the pilot's kept files have no
results to price an episode from), each figure a median over them (over the runs of the same
``cost_family`` once there are any: a single feature, scratch and a set of four features train at
different speeds):

- training: frames x (training seconds - test-curve seconds) / frames of the measured runs;
- test curves: the measured seconds per curve point x the run's points (frames / eval_every + 1);
- final evaluation: the measured seconds per episode scored x the episodes the run scores (every
  frozen episode of each split of ``final_split``).

``random_actions`` trains nothing and has no curve. Every figure is wall seconds of one torch
thread with a second process beside it (as the study runs), so the sum is core-seconds. ``--spent``
adds up ``compute.json`` under the given directories (the search and pilot: what the budget has
already paid); what the study's own runs under ``--done`` have spent so far is counted apart, with
the runs trained again for a lost checkpoint (``retrained.json``, reference.py). The median rates
price every run as if on one machine; the expected cost of the study is therefore what its finished
runs spent, on whatever machines they trained on, plus the runs still to go at this machine's rates.

A run's seconds leave out the work that never became a kept run: the part of a run in flight since
its last checkpoint when a sweep was stopped, a whole run in flight on a machine that went away, a
core left idle. So ``run.sh`` also keeps the sweep's own clock in ``runs/sweeps.csv`` (one row per
start of a sweep: when it started and was last seen running, its workers, and the kept runs' spent
seconds then; a sweep started by hand enters itself with ``--clock``), and the table sets wall
clock x cores against what the kept runs hold.
"""

from __future__ import annotations

import argparse
import csv
import functools
import json
import statistics
import sys
from collections import defaultdict
from datetime import datetime, timezone
from pathlib import Path

from midbench.baselines.config import run_directory
from midbench.baselines.sweep import is_finished, load_zoo
from midbench.evaluate import plan_chunks

sys.path.insert(0, str(Path(__file__).parent))  # the study's sibling scripts
from reference import EXTRA_RUNS, EXTRA_SEEDS, runs_to_add, seed_list  # noqa: E402

HERE = Path(__file__).parent
# The runs a task's costs are measured on until the study has its own: study-2.1's searches (report.py keeps
# their runs' small files); and what the budget paid outside the study's runs: the pilot, the searches and the
# runs set aside (study runs left out of the study, PROTOCOL.md). study-2.0's pilot, search and set-aside runs
# (the earlier defaults) were removed with it.
MEASURED = [HERE / "search_2.1", HERE / "search_2.1_at_F"]
SPENT = [HERE / "pilot_2.1", HERE / "search_2.1", HERE / "search_2.1_at_F", HERE / "set_aside"]
SWEEPS = HERE / "runs" / "sweeps.csv"
SWEEP_FIELDS = ("started", "until", "workers", "kept_seconds_at_start", "kept_seconds_until")
TIME = "%Y-%m-%dT%H:%M:%SZ"  # the clock's times, UTC
BUDGET_CORE_HOURS = 120.0  # issue 37 (study-2.1; study-2.0 had 40, issue 12)


def _runs(directories) -> list[tuple[dict, dict, int]]:
    """(config, wall seconds, episodes its final evaluation scored, every split) of each run directory
    under ``directories``."""
    found = []
    for directory in directories:
        for compute in sorted(Path(directory).rglob("compute.json")):
            config = json.loads((compute.parent / "config.json").read_text())
            episodes = sum(len(json.loads(results.read_text())["episodes"])
                           for results in compute.parent.glob("results_*.json"))
            found.append((config, json.loads(compute.read_text())["wall_seconds"], episodes))
    return found


def run_kernels(document: dict) -> str:
    """What a run's config.json says its bf16 products ran in (midbench.precision): ``onednn`` or
    ``float32 on bf16 values``; runs recorded before the key existed trained on AMX (``cpu_bf16``)."""
    compute = document.get("compute", {})
    if compute.get("precision", "fp32") != "bf16":
        return "fp32"
    hardware = compute.get("hardware", {})
    return hardware.get("bf16_kernels") or ("onednn" if hardware.get("cpu_bf16") else "torch's bf16 fallback")


KERNEL_NAMES = {"onednn": "oneDNN's bf16 kernels", "float32 on bf16 values": "float32 kernels on bf16 values"}


def machine_kind(document: dict) -> str:
    """The kind of machine a run's config.json says it trained on: the kernels its bf16 products ran in
    (``run_kernels``) and the CPU unit under them. oneDNN's bf16 kernels run on AMX and on AVX-512's
    bf16 instructions (runs recorded before 2026-12-23 took them, emulated, on any AVX-512 too), and
    float32 kernels on AVX2 and on AVX-512 without bf16 instructions, at different speeds, so the unit
    tells them apart."""
    kernels = run_kernels(document)
    hardware = document.get("compute", {}).get("hardware", {})
    unit = "AMX" if hardware.get("cpu_amx") else hardware.get("cpu_capability", "an unrecorded CPU")
    if unit.startswith("AVX512") and hardware.get("cpu_bf16") is False:
        unit += " without bf16 instructions"
    return f"{KERNEL_NAMES.get(kernels, kernels)} on {unit}"


def cost_family(agent: str) -> str:
    """The agents that cost alike: every single feature one family, each other agent its own (a set
    of k features costs with k)."""
    return "feature" if agent.startswith("feature:") else agent


def _rates(runs: list[tuple[dict, dict, int]]) -> dict[str, float]:
    curve = [s.get("test_curve_evaluation", 0.0) for _, s, _ in runs]
    return {"frame": statistics.median((s["training"] - t) / c["frames"]
                                       for (c, s, _), t in zip(runs, curve, strict=True)),
            "curve_point": statistics.median(t / (c["frames"] // c["eval_every"] + 1)
                                             for (c, _, _), t in zip(runs, curve, strict=True)),
            "episode": statistics.median(s["final_evaluation"] / e for _, s, e in runs),
            "measured_runs": len(runs)}


def unit_costs(measured, machine: str | None = None) -> dict[str, dict]:
    """Per task: seconds per training frame, per test-curve point and per episode scored (of the runs
    on one kind of machine, ``machine_kind``, when ``machine`` is given), over all its measured runs and,
    under ``families``, over each ``cost_family``'s (a run is priced at its family's rates once it has any)."""
    by_task = defaultdict(list)
    for config, seconds, episodes in _runs(measured):
        if machine is not None and machine_kind(config) != machine:
            continue
        if config["agent"] != "random_actions" and episodes:
            by_task[config["task"]].append((config, seconds, episodes))
    costs = {}
    for task, runs in by_task.items():
        families = defaultdict(list)
        for run in runs:
            families[cost_family(run[0]["agent"])].append(run)
        costs[task] = {**_rates(runs), "families": {family: _rates(rs) for family, rs in families.items()}}
    return costs


@functools.cache
def _episodes_scored(task: str, split: str, episodes_per_building: int | None) -> int:
    """The episodes a final evaluation of one seed scores (the frozen lists, read once a process)."""
    return sum(len(c.indices) for c in plan_chunks(task, split, [0], episodes_per_building=episodes_per_building))


def run_cost(config, costs: dict) -> dict[str, float]:
    """Projected core-seconds of one run of the zoo, by phase."""
    unit = costs[config.task].get("families", {}).get(cost_family(config.agent)) or costs[config.task]
    episodes = sum(_episodes_scored(config.task, split, config.final_episodes) for split in config.final_splits)
    trains = config.agent != "random_actions"
    return {"training": trains * config.frames * unit["frame"],
            "test_curves": trains * (config.frames // config.eval_every + 1) * unit["curve_point"],
            "final_evaluation": episodes * unit["episode"]}


def run_seconds(seconds: dict) -> float:
    """A run's core-seconds from its ``compute.json``: training (its test curves are inside it, and
    also counted apart) and the final evaluation."""
    return seconds.get("training", 0.0) + seconds.get("final_evaluation", 0.0)


def spent_seconds(directories) -> float:
    """Every run's ``compute.json``, and the runs trained again for a lost checkpoint (``retrained.json``:
    the seconds of the run whose files were not kept)."""
    retrained = sum(run_seconds(json.loads(path.read_text())["extra_wall_seconds"])
                    for directory in directories for path in Path(directory).rglob("retrained.json"))
    return sum(run_seconds(seconds) for _, seconds, _ in _runs(directories)) + retrained


def clock(started: str, workers: int, kept: Path, sweeps: Path = SWEEPS) -> dict:
    """Record in ``sweeps`` that the sweep started at ``started`` (ISO time, UTC) runs now with
    ``workers``, and what the kept runs under ``kept`` hold; its row."""
    rows = read_sweeps(sweeps)
    now, spent = datetime.now(timezone.utc).strftime(TIME), f"{spent_seconds([kept]):.1f}"
    row = next((r for r in rows if r["started"] == started), None)
    if row is None:
        row = {"started": started, "workers": str(workers), "kept_seconds_at_start": spent}
        rows.append(row)
    row.update(until=now, kept_seconds_until=spent)
    sweeps.parent.mkdir(parents=True, exist_ok=True)
    with sweeps.open("w", newline="") as f:
        writer = csv.DictWriter(f, SWEEP_FIELDS)
        writer.writeheader()
        writer.writerows(rows)
    return row


def read_sweeps(sweeps: Path = SWEEPS) -> list[dict]:
    if not sweeps.is_file():
        return []
    with sweeps.open(newline="") as f:
        return list(csv.DictReader(f))


def _seconds_between(start: str, end: str) -> float:
    return (datetime.strptime(end, TIME) - datetime.strptime(start, TIME)).total_seconds()


def clock_summary(rows: list[dict]) -> str:
    """Wall clock x cores of the sweeps in ``rows`` against the seconds their kept runs gained."""
    if not rows:
        return "No sweep clock yet (runs/sweeps.csv: run.sh keeps it)."
    paid = sum(_seconds_between(r["started"], r["until"]) * int(r["workers"]) for r in rows)
    kept = float(rows[-1]["kept_seconds_until"]) - float(rows[0]["kept_seconds_at_start"])
    return (f"The sweep's clock (runs/sweeps.csv, {len(rows)} sweep start(s) since {rows[0]['started']}): "
            f"{paid / 3600:.1f} core-hours of wall clock x workers, of which the runs that landed hold "
            f"{kept / 3600:.1f}{f' ({kept / paid:.0%})' if paid else ''}; the rest is work lost to stops, idle cores "
            "and runs set aside. "
            "(A run that lands in a later start counts there.)")


def task_costs(measured, done: Path) -> dict[str, dict]:
    """unit_costs per task from the study's own runs where it has some, else from ``measured``; per
    family, the study's where it has runs of the family, else the measured runs' (the pilot's scratch
    prices the study's scratch until the study has one)."""
    costs = {task: {**unit, "source": "measured"} for task, unit in unit_costs(measured).items()}
    for task, unit in unit_costs([done]).items():
        families = {**costs.get(task, {}).get("families", {}), **unit["families"]}
        costs[task] = {**unit, "families": families, "source": "study"}
    return costs


def table(zoo: Path, measured, spent, done: Path) -> str:
    runs = load_zoo(zoo)
    costs = task_costs(measured, done)
    missing = sorted({r.task for r in runs} - set(costs))
    if missing:
        raise SystemExit(f"no measured runs of {', '.join(missing)} under {', '.join(map(str, measured)) or '(none)'}, "
                         f"nor study runs under {done}, to price them from: give --measured DIR ... with finished "
                         "runs of those tasks (e.g. study-2.1's search: report.py keeps them in "
                         "benchmarks/study/search_2.1/); study-2.0's pilot and search runs were removed (PROTOCOL.md)")
    lines = [f"# What {zoo.name} costs (core-hours, projected per task from the runs in 'from')", "",
             "| task | runs | from | s / frame | s / curve point | s / episode | training | test curves | "
             "final evaluations | total |", "|---|---|---|---|---|---|---|---|---|---|"]
    total = defaultdict(float)
    for task in dict.fromkeys(r.task for r in runs):
        phases = defaultdict(float)
        task_runs = [r for r in runs if r.task == task]
        for config in task_runs:
            for phase, seconds in run_cost(config, costs).items():
                phases[phase] += seconds
        for phase, seconds in phases.items():
            total[phase] += seconds
        unit = costs[task]
        source = f"{unit['measured_runs']} {'study' if unit['source'] == 'study' else 'pilot/search'} runs"
        lines.append(f"| {task} | {len(task_runs)} | {source} | {unit['frame']:.4f} | {unit['curve_point']:.1f} | "
                     f"{unit['episode']:.2f} | {phases['training'] / 3600:.1f} | {phases['test_curves'] / 3600:.1f} | "
                     f"{phases['final_evaluation'] / 3600:.1f} | {sum(phases.values()) / 3600:.1f} |")
    pending = pending_seconds(runs, costs)
    study = (sum(total.values()) + pending) / 3600
    already = spent_seconds(spent) / 3600
    lines += [f"| all | {len(runs)} | | | | | {total['training'] / 3600:.1f} | {total['test_curves'] / 3600:.1f} | "
              f"{total['final_evaluation'] / 3600:.1f} | {sum(total.values()) / 3600:.1f} |", "",
              f"{top_three_line(runs, pending)} The study at these rates, every run priced as if on one machine: "
              f"{study:.1f} core-hours.", "",
              f"Spent outside the study's runs (search, pilot, runs set aside; `compute.json`): {already:.1f} "
              "core-hours.", "",
              expected_cost(runs, costs, done, already, this_machine(runs)), "",
              *by_machine(runs, costs, done), clock_summary(read_sweeps())]
    return "\n".join(lines) + "\n"


def top_three_line(runs, pending: float) -> str:
    """Whether the top three's extra seeds are still to be added (and what they would cost) or in the file."""
    seeds = seed_list(EXTRA_SEEDS)
    to_choose = tasks_to_choose(runs)
    if not to_choose:
        return f"The top three features' seeds {seeds} are in the file (top_three.py): the table holds them."
    return (f"Not in the file yet: the top three features' seeds {seeds} of {', '.join(to_choose)}, "
            f"{EXTRA_RUNS} runs a task: {pending / 3600:.1f} core-hours more.")


def tasks_to_choose(runs) -> dict[str, list]:
    """Each task whose top three top_three.py has still to add (:func:`reference.runs_to_add`): its runs."""
    by_task = {task: [r for r in runs if r.task == task] for task in dict.fromkeys(r.task for r in runs)}
    return {task: task_runs for task, task_runs in by_task.items() if runs_to_add(task_runs, task)}


def pending_seconds(runs, rates: dict) -> float:
    """Projected core-seconds of the runs top_three.py will add (the top three's extra seeds), priced
    as one of the task's feature runs; none once the choice is in the zoo file."""
    return sum(EXTRA_RUNS * sum(run_cost(next(r for r in task_runs if r.agent.startswith("feature:")), rates).values())
               for task_runs in tasks_to_choose(runs).values())


def this_machine(runs) -> str:
    """``machine_kind`` of this machine for the zoo's precision, as its runs' config.json would record it."""
    from midbench.precision import hardware

    return machine_kind({"compute": {"precision": runs[0].precision, "hardware": hardware()}})


def expected_cost(runs, costs: dict, done: Path, already: float, machine: str | None = None) -> str:
    """What the study will really cost: what its finished runs spent, on whatever machines they trained
    on, plus the runs still to go at the rates of ``machine`` (a ``machine_kind``; default the median
    ``costs``). The median rates price every run as if on one machine, which is wrong for the runs
    already paid for on slower or faster ones."""
    finished = [is_finished(config, done) for config in runs]
    landed = [config for config, done_ in zip(runs, finished, strict=True) if done_]
    left = [config for config, done_ in zip(runs, finished, strict=True) if not done_]
    priced = sum(sum(run_cost(config, costs).values()) for config in landed) / 3600
    spent = spent_seconds([_directory(done, config) for config in landed]) / 3600
    rates = {**costs, **unit_costs([done], machine)} if machine else costs
    to_go = (sum(sum(run_cost(config, rates).values()) for config in left) + pending_seconds(runs, rates)) / 3600
    total = spent + to_go
    where = f"the rates of {machine}" if machine else "the median rates of the study's runs"
    return (f"Expected cost of the study: the {spent:.1f} core-hours its {len(landed)} finished runs spent (the "
            f"median rates of the study's runs price them at {priced:.1f}: the difference is the machines they "
            f"trained on), plus {to_go:.1f} for the {len(left)} runs of the file still to go and the top three's "
            f"seeds not in it yet, at {where}: **{total:.1f} core-hours**. With search, pilot and runs set aside: "
            f"**{total + already:.1f}, {(total + already) / BUDGET_CORE_HOURS:.2f} x the budget of "
            f"{BUDGET_CORE_HOURS:g}**.")


def _directory(done: Path, config) -> Path:
    return run_directory(done, config.task, config.agent, config.seed, config.variant)


def spent_by_machine(runs, costs: dict, done: Path) -> str:
    """What the finished runs trained on each kind of machine spent, against what the median rates
    (``costs``) price them at: where the expected cost and the median projection part."""
    by_kind = defaultdict(list)
    for config in runs:
        if is_finished(config, done):
            recorded = json.loads((_directory(done, config) / "config.json").read_text())
            by_kind[machine_kind(recorded)].append(config)
    parts = []
    for kind, configs in sorted(by_kind.items()):
        spent = spent_seconds([_directory(done, c) for c in configs]) / 3600
        priced = sum(sum(run_cost(c, costs).values()) for c in configs) / 3600
        parts.append(f"{kind}: {len(configs)} finished, spent {spent:.1f}, priced at {priced:.1f}")
    return "The finished runs by machine, core-hours spent against the median rates' price: " + "; ".join(parts) + "."


def by_machine(runs, costs: dict, done: Path) -> list[str]:
    """Each kind of machine's unit costs (the study's runs grouped by ``machine_kind``) and what the
    runs still to go cost at its rates (a task without runs of that kind: at ``costs``)."""
    kinds = sorted({machine_kind(c) for c, _, _ in _runs([done]) if c["agent"] != "random_actions"})
    if not kinds:
        return []
    left = [config for config in runs if not is_finished(config, done)]
    lines = ["By the kind of machine the study's runs trained on (`compute.hardware`: the kernels of the bf16 "
             "products, on the CPU's matrix or vector unit):", "",
             "| machine | task | runs | s / frame | s / curve point | s / episode |",
             "|---|---|---|---|---|---|"]
    remaining = []
    for kind in kinds:
        measured = unit_costs([done], kind)
        for task, unit in measured.items():
            lines.append(f"| {kind} | {task} | {unit['measured_runs']} | {unit['frame']:.4f} | "
                         f"{unit['curve_point']:.1f} | {unit['episode']:.2f} |")
        rates = {**costs, **measured}
        hours = sum(sum(run_cost(config, rates).values()) for config in left) / 3600
        remaining.append(f"{hours:.1f} core-hours at the rates of {kind}")
    return lines + ["", spent_by_machine(runs, costs, done), "",
                    f"The {len(left)} runs of the file still to go: " + ", ".join(remaining)
                    + " (a task with no run of a kind at the study's rates above).", ""]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("zoo", type=Path, nargs="?", default=HERE / "study.yaml")
    parser.add_argument("--measured", type=Path, nargs="+", default=MEASURED,
                        help="finished runs to measure each task's costs on until the study has its own")
    parser.add_argument("--spent", type=Path, nargs="+", default=SPENT,
                        help="runs outside the study whose compute the budget has paid (search, pilot, set aside)")
    parser.add_argument("--done", type=Path, default=HERE / "runs",
                        help="the study's finished runs (its --out directory, or the committed copies)")
    parser.add_argument("--clock", metavar="STARTED", help="record the sweep started at STARTED as running now")
    parser.add_argument("--workers", type=int, default=2, help="with --clock: the sweep's workers")
    args = parser.parse_args()
    if args.clock:
        clock(args.clock, args.workers, args.done)
        return
    print(table(args.zoo, args.measured, args.spent, args.done), end="")


if __name__ == "__main__":
    main()
