"""One episode as the frozen lists store it: where the agent starts and where its target is (light:
no simulator, so the results layer can read the lists). :mod:`.episodes` draws them.

Field names follow habitat's convention where one exists.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field

import numpy as np

from .pose import Pose


@dataclass
class Episode:
    episode_id: str
    start: list[float]  # x, y, yaw
    goal: list[float] = field(default_factory=list)  # x, y of the crate (MidNav) or goal (MidPlan)
    goal_yaw: float = 0.0  # the crate's yaw (MidNav)
    geodesic_distance: float = float("nan")

    @property
    def start_pose(self) -> Pose:
        return Pose(*self.start)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> Episode:
        allowed = set(cls.__dataclass_fields__)
        if not isinstance(data, Mapping):
            raise ValueError(f"an episode is a dict with 'start' and optionally {sorted(allowed - {'start'})}, "
                             f"not {type(data).__name__} {data!r}")
        unknown = set(data) - allowed
        if unknown or "start" not in data:
            raise ValueError(f"an episode needs 'start' and takes only {sorted(allowed)}; got {sorted(data)}")
        data = {"episode_id": "custom", **data}
        start = _finite_numbers(data["start"], 3, "episode start must be [x, y, yaw] of finite numbers")
        goal = _finite_numbers(data.get("goal", []), (0, 2), "episode goal must be [x, y] of finite numbers")
        goal_yaw = _finite_numbers([data.get("goal_yaw", 0.0)], 1, "episode goal_yaw must be a finite number")[0]
        return cls(**{**data, "start": start, "goal": goal, "goal_yaw": goal_yaw})


def _finite_numbers(values, lengths, message: str) -> list[float]:
    """``values`` as floats when it is a sequence of one of ``lengths`` finite real numbers
    (booleans and strings are not numbers), else a ValueError with ``message``."""
    lengths = (lengths,) if isinstance(lengths, int) else lengths
    ok = (isinstance(values, (list, tuple, np.ndarray)) and len(values) in lengths
          and all(isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))
                  and math.isfinite(v) for v in values))
    if not ok:
        raise ValueError(f"{message}, got {values!r}")
    return [float(v) for v in values]
