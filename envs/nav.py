"""MidNav-v0: navigate to a visual target, the wooden crate (paper: "Navigation to a Visual Target").

**Action space** ``Discrete(3)``: 0 move forward 0.10 m, 1 turn left 0.24 rad, 2 turn right
0.24 rad. A forward move into geometry does not move the agent and counts as a collision.

**Observation space** ``Dict(rgb=Box(0, 255, (H, W, 3), uint8))``: the first-person frame only,
H = W = ``resolution`` (64 by default, 256 matches the paper). No pose, no depth.

**Reward** +10 on reaching the crate (agent centre within 0.5 m of the crate's footprint),
-0.025 for every step (paper). Calibration floor r_min = -10 (the living penalty over 400 steps).

**Episode** The agent and the crate start uniform over the building's floor, 1-3 m apart in
train and 1.5-3.5 m in val and test (released code); val and test use frozen episode lists. It
terminates on success or when the agent leaves the episode region (the building's floor), and is
truncated after 400 steps.

**Info** success, distance_to_goal (m to the crate), geodesic_distance (shortest path at the
start), spl, collisions, path_length, building, episode_id, pose [x, y, yaw].

**Arguments** ``split`` ("train", "val", "test"), ``building`` (a name of the split, default its
first, or a path to a mesh file), ``resolution`` (16-512), ``render_mode`` (None or "rgb_array":
a top-down map with the agent, its path and the crate beside the first-person view).
"""

from __future__ import annotations

import numpy as np

from .base import MidBenchEnv
from .episodes import SUCCESS_DISTANCE, crate_distance
from .tasks import TASKS

SUCCESS_REWARD = TASKS["MidNav"].success_reward
LIVING_PENALTY = TASKS["MidNav"].living_penalty


class MidNavEnv(MidBenchEnv):
    task_spec = TASKS["MidNav"]

    def _setup_simulator(self) -> None:
        self.sim.add_crate()

    def _begin_episode(self) -> None:
        self.crate_xy = np.asarray(self.episode.goal, float)
        self.sim.place_crate(*self.crate_xy, self.episode.goal_yaw)
        self.success = False
        self.distance = self._distance()

    def _distance(self) -> float:
        return float(crate_distance([self.pose.x, self.pose.y], self.crate_xy, self.episode.goal_yaw))

    def _task_step(self, collided: bool) -> tuple[float, bool]:
        self.distance = self._distance()
        self.success = self.distance <= SUCCESS_DISTANCE
        grid, xy = self.sim.navgrid, [self.pose.x, self.pose.y]
        left_region = not grid.inside(xy) or not grid.floor[grid.to_cell(xy)]
        reward = -LIVING_PENALTY + (SUCCESS_REWARD if self.success else 0.0)
        return reward, self.success or left_region

    def _render_marks(self) -> dict:
        return {"crate": (self.crate_xy, self.episode.goal_yaw)}
