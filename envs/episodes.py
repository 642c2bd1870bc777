"""Episodes: where the agent starts and where its target is.

Train episodes are drawn from the environment's seeded generator at every reset; val and test
episodes are frozen lists, drawn once by the same samplers (``midbench make-splits``) and shipped
under ``envs/data/episodes/<task>/<building>.json``, so every agent is scored on the same ones.
The record itself is :class:`~.episode.Episode`.
"""

from __future__ import annotations

import math

import numpy as np

from .episode import Episode
from .navgrid import CELL
from .pose import Pose
from .simulator import Simulator
from .tasks import CRATE_SIZE

SUCCESS_DISTANCE = 0.5  # m (paper)
NAV_DISTANCE = {"train": (1.0, 3.0), "val": (1.5, 3.5), "test": (1.5, 3.5)}  # agent-crate, m (released code)
PLAN_GOAL_MEAN, PLAN_GOAL_STD = 5.0, math.sqrt(2.0)  # paper: N(mu = 5 m, sigma^2 = 2 m^2)
PLAN_MIN_DISTANCE = 1.0
# Benchmark 2.1: a goal the shortest path reaches with at most this detour (geodesic to the goal's
# disk over its straight-line distance to the disk). Local planning is local: in 2.0 half of the
# val goals lay behind walls with detours over 1.5x, which no memoryless policy can plan
# (benchmarks/plan_calibration/README.md).
PLAN_MAX_DETOUR = 1.25
PLAN_STARTS, PLAN_BEARINGS = 40, 24  # tries per drawn distance: starts, and goal bearings per start
CRATE_CLEARANCE = CRATE_SIZE / math.sqrt(2) + 0.05  # the crate's half diagonal plus a margin


def crate_distance(xy, crate_xy, crate_yaw) -> np.ndarray:
    """Horizontal distance from points to the crate's footprint (0 inside)."""
    d = np.asarray(xy, float) - crate_xy
    c, s = math.cos(crate_yaw), math.sin(crate_yaw)
    local = np.stack([d[..., 0] * c + d[..., 1] * s, -d[..., 0] * s + d[..., 1] * c], -1)
    outside = np.maximum(np.abs(local) - CRATE_SIZE / 2, 0)
    return np.hypot(outside[..., 0], outside[..., 1])


def _random_cell_point(rng, mask) -> np.ndarray:
    rows, cols = np.nonzero(mask)
    k = int(rng.integers(len(rows)))
    return np.array([cols[k], rows[k]], float)


def sample_start(rng: np.random.Generator, sim: Simulator) -> Pose:
    """A pose uniform over the floor the agent fits on, clear of all geometry."""
    grid = sim.navgrid
    for _ in range(1000 if grid.fits.any() else 0):
        xy = grid.origin + (_random_cell_point(rng, grid.fits) + rng.random(2)) * CELL
        if grid.fits_at(xy) and not sim.collides(*xy):
            return Pose(float(xy[0]), float(xy[1]), float(rng.uniform(-math.pi, math.pi)))
    raise RuntimeError(f"no free start pose found in building {sim.scene.name!r}")


def geodesic_to(sim: Simulator, start: Pose, goal_mask: np.ndarray) -> float:
    field = sim.navgrid.distance_field(goal_mask)
    return float(field[sim.navgrid.to_cell([start.x, start.y])])


def nav_goal_mask(sim: Simulator, crate_xy, crate_yaw) -> np.ndarray:
    grid = sim.navgrid
    centers = grid.cell_centers(*np.indices(grid.shape))
    return crate_distance(centers, np.asarray(crate_xy), crate_yaw) <= SUCCESS_DISTANCE


def sample_nav(rng, sim: Simulator, split: str, episode_id: str) -> Episode:
    """MidNav: agent and crate uniform in the region, their distance in the split's band."""
    grid = sim.navgrid
    lo, hi = NAV_DISTANCE[split]
    # The last episode's crate must not block this episode's start: same seed, same episode.
    sim.place_crate(-1000.0, -1000.0, 0.0)
    crate_cells = grid.free & (grid.clearance >= CRATE_CLEARANCE)
    for _ in range(1000 if crate_cells.any() else 0):
        start = sample_start(rng, sim)
        xy = grid.origin + (_random_cell_point(rng, crate_cells) + rng.random(2)) * CELL
        distance = math.hypot(xy[0] - start.x, xy[1] - start.y)
        if not (lo <= distance <= hi and crate_cells[grid.to_cell(xy)]):
            continue
        yaw = float(rng.uniform(-math.pi / 2, math.pi / 2))
        if crate_distance([start.x, start.y], xy, yaw) <= SUCCESS_DISTANCE + 0.1:
            continue
        geodesic = geodesic_to(sim, start, nav_goal_mask(sim, xy, yaw))
        if math.isfinite(geodesic):
            return Episode(episode_id, start.as_array().tolist(), [float(xy[0]), float(xy[1])], yaw, geodesic)
    raise RuntimeError(f"no MidNav episode found in building {sim.scene.name!r}")


def sample_explore(rng, sim: Simulator, split: str, episode_id: str) -> Episode:
    """MidExplore: a start uniform in the region."""
    return Episode(episode_id, sample_start(rng, sim).as_array().tolist())


def sample_plan(rng, sim: Simulator, split: str, episode_id: str) -> Episode:
    """MidPlan: a goal at a distance drawn from N(5 m, sigma^2 = 2 m^2), on reachable floor, whose
    shortest path is at most :data:`PLAN_MAX_DETOUR` times the straight line (benchmark 2.1).

    The distance is drawn first and then realised by trying starts and bearings, so buildings
    with little room for far goals do not skew the distance distribution toward short goals. One
    distance field from each start screens all its bearings (the grid's graph is undirected, so the
    start's field at the goal's disk is the disk's field at the start).
    """
    grid = sim.navgrid
    for _ in range(50):
        distance = rng.normal(PLAN_GOAL_MEAN, PLAN_GOAL_STD)
        if distance < PLAN_MIN_DISTANCE:
            continue
        longest = PLAN_MAX_DETOUR * (distance - SUCCESS_DISTANCE)
        for _ in range(PLAN_STARTS):
            start = sample_start(rng, sim)
            from_start = grid.distance_field(_cell_mask(grid, start))
            for angle in rng.uniform(-math.pi, math.pi, PLAN_BEARINGS):
                goal = np.array([start.x + distance * math.cos(angle), start.y + distance * math.sin(angle)])
                if not grid.fits_at(goal):
                    continue
                disk = grid.disk_mask(goal, SUCCESS_DISTANCE)
                if np.min(from_start[disk], initial=math.inf) <= longest + CELL:
                    geodesic = geodesic_to(sim, start, disk)  # the episode's own record, as SPL reads it
                    if geodesic <= longest:
                        return Episode(episode_id, start.as_array().tolist(), goal.tolist(), 0.0, geodesic)
    raise RuntimeError(f"no MidPlan episode found in building {sim.scene.name!r}")


def _cell_mask(grid, pose: Pose) -> np.ndarray:
    mask = np.zeros(grid.shape, bool)
    mask[grid.to_cell([pose.x, pose.y])] = True
    return mask


SAMPLERS = {"MidNav": sample_nav, "MidExplore": sample_explore, "MidPlan": sample_plan}
