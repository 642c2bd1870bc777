"""The agent's pose on the floor plan (light: no simulator), shared by the simulator, the episodes
and the pictures."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass
class Pose:
    x: float
    y: float
    yaw: float

    def forward(self, distance: float) -> Pose:
        return Pose(self.x + distance * math.cos(self.yaw), self.y + distance * math.sin(self.yaw), self.yaw)

    def turned(self, angle: float) -> Pose:
        return Pose(self.x, self.y, math.remainder(self.yaw + angle, 2 * math.pi))

    def as_array(self) -> np.ndarray:
        return np.array([self.x, self.y, self.yaw], np.float64)
