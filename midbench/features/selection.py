"""Max-coverage feature selection (paper, "A Covering Set for Mid-Level Perception", and its
supplement, "Mid-Level Perception Module with Feature Interactions").

Find the smallest covering distance delta for which at most k features cover every target: each
target has a transfer of distance <= delta whose sources are all selected. For one delta this is
a binary integer program, solved with pulp through HiGHS (highspy; pulp 4 no longer ships CBC);
delta is found by binary search over the distinct transfer distances, since the size of the
minimum cover never grows as delta grows.

The program (the supplement's, which contains the main text's as the case of one-source transfers):

    minimize   M * sum_f x_f + sum_e d_e y_e
    subject to |sources(e)| y_e - sum_{f in sources(e)} x_f <= 0   for every transfer e with d_e <= delta
               sum_{e : target(e) = t} y_e = 1                      for every target t
               x, y binary

x_f selects feature f, y_e uses transfer e. M exceeds any total distance, so the cover is as
small as possible first; among the smallest, the total distance of the chosen transfers is the
least (a deterministic tie-break the paper leaves open). The binary search only asks whether k
features suffice; with one-source transfers it asks that of the main text's smaller program,
``minimize 1'x subject to: every target has a selected source within delta``.
"""

from __future__ import annotations

import itertools
import os
import sys
from contextlib import contextmanager
from dataclasses import dataclass

import pulp

from .affinity import Transfer


@dataclass
class Selection:
    features: tuple[str, ...]
    delta: float  # the covering distance: the largest distance of a chosen transfer
    cover: dict[str, Transfer]  # target -> the transfer that covers it


@contextmanager
def _native_stdout_silenced():
    """HiGHS prints its banner from C to file descriptor 1, even with msg=False; keep stdout clean
    (``select-features --json`` must print JSON only)."""
    sys.stdout.flush()
    saved, devnull = os.dup(1), os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    try:
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def _solver():
    solver = pulp.HiGHS(msg=False)
    if not solver.available():
        raise RuntimeError("the HiGHS solver is not available: install highspy (pip install highspy)")
    return solver


def _binary(problem, name):
    """A binary variable, the way pulp 4 wants it (``add_variable``) and pulp 3 allows it."""
    if hasattr(problem, "add_variable"):
        return problem.add_variable(name, cat="Binary")
    return pulp.LpVariable(name, cat="Binary")


def min_cover(transfers: list[Transfer], candidates: list[str], targets: list[str], delta: float):
    """The smallest cover using transfers of distance <= ``delta``, or None if there is none."""
    edges = [e for e in transfers if e.distance <= delta and set(e.sources) <= set(candidates)]
    if any(not any(e.target == t for e in edges) for t in targets):
        return None
    problem = pulp.LpProblem("max_coverage", pulp.LpMinimize)
    x = {f: _binary(problem, f"x{i}") for i, f in enumerate(candidates)}
    y = [_binary(problem, f"y{i}") for i in range(len(edges))]
    big = len(targets) + 1.0  # distances are at most 1
    problem += big * pulp.lpSum(x.values()) + pulp.lpSum(e.distance * y[i] for i, e in enumerate(edges))
    for i, e in enumerate(edges):
        problem += len(e.sources) * y[i] - pulp.lpSum(x[s] for s in e.sources) <= 0
    for t in targets:
        problem += pulp.lpSum(y[i] for i, e in enumerate(edges) if e.target == t) == 1
    with _native_stdout_silenced():
        problem.solve(_solver())
    if pulp.LpStatus[problem.status] != "Optimal":
        return None
    features = tuple(f for f in candidates if x[f].value() > 0.5)
    cover = {e.target: e for i, e in enumerate(edges) if y[i].value() > 0.5}
    return Selection(features, max((e.distance for e in cover.values()), default=0.0), cover)


def _covers_with_at_most(transfers, candidates, targets, delta, k) -> bool:
    """Is there a cover of at most k features at ``delta``? With one-source transfers only, this is
    the main text's set-cover program over the features alone, much smaller than the full one."""
    edges = [e for e in transfers if e.distance <= delta and set(e.sources) <= set(candidates)]
    if any(len(e.sources) > 1 for e in edges):
        cover = min_cover(transfers, candidates, targets, delta)
        return cover is not None and len(cover.features) <= k
    sources_of = {t: {e.sources[0] for e in edges if e.target == t} for t in targets}
    if any(not sources for sources in sources_of.values()):
        return False
    problem = pulp.LpProblem("set_cover", pulp.LpMinimize)
    x = {f: _binary(problem, f"x{i}") for i, f in enumerate(candidates)}
    problem += pulp.lpSum(x.values())
    for sources in sources_of.values():
        problem += pulp.lpSum(x[s] for s in sources) >= 1
    with _native_stdout_silenced():
        problem.solve(_solver())
    return pulp.LpStatus[problem.status] == "Optimal" and pulp.value(problem.objective) <= k + 0.5


def select(transfers: list[Transfer], candidates: list[str], targets: list[str], k: int) -> Selection:
    """The cover of at most ``k`` features with the smallest covering distance."""
    if not isinstance(k, int) or k < 1:
        raise ValueError(f"k {k!r} is not allowed; allowed: an integer of at least 1")
    deltas = sorted({e.distance for e in transfers})
    lo, hi, found = 0, len(deltas) - 1, None
    while lo <= hi:  # the smallest index whose minimum cover has at most k features
        mid = (lo + hi) // 2
        if _covers_with_at_most(transfers, candidates, targets, deltas[mid], k):
            found, hi = mid, mid - 1
        else:
            lo = mid + 1
    if found is None:
        raise ValueError(f"no {k} features cover every target with the transfers given")
    return min_cover(transfers, candidates, targets, deltas[found])


def brute_force_delta(transfers: list[Transfer], candidates: list[str], targets: list[str], k: int) -> float:
    """The optimal covering distance by trying every set of at most k features (for tests)."""
    best = float("inf")
    for size in range(1, k + 1):
        for chosen in itertools.combinations(candidates, size):
            chosen = set(chosen)
            worst = 0.0
            for t in targets:
                usable = [e.distance for e in transfers if e.target == t and set(e.sources) <= chosen]
                worst = max(worst, min(usable, default=float("inf")))
            best = min(best, worst)
    return best
