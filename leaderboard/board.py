"""A task's ranking from its stored submissions (recomputed on every submission).

Each submission is one entry (its agent, submitter and seeds). Entries are ranked by RR_blind;
significance is a one-sided seed-aware test of every entry against the control (the reference
``scratch`` entry, or the first scratch submitted) with Benjamini-Hochberg across all the board's
entries at Q = 20 % (:func:`midbench.compare.compare_task`). Without a scratch or a blind entry
the board still ranks by mean return and says what is missing.
"""

from __future__ import annotations

import json

import numpy as np

from midbench import compare

Q = 0.2


def _episodes(metrics: dict) -> dict[int, list[dict]]:
    out = {}
    for seed, columns in metrics.items():
        n = len(columns["return"])
        out[int(seed)] = [{m: columns[m][i] for m in columns} for i in range(n)]
    return out


def _pick(rows: list[dict], agent: str, reference_user: str) -> dict | None:
    candidates = [r for r in rows if r["agent"] == agent]
    preferred = [r for r in candidates if r["user"] == reference_user]
    return (preferred or candidates or [None])[0]


def entry_key(row: dict) -> str:
    return f"#{row['id']}"


def compute_board(task: str, split: str, rows: list[dict], reference_user: str) -> dict:
    """The board of ``task``/``split`` as plain data (what the page and the JSON API show)."""
    entries = {entry_key(r): _episodes(json.loads(r["metrics"])) for r in rows}
    by_key = {entry_key(r): r for r in rows}
    control, calibrate = _pick(rows, "scratch", reference_user), _pick(rows, "blind", reference_user)
    notes = []
    if control is None or calibrate is None:
        missing = [name for name, row in (("scratch", control), ("blind", calibrate)) if row is None]
        notes.append(f"no {' or '.join(missing)} entry yet: no calibration or significance")
        ranked = sorted(entries, key=lambda k: -np.mean([np.mean([e["return"] for e in eps])
                                                         for eps in entries[k].values()]))
        table = [_row(by_key[k], None, entries[k]) for k in ranked]
    else:
        comparison = compare.compare_task(entries, task, split, entry_key(control), entry_key(calibrate), Q)
        notes += comparison.warnings
        table = [_row(by_key[r.agent], r, entries[r.agent]) for r in comparison.rows]
    for rank, row in enumerate(table, 1):
        row["rank"] = rank
    return {"task": task, "split": split, "q": Q, "control": entry_key(control) if control else None,
            "calibration": entry_key(calibrate) if calibrate else None, "entries": table, "notes": notes}


def _row(stored: dict, compared, episodes: dict) -> dict:
    returns = [e["return"] for eps in episodes.values() for e in eps]
    row = {"id": stored["id"], "agent": stored["agent"], "user": stored["user"], "seeds": sorted(episodes),
           "created": str(stored["created"])[:19], "mean_return": float(np.mean(returns))}
    if compared is None:
        return {**row, "rr_blind": None, "rr_low": None, "rr_high": None, "success": None, "spl": None,
                "coverage_m2": None, "p_value": None, "q_value": None, "significant": False, "note": ""}
    return {**row, "rr_blind": compared.rr_blind, "rr_low": compared.rr_low, "rr_high": compared.rr_high,
            "success": compared.success, "spl": compared.spl, "coverage_m2": compared.coverage_m2,
            "p_value": compared.p_value, "q_value": compared.q_value, "significant": compared.significant,
            "note": compared.note}
