"""The three tasks' facts in one table, importable without the simulator.

Registration, the environments, the splits, the results loader, the scoring harness and the
leaderboard read a task's step limit, living penalty, calibration floor, metrics and building
family from :data:`TASKS`; nothing else restates them. Rewards beyond the living penalty are
the environments' own (their docstrings).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

CRATE_SIZE = 0.5  # m: the side of MidNav's target, a wooden crate identical in every building
DEFAULT_RESOLUTION = 64  # the benchmark's observations: 64 x 64 first-person frames, every task
MIN_RESOLUTION, MAX_RESOLUTION = 16, 512  # what the renderer takes


def check_resolution(resolution) -> int:
    """``resolution`` as an int; ValueError naming what is allowed."""
    if (isinstance(resolution, bool) or not hasattr(resolution, "__index__")
            or not MIN_RESOLUTION <= resolution <= MAX_RESOLUTION):
        raise ValueError(
            f"resolution {resolution!r} is not allowed; allowed: an integer from {MIN_RESOLUTION} to {MAX_RESOLUTION}"
        )
    return int(resolution)


@dataclass(frozen=True)
class TaskSpec:
    name: str  # "MidNav"
    entry_point: str  # the environment class, as gymnasium registers it
    max_episode_steps: int
    living_penalty: float  # reward per step, subtracted (paper)
    goal_reaching: bool  # episodes score success and SPL (True) or explored area (False)
    family: str  # the building family of its splits (frozen data)
    success_reward: float  # added on the step that reaches the goal (paper)
    step_reward_range: tuple[float, float]  # one step's reward without the success bonus lies in here

    @property
    def env_id(self) -> str:
        return f"{self.name}-v0"

    @property
    def r_min(self) -> float:
        """The calibration floor: the living penalty over a whole episode (MidNav -10, MidPlan -20, MidExplore 0)."""
        return -self.living_penalty * self.max_episode_steps + 0.0  # + 0.0: no negative zero

    @property
    def metrics(self) -> tuple[str, ...]:
        """The per-episode metrics a results file holds for this task besides return, length and collisions."""
        return ("success", "spl") if self.goal_reaching else ("coverage_m2",)


TASKS: dict[str, TaskSpec] = {spec.name: spec for spec in (
    TaskSpec("MidNav", "midbench.envs.nav:MidNavEnv", 400, 0.025, True, "nav", 10.0, (-0.025, -0.025)),
    # newly revealed cells at 0.1 each: no upper bound a step can be checked against
    TaskSpec("MidExplore", "midbench.envs.explore:MidExploreEnv", 1000, 0.0, False, "large", 0.0, (0.0, math.inf)),
    # progress of at most one 0.1 m step either way, -0.05 a step, -0.25 a collision (no progress then)
    TaskSpec("MidPlan", "midbench.envs.plan:MidPlanEnv", 400, 0.05, True, "large", 20.0, (-0.3, 0.05)),
)}


def task_spec(name: str) -> TaskSpec:
    """The spec of task ``name`` ("MidNav" or its env id "MidNav-v0")."""
    spec = TASKS.get(name.removesuffix("-v0"))
    if spec is None:
        raise ValueError(f"task {name!r} is not allowed; allowed: {', '.join(TASKS)}")
    return spec
