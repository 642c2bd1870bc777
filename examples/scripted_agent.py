"""A scripted agent, no learning: it shows the protocol's `act` and `reset` on every task.

- MidPlan: turn toward the goal's bearing in the target vector, move forward once it is ahead.
- MidNav and MidExplore: walk forward.
- On every task, when the view stops changing after a forward move (a blocked move leaves the
  frame as it was), turn for a few steps and walk a few steps in the new direction.

    midbench evaluate examples/scripted_agent.py --task MidPlan --split val
"""

import numpy as np

NAME = "scripted"
FORWARD, LEFT, RIGHT = 0, 1, 2
TURN = 0.24  # radians per turn action


class ScriptedAgent:
    def __init__(self, seed: int = 0):
        self.rng = np.random.default_rng(seed)

    def reset(self):
        self.previous_frame = None
        self.detour = []  # actions left of the current way around an obstacle

    def act(self, observation):
        frame = observation["rgb"]
        blocked = self.previous_frame is not None and np.array_equal(frame, self.previous_frame)
        self.previous_frame = None
        if blocked and not self.detour:
            self.detour = [LEFT] * int(self.rng.integers(3, 13)) + [FORWARD] * int(self.rng.integers(5, 15))
        if self.detour:
            action = self.detour.pop(0)
        elif "target" in observation:
            action = self._toward(observation["target"])
        else:
            action = FORWARD
        if action == FORWARD:
            self.previous_frame = frame  # only a forward move that leaves the view unchanged was blocked
        return action

    def _toward(self, target):
        bearing = float(np.arctan2(target[2], target[1]))  # left positive
        if abs(bearing) <= TURN / 2:
            return FORWARD
        return LEFT if bearing > 0 else RIGHT


agent = ScriptedAgent()
