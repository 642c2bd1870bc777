"""The one observation transform of feature agents: the ``rgb`` frame replaced by ``features``.

Every place that feeds a policy encoded frames uses these two functions: the gymnasium wrappers
(:mod:`.wrapper`), the harness's chunk runner (agent files with ``FEATURES``), the zoo's training
env (``VecEncodeFrames``) and the zoo's agents at evaluation. ``encode`` is any callable from a
batch of uint8 frames (N, H, W, 3) to float32 features (N, *shape) (the bank's ``encode``, the
zoo's ``FrameEncoder``), called once for the whole batch; side observations (``target``, ``map``)
pass through unchanged.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from gymnasium import spaces

Encode = Callable[[np.ndarray], np.ndarray]


def features_space(space: spaces.Dict, shape: tuple[int, ...]) -> spaces.Dict:
    """``space`` with its ``rgb`` Box replaced by an unbounded float32 ``features`` Box of ``shape``."""
    if "rgb" not in space.spaces:
        raise ValueError(f"the observation space has no 'rgb' key to encode; it has {sorted(space.spaces)}")
    features = spaces.Box(-np.inf, np.inf, tuple(shape), np.float32)
    return spaces.Dict({"features": features, **{k: v for k, v in space.spaces.items() if k != "rgb"}})


def encode_observations(observations: dict, encode: Encode) -> dict:
    """A batch of observations with ``rgb`` (N, H, W, 3) replaced by ``features`` = ``encode(rgb)``."""
    rest = {k: v for k, v in observations.items() if k != "rgb"}
    return {"features": encode(observations["rgb"]), **rest}
