"""Wrap a trained stable-baselines3 model as a MidBench agent.

Train one (docs/zoo.md, "stable-baselines3 directly"), save it with ``model.save("ppo_midplan")``, then

    MIDBENCH_SB3_MODEL=ppo_midplan.zip midbench evaluate examples/sb3_agent.py --task MidPlan --split val

The model was trained on the env's Dict observations ("MultiInputPolicy"), so observations go to
``model.predict`` as they come; ``episode_start`` lets a recurrent policy reset its memory.
"""

import os

from stable_baselines3 import PPO

NAME = os.environ.get("MIDBENCH_SB3_NAME", "sb3_ppo")


class SB3Agent:
    def __init__(self, path: str):
        self.model = PPO.load(path, device="cpu")
        self.state = None

    def act_batch(self, observations, episode_starts):
        actions, self.state = self.model.predict(observations, state=self.state, episode_start=episode_starts,
                                                 deterministic=True)
        return actions


def make_agent(seed):
    path = os.environ.get("MIDBENCH_SB3_MODEL")
    if not path:
        raise RuntimeError("set MIDBENCH_SB3_MODEL to the path of a saved stable-baselines3 PPO model (.zip)")
    return SB3Agent(path)
