"""A task's ranking from its stored submissions (recomputed on every submission).

Each submission is one entry (its agent, submitter and seeds), named ``<agent> (#<id>)``. The
calibration (blind) and the control (scratch) come only from the benchmark's reference entries
(submitted by the store's reference user from ``baselines/reference``): a submitter's own entry
named ``blind`` or ``scratch`` is just an entry and never sets anyone's RR_blind or significance.
With a reference blind, every entry gets RR_blind with its interval and entries are ranked by it
(:func:`midbench.compare.compare_task`); with a reference scratch as well, every other entry is
tested against it (one-sided, seed-aware) with Benjamini-Hochberg across the board's entries at
Q = 20 %. What cannot be computed yet is said in plain words in ``notes``.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np

from midbench import compare
from midbench.envs.buildings import CHALLENGE  # the split the server evaluates agents on itself (verified)
from midbench.results import frozen_episode_count

Q = 0.2
REFERENCE_USER = "midbench-baselines"  # the store's own user: it stores baselines/reference, nobody logs in as it
FORMAT = 7  # of the board data (4: an entry's encoder card; 5: verified entries and the test-challenge gap;
# 6: rr_unstable; 7: entries whose seeds are one sample set apart); a store recomputes boards of another
# format on opening
COUNTERPART = {"test": CHALLENGE, CHALLENGE: "test"}  # the split an entry's gap is measured against
METRICS = ("success", "spl", "coverage_m2")


def _episodes(metrics: dict) -> dict[int, list[dict]]:
    out = {}
    for seed, columns in metrics.items():
        n = len(columns["return"])
        out[int(seed)] = [{m: columns[m][i] for m in columns} for i in range(n)]
    return out


def _reference(rows: list[dict], agent: str, reference_user: str) -> dict | None:
    """The reference entry of ``agent`` (the first, if the reference results hold several; never one
    whose seeds are one sample)."""
    return next((r for r in rows if r["agent"] == agent and r["user"] == reference_user and not r.get("one_sample")),
                None)


def entry_key(row: dict) -> str:
    return f"{row['agent']} (#{row['id']})"


def _mean(episodes: dict[int, list[dict]], metric: str) -> float | None:
    values = [e[metric] for eps in episodes.values() for e in eps if e.get(metric) is not None]
    return float(np.mean(values)) if values else None


def compute_board(task: str, split: str, rows: list[dict], reference_user: str,
                  counterparts: dict[tuple[str, str], float] | None = None) -> dict:
    """The board of ``task``/``split`` as plain data (what the page and the JSON API show).
    ``counterparts``: the mean return of each (submitter, agent) on the other split of
    :data:`COUNTERPART` (test for a challenge board, challenge for a test board), for the gap."""
    entries = {entry_key(r): _episodes(json.loads(r["metrics"])) for r in rows}
    by_key = {entry_key(r): r for r in rows}
    frozen = frozen_episode_count(task, split)
    missing = {k: note for k, seeds in entries.items() if (note := compare.partial_note(seeds, frozen))}
    # seeds that are one sample, stored before the store refused them (Store's one_sample table): shown
    # like a local store's partial smoke tests (Store.submit's allow_partial), after every other entry,
    # never tested, and never the control or the calibration
    alike = {entry_key(r): r["one_sample"] for r in rows if r.get("one_sample")}
    partial = set(missing) | set(alike)
    control, calibrate = _reference(rows, "scratch", reference_user), _reference(rows, "blind", reference_user)
    notes = []
    notes += [f"The reference {agent} entry (#{r['id']}) is set apart: {r['one_sample']}; fix the reference results."
              for agent in ("scratch", "blind") for r in rows
              if r["agent"] == agent and r["user"] == reference_user and r.get("one_sample")]
    if calibrate is None:
        notes.append("No reference blind entry yet: RR_blind divides by the benchmark's own blind agent's reward, so "
                     "there is no calibration and no significance; entries are ranked by mean return until the "
                     "reference results include blind.")
        ranked = sorted(entries, key=lambda k: (k in partial, -np.mean([np.mean([e["return"] for e in eps])
                                                                         for eps in entries[k].values()])))
        table = [_row(by_key[k], None, entries[k], note=missing.get(k, "")) for k in ranked]
    else:
        against = entry_key(control) if control is not None else entry_key(calibrate)
        apart = partial - {against, entry_key(calibrate)}  # the reference entries calibrate and control all the same
        comparison = compare.compare_task({k: v for k, v in entries.items() if k not in apart}, task, split, against,
                                          entry_key(calibrate), Q)
        rows = comparison.rows + _partial_rows(entries, apart, task, split, against, entry_key(calibrate))
        table = [_row(by_key[r.agent], r, entries[r.agent], tested=control is not None and r.agent not in apart)
                 for r in rows]
        if control is None:
            notes.append("No reference scratch entry yet: RR_blind is computed, but the significance tests (each "
                         "entry against the benchmark's own scratch agent) wait for the reference results to "
                         "include scratch.")
        else:
            notes += comparison.warnings
    for rank, row in enumerate(table, 1):
        row["rank"] = rank
        row["note"] = "; ".join(filter(None, [row["note"], alike.get(row["key"])]))
        row["reference"] = row["user"] == reference_user  # the benchmark's own entry; the others are self-reported
        row["verified"] = split == CHALLENGE  # the server ran the agent itself
        _add_gap(row, split, (counterparts or {}).get((row["user"], row["agent"])))
        _finite_or_none(row)
    return {"format": FORMAT, "task": task, "split": split, "q": Q,
            "control": entry_key(control) if control else None,
            "calibration": entry_key(calibrate) if calibrate else None, "entries": table, "notes": notes,
            "rr_unstable": calibrate is not None and comparison.unstable}


def _partial_rows(entries: dict, partial: set[str], task: str, split: str, control: str, calibrate: str) -> list:
    """The partial entries' rows: RR_blind beside the complete entries, no test (never a claim)."""
    if not partial:
        return []
    keep = partial | {control, calibrate}
    beside = compare.compare_task({k: v for k, v in entries.items() if k in keep}, task, split, control, calibrate, Q)
    return [replace(r, p_value=None, q_value=None, significant=False) for r in beside.rows if r.agent in partial]


