"""Closed simulators of split buildings, kept for reuse within one process.

pybullet 3.2.7 keeps every Python vertex and index list given to ``createCollisionShape`` alive
for the life of the process (about 0.1 MiB a building, never freed by ``disconnect``), and a new
simulator costs 0.1-0.25 s (collision shapes, navigable floor). So an environment on a building
of a split hands its simulator back here on ``close``, and the next environment with the same
key (task, building, resolution, renderer) takes it instead of building one. Nothing in a
simulator moves but the agent, which is placed before every query, and the crate, which
:func:`take` puts back out of the way; a reused simulator renders and collides exactly as a new
one (tested). Mesh-file buildings are never pooled: the file may change between two opens.
"""

from __future__ import annotations

from collections import OrderedDict

from .simulator import Simulator

IDLE_LIMIT = 16  # idle simulators kept per process, least recently returned closed first

_idle: OrderedDict[tuple, list[Simulator]] = OrderedDict()


def take(key: tuple) -> Simulator | None:
    """An idle simulator made for ``key``, reset to how a new one starts; None when there is none."""
    sims = _idle.get(key)
    if not sims:
        return None
    sim = sims.pop()
    if not sims:
        del _idle[key]
    sim.park_crate()
    return sim


def give_back(key: tuple, sim: Simulator) -> None:
    """Keep ``sim`` for the next :func:`take` of ``key``; close the oldest beyond :data:`IDLE_LIMIT`."""
    _idle.setdefault(key, []).append(sim)
    _idle.move_to_end(key)
    while idle_count() > IDLE_LIMIT:
        oldest = next(iter(_idle))
        _idle[oldest].pop(0).close()
        if not _idle[oldest]:
            del _idle[oldest]


def idle_count() -> int:
    return sum(len(sims) for sims in _idle.values())


def clear() -> None:
    """Close every idle simulator (their pybullet clients disconnect)."""
    while _idle:
        for sim in _idle.popitem()[1]:
            sim.close()
