"""MidExplore-v0: uncover as much of a building as possible (paper: "Visual Exploration").

**Action space** ``Discrete(3)``: 0 move forward 0.10 m, 1 turn left 0.24 rad, 2 turn right
0.24 rad. A forward move into geometry does not move the agent and counts as a collision.

**Observation space** ``Dict(rgb=Box(0, 255, (H, W, 3), uint8), map=Box(0, 255, (64, 64, 1),
uint8))``: the first-person frame and the egocentric map of revealed cells, a 30 m x 30 m window
centred on the agent with its heading pointing up (255 revealed, 0 not). The map holds only what
the scanner revealed: no walls, no obstacles (paper).

**Reward** +0.1 for each newly revealed 1 m x 1 m floor cell (paper). A myopic scanner reveals
cells: a strip of rays from the camera through the central half of the image's lower half, up to
1.5 m ahead; the hit points are projected onto the floor grid. Calibration floor r_min = 0.

**Episode** The agent starts uniform over the floor; val and test use frozen episode lists.
Nothing terminates it; it is truncated after 1000 steps.

**Info** coverage_cells, coverage_m2 (floor area inside the revealed cells), collisions,
path_length, building, episode_id, pose [x, y, yaw].

**Arguments** as for MidNav-v0.
"""

from __future__ import annotations

import math

import numpy as np
from gymnasium import spaces
from numba import njit
from scipy import ndimage

from .base import MidBenchEnv
from .navgrid import CELL
from .simulator import SCAN_RANGE
from .tasks import TASKS

CELL_REWARD = 0.1
MAP_CELL = 1.0  # m (paper)
MAP_WINDOW = 30.0  # m (released code)
MAP_PIXELS = 64


class MidExploreEnv(MidBenchEnv):
    task_spec = TASKS["MidExplore"]
    needs_depth = True

    def _side_spaces(self) -> dict:
        return {"map": spaces.Box(0, 255, (MAP_PIXELS, MAP_PIXELS, 1), np.uint8)}

    def _setup_simulator(self) -> None:
        grid = self.sim.navgrid
        per_cell = int(round(MAP_CELL / CELL))
        rows = -(-grid.shape[0] // per_cell)
        cols = -(-grid.shape[1] // per_cell)
        padded = np.zeros((rows * per_cell, cols * per_cell), bool)
        padded[:grid.shape[0], :grid.shape[1]] = grid.floor
        # Floor area (m^2) inside each 1 m cell; only cells holding floor can be revealed.
        self.cell_floor_m2 = padded.reshape(rows, per_cell, cols, per_cell).sum((1, 3)) * CELL * CELL

    def _begin_episode(self) -> None:
        self.revealed = np.zeros(self.cell_floor_m2.shape, bool)
        self._map = None  # ((the pose and revealed cells it shows), the egocentric map)

    def _first_frame_rendered(self) -> None:
        self._reveal()  # what the start pose shows is revealed, without reward

    def _reveal(self) -> int:
        """Reveal the floor cells holding a point of the scanner (``Simulator.scan``); returns how
        many are new."""
        rows, cols, tangents = self.sim.scan_samples(self.depth.shape[0])
        origin_x, origin_y = self.sim.navgrid.origin
        return _reveal_scanned(self.depth, rows, cols, tangents, self.pose.x, self.pose.y, math.cos(self.pose.yaw),
                               math.sin(self.pose.yaw), origin_x, origin_y, self.cell_floor_m2, self.revealed)

    def _task_step(self, collided: bool) -> tuple[float, bool]:
        return CELL_REWARD * self._reveal(), False

    def _side_observation(self) -> dict:
        key = (self.pose.x, self.pose.y, self.pose.yaw, int(self.revealed.sum()))  # cells are only ever added
        if self._map is None or self._map[0] != key:  # (a bump leaves both as they were)
            self._map = (key, self._window_map())
        return {"map": self._map[1].copy()}

    def _window_map(self) -> np.ndarray:
        # Map pixel (row, col) -> revealed-grid index (row, col): rotate the window by the yaw,
        # centre it on the agent (scipy's affine_transform, nearest cell, outside = unrevealed).
        c, s = math.cos(self.pose.yaw), math.sin(self.pose.yaw)
        px = MAP_WINDOW / MAP_PIXELS / MAP_CELL  # cells per map pixel
        # forward = (centre - row) * px, left = (centre - col) * px; world = pose + forward * (c, s) + left * (-s, c)
        matrix = np.array([[-px * s, -px * c], [-px * c, px * s]])
        centre = (MAP_PIXELS - 1) / 2
        agent = (np.array([self.pose.y, self.pose.x]) - self.sim.navgrid.origin[::-1]) / MAP_CELL - 0.5
        offset = agent - matrix @ [centre, centre]
        image = ndimage.affine_transform(self.revealed.astype(np.uint8) * np.uint8(255), matrix, offset,
                                         output_shape=(MAP_PIXELS, MAP_PIXELS), order=0, mode="constant", cval=0)
        return image[..., None]

    def _task_info(self) -> dict:
        return {"coverage_cells": int(self.revealed.sum()),
                "coverage_m2": float(self.cell_floor_m2[self.revealed].sum())}

    def _render_marks(self) -> dict:
        return {"revealed": (self.revealed, MAP_CELL)}


@njit(cache=True)
def _reveal_scanned(depth, rows, cols, tangents, x, y, cos_yaw, sin_yaw, origin_x, origin_y, cell_floor_m2, revealed):
    """Mark in ``revealed`` the cells with floor (``cell_floor_m2`` > 0) that hold a point of
    ``Simulator.scan``; returns how many were new. Compiled: a step's scan in numpy cost about as much
    as rendering its frame. The points are ``Simulator.scan``'s to the bit (the same float64
    operations in the same order; numba contracts no multiply-add without fast-math):
    tests/test_tasks.py holds the two to each other."""
    new = 0
    for i in range(rows.shape[0]):
        for j in range(cols.shape[0]):
            forward = depth[rows[i], cols[j]]
            right = tangents[j] * forward
            if not math.hypot(right, -forward) <= SCAN_RANGE:
                continue
            col = math.floor((x + forward * cos_yaw + right * sin_yaw - origin_x) / MAP_CELL)
            row = math.floor((y + forward * sin_yaw - right * cos_yaw - origin_y) / MAP_CELL)
            if 0 <= row < revealed.shape[0] and 0 <= col < revealed.shape[1] and cell_floor_m2[row, col] > 0 \
                    and not revealed[row, col]:
                revealed[row, col] = True
                new += 1
    return new
