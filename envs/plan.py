"""MidPlan-v0: local planning to a non-visual goal given as a vector (paper: "Local Planning").

**Action space** ``Discrete(3)``: 0 move forward 0.10 m, 1 turn left 0.24 rad, 2 turn right
0.24 rad. A forward move into geometry does not move the agent and counts as a collision.

**Observation space** ``Dict(rgb=Box(0, 255, (H, W, 3), uint8), target=Box((3,), float32))``:
the first-person frame and the target vector [r, cos(theta), sin(theta)] in the agent's frame, r
the Euclidean distance to the goal (m) and theta its bearing from the heading (left positive).

**Reward** the Euclidean progress toward the goal (metres gained this step), +20 on reaching it
(within 0.5 m), -0.05 every step, -0.25 for each collision (paper). Calibration floor r_min = -20.

**Episode** The goal lies at a distance drawn from N(5 m, sigma^2 = 2 m^2) (paper), at least 1 m,
on reachable floor, with a shortest path at most 1.25 times the straight line to its 0.5 m disk
(benchmark 2.1: the planning is local, see ``envs/episodes.py``); val and test use frozen episode
lists. It terminates on success and is truncated after 400 steps.

**Info** success, distance_to_goal, geodesic_distance, spl, collisions, path_length, building,
episode_id, pose [x, y, yaw].

**Arguments** as for MidNav-v0.
"""

from __future__ import annotations

import math

import numpy as np
from gymnasium import spaces

from .base import MidBenchEnv
from .episodes import SUCCESS_DISTANCE
from .tasks import TASKS

SUCCESS_REWARD = TASKS["MidPlan"].success_reward
LIVING_PENALTY = TASKS["MidPlan"].living_penalty
COLLISION_PENALTY = 0.25
PROGRESS_REWARD_PER_METRE = 1.0
MAX_TARGET_DISTANCE = 1000.0


class MidPlanEnv(MidBenchEnv):
    task_spec = TASKS["MidPlan"]

    def _side_spaces(self) -> dict:
        low = np.array([0.0, -1.0, -1.0], np.float32)
        high = np.array([MAX_TARGET_DISTANCE, 1.0, 1.0], np.float32)
        return {"target": spaces.Box(low, high, (3,), np.float32)}

    def _begin_episode(self) -> None:
        self.goal = np.asarray(self.episode.goal, float)
        self.distance = self._distance()
        self.success = False

    def _distance(self) -> float:
        return math.hypot(self.goal[0] - self.pose.x, self.goal[1] - self.pose.y)

    def _side_observation(self) -> dict:
        r = self._distance()
        bearing = math.atan2(self.goal[1] - self.pose.y, self.goal[0] - self.pose.x) - self.pose.yaw
        return {"target": np.array([min(r, MAX_TARGET_DISTANCE), math.cos(bearing), math.sin(bearing)], np.float32)}

    def _task_step(self, collided: bool) -> tuple[float, bool]:
        distance = self._distance()
        progress, self.distance = self.distance - distance, distance
        self.success = distance <= SUCCESS_DISTANCE
        reward = PROGRESS_REWARD_PER_METRE * progress - LIVING_PENALTY - COLLISION_PENALTY * collided
        return reward + (SUCCESS_REWARD if self.success else 0.0), self.success

    def _render_marks(self) -> dict:
        return {"goal": self.goal}