def _add_gap(row: dict, split: str, other: float | None) -> None:
    """The entry's mean return on the counterpart split and the gap test - challenge (positive: the
    agent does better on the test buildings it could tune to than on buildings nobody has seen)."""
    row["counterpart_return"], row["gap"] = other, None
    if other is not None:
        test, challenge = (row["mean_return"], other) if split == "test" else (other, row["mean_return"])
        row["gap"] = test - challenge


def _finite_or_none(row: dict) -> None:
    """A derived number that is not finite (a blind mean at r_min divides by zero) is shown as not
    computable, and the board stays valid JSON."""
    blanked = [k for k, v in row.items() if isinstance(v, float) and not math.isfinite(v)]
    for key in blanked:
        row[key] = None
    if blanked:
        row["note"] = "; ".join(filter(None, [row["note"], f"not computable: {', '.join(blanked)}"]))


def _encoder_summary(data: str | None) -> dict | None:
    """An attached encoder card as the board shows it (self-reported): its name and parameters."""
    if not data:
        return None
    card = json.loads(data)
    return {"name": card["name"], "parameters": card["parameters"]}


def _row(stored: dict, compared, episodes: dict, tested: bool = False, note: str = "") -> dict:
    returns = [e["return"] for eps in episodes.values() for e in eps]
    seed_means = {seed: float(np.mean([e["return"] for e in eps])) for seed, eps in sorted(episodes.items())}
    row = {"id": stored["id"], "key": entry_key(stored), "agent": stored["agent"], "user": stored["user"],
           "seeds": sorted(episodes), "episodes": len(returns), "created": str(stored["created"])[:16],
           "mean_return": float(np.mean(returns)), "seed_mean_returns": list(seed_means.values()),
           **{m: _mean(episodes, m) for m in METRICS},
           "rr_blind": None, "rr_low": None, "rr_high": None, "p_value": None, "q_value": None,
           "significant": False, "note": note, "curves": bool(stored.get("has_curves")),
           "encoder": _encoder_summary(stored.get("encoder"))}
    if compared is not None:
        row.update(rr_blind=compared.rr_blind, rr_low=compared.rr_low, rr_high=compared.rr_high, note=compared.note)
        if tested:
            row.update(p_value=compared.p_value, q_value=compared.q_value, significant=compared.significant)
    return row
