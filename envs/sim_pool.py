"""Closed simulators of split buildings, kept for reuse within one process.

pybullet 3.2.7 keeps every Python vertex and index list given to ``createCollisionShape`` alive
for the life of the process (about 0.1 MiB a building, never freed by ``disconnect``), and a new
simulator costs 0.1-0.25 s (collision shapes, navigable floor). So an environment on a building
of a split hands its simulator back here on ``close``, and the next environment with the same
key (task, building, resolution, renderer) takes it instead of building one. Nothing in a
simulator moves but the agent, which is placed before every query, and the crate, which
:func:`take` puts back out of the way; a reused simulator renders and collides exactly as a new
one (tested). Mesh-file buildings are never pooled: the file may change between two opens.

A building's navigable floor (:mod:`.navgrid`, about two thirds of a new simulator's cost) is kept
too, one a building, for every simulator made on it afterwards, the envs that run at the same time
included (an evaluation's lockstep slots, a training run's envs): it is derived from the building's
geometry alone, so each would derive the same grid (tested). Its arrays are made read-only.
"""

from __future__ import annotations

from collections import OrderedDict

from .navgrid import NavGrid
from .simulator import Simulator

IDLE_LIMIT = 16  # idle simulators kept per process, least recently returned closed first

_idle: OrderedDict[tuple, list[Simulator]] = OrderedDict()
_floors: dict[tuple, NavGrid] = {}  # building key -> its navigable floor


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


def navgrid(key: tuple) -> NavGrid | None:
    """The navigable floor kept for the building ``key``; None until :func:`keep_navgrid`."""
    return _floors.get(key)


def keep_navgrid(key: tuple, grid: NavGrid) -> None:
    """Keep ``grid`` for the next simulators of the building ``key`` (read-only from now on)."""
    for array in (grid.floor, grid.free, grid.clearance, grid.fits):
        array.setflags(write=False)
    _floors.setdefault(key, grid)


def idle_count() -> int:
    return sum(len(sims) for sims in _idle.values())


def clear() -> None:
    """Close every idle simulator (their pybullet clients disconnect) and forget the floors."""
    _floors.clear()
    while _idle:
        for sim in _idle.popitem()[1]:
            sim.close()
