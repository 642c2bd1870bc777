"""Can a memoryless planner be calibrated on MidPlan's episodes? (issue 37, item 4)

For every frozen episode of a split, how far its shortest path (the navigable grid's geodesic to
the goal's 0.5 m disk) is from the straight line (the detour ratio: geodesic / (distance - 0.5)),
and what two reference policies score on it, played directly on the env:

- ``straight``: ``examples/scripted_agent.py``, which turns to the target's bearing and walks,
  turning away for a few steps when blocked: what the target vector alone affords without memory;
- ``oracle``: the shortest path, followed on the navigable grid's distance field (privileged: it
  reads the agent's pose and the building's grid; the ceiling of the task).

    python3 benchmarks/plan_calibration/measure.py --split val [--episodes N] [--json out.json]

Prints a table by detour ratio band and the split's means; ``--json`` keeps every episode's record.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
from tqdm import tqdm

from midbench.envs import splits
from midbench.envs.episodes import SUCCESS_DISTANCE

ROOT = Path(__file__).resolve().parents[2]
FORWARD, LEFT, RIGHT = 0, 1, 2
TURN = 0.24
LOOK_AHEAD = 0.3  # m: where the oracle reads the distance field around itself
BANDS = (1.0, 1.1, 1.25, 1.5, 2.0, math.inf)


def scripted_agent():
    spec = importlib.util.spec_from_file_location("scripted_agent", ROOT / "examples" / "scripted_agent.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.ScriptedAgent(seed=0)


class Oracle:
    """Walks down the geodesic distance field to the goal's disk: turn toward the direction, among
    32 fixed ones (the world's, so turning in place does not change the choice), whose point
    ``LOOK_AHEAD`` away is nearest the goal along the grid, preferring directions whose way there
    keeps ``MARGIN`` more than the agent's radius from every wall (the grid's cells are 0.1 m, the
    collision check is exact), then step."""

    MARGIN = 0.06

    def __init__(self, env):
        self.env = env.unwrapped
        grid = self.env.sim.navgrid
        self.grid = grid
        self.field = grid.distance_field(grid.disk_mask(self.env.goal, SUCCESS_DISTANCE))

    def _cell_value(self, array, xy, outside):
        return array[self.grid.to_cell(xy)] if self.grid.inside(xy) else outside

    def _score(self, x: float, y: float, angle: float) -> tuple[bool, float]:
        way = [(x + d * math.cos(angle), y + d * math.sin(angle)) for d in (0.1, 0.2, LOOK_AHEAD)]
        roomy = min(self._cell_value(self.grid.clearance, xy, 0.0) for xy in way) > self.grid.agent_radius + self.MARGIN
        return not roomy, float(self._cell_value(self.field, way[-1], math.inf))

    def act(self) -> int:
        pose = self.env.pose
        angles = np.linspace(-math.pi, math.pi, 32, endpoint=False)
        best = min(angles, key=lambda a: self._score(pose.x, pose.y, a))
        bearing = math.remainder(best - pose.yaw, math.tau)
        if abs(bearing) <= TURN / 2:
            return FORWARD
        return LEFT if bearing > 0 else RIGHT


def play(env, episode_index: int, policy: str) -> dict:
    observation, info = env.reset(options={"episode_index": episode_index})
    episode = env.unwrapped.episode
    distance = math.hypot(episode.goal[0] - episode.start[0], episode.goal[1] - episode.start[1])
    agent = scripted_agent() if policy == "straight" else Oracle(env)
    if policy == "straight":
        agent.reset()
    total, done = 0.0, False
    while not done:
        action = agent.act(observation) if policy == "straight" else agent.act()
        observation, reward, terminated, truncated, info = env.step(action)
        total += reward
        done = terminated or truncated
    return {"building": info["building"], "episode_id": info["episode_id"], "distance": distance,
            "geodesic": episode.geodesic_distance,
            "detour": episode.geodesic_distance / max(distance - SUCCESS_DISTANCE, 1e-6),
            f"{policy}_return": total, f"{policy}_success": bool(info["success"])}


def measure(split: str, episodes: int | None) -> list[dict]:
    records = []
    for building in splits.buildings("MidPlan", split):
        env = gym.make("midbench:MidPlan-v0", split=split, building=building)
        count = len(env.unwrapped.episodes) if episodes is None else min(episodes, len(env.unwrapped.episodes))
        for i in tqdm(range(count), desc=building, leave=False):
            record = play(env, i, "straight")
            record.update({k: v for k, v in play(env, i, "oracle").items() if k.startswith("oracle")})
            records.append(record)
        env.close()
    return records


def table(records: list[dict]) -> str:
    lines = ["| detour ratio | episodes | straight return | straight success | oracle return | oracle success |",
             "|---|---|---|---|---|---|"]
    bands = list(zip(BANDS[:-1], BANDS[1:], strict=True))
    for (lo, hi), rows in [((BANDS[0], math.inf), records)] + [((lo, hi), [r for r in records if lo <= r["detour"] < hi])
                                                               for lo, hi in bands]:
        if not rows:
            continue
        name = "all" if rows is records else f"{lo:g} to {hi:g}"
        mean = lambda key: float(np.mean([r[key] for r in rows]))  # noqa: E731
        lines.append(f"| {name} | {len(rows)} | {mean('straight_return'):.2f} | {mean('straight_success'):.2f} | "
                     f"{mean('oracle_return'):.2f} | {mean('oracle_success'):.2f} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--split", default="val", choices=("val", "test"))
    parser.add_argument("--episodes", type=int, default=None, help="per building (default: all frozen episodes)")
    parser.add_argument("--json", type=Path, default=None, help="write every episode's record here")
    args = parser.parse_args()
    records = measure(args.split, args.episodes)
    print(f"MidPlan {args.split}, benchmark {splits.benchmark_version()}: {len(records)} episodes")
    print(table(records))
    detours = np.array([r["detour"] for r in records])
    print(f"detour ratio: median {np.median(detours):.2f}, share above 1.25 {np.mean(detours > 1.25):.2f}, "
          f"above 1.5 {np.mean(detours > 1.5):.2f}")
    if args.json:
        args.json.write_text(json.dumps(records, indent=1) + "\n")


if __name__ == "__main__":
    main()
