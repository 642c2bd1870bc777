"""What the three MidBench tasks share: building choice, spaces, episodes, stepping and pictures.

A task subclasses :class:`MidBenchEnv` and fills in its episode sampler, its side observations,
its reward and its ``info``. The simulator, the building and the frozen episodes are set up once
per environment (a split building's simulator is reused by the next environment of the same
process: :mod:`.sim_pool`); ``reset`` only moves the agent (and the target), so resets are cheap.
"""

from __future__ import annotations

import math
from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import sim_pool, splits
from .buildings import CHALLENGE
from .challenge import ChallengeData
from .episode import Episode
from .episodes import SAMPLERS
from .meshes import MESH_SUFFIXES, scene_from_mesh, scene_from_spec
from .simulator import FORWARD_STEP, Pose, Simulator
from .tasks import TaskSpec, check_resolution
from .topdown import TopDownView

ACTION_MEANINGS = ("move_forward", "turn_left", "turn_right")


def _challenge_data(split: str, challenge) -> ChallengeData | None:
    """The challenge split an env of ``split`` plays in (a directory is opened), or None."""
    if (split == CHALLENGE) != (challenge is not None):
        raise ValueError(f"split {split!r} with challenge={challenge!r}: the challenge split needs its directory "
                         "(challenge=...), and only the challenge split takes one")
    if challenge is None or isinstance(challenge, ChallengeData):
        return challenge
    return ChallengeData(challenge)


class MidBenchEnv(gym.Env):
    """Base class; see :class:`~midbench.envs.nav.MidNavEnv` and its siblings for the tasks."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}
    task_spec: TaskSpec  # each task's class names its row of the task table (midbench.envs.tasks)

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        spec = cls.task_spec
        cls.task, cls.max_episode_steps, cls.living_penalty = spec.name, spec.max_episode_steps, spec.living_penalty
        cls.needs_goal = spec.goal_reaching  # MidNav's crate and MidPlan's goal; MidExplore has none

    @classmethod
    def r_min(cls) -> float:
        """The calibration floor: the living penalty over a whole episode (MidNav -10, MidPlan -20)."""
        return cls.task_spec.r_min

    def __init__(self, split: str = "train", building: str | Path | None = None, resolution: int = 64,
                 render_mode: str | None = None, renderer: str = "raster",
                 challenge: ChallengeData | str | Path | None = None):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode {render_mode!r} is not allowed; allowed: None, 'rgb_array'")
        self.challenge = _challenge_data(split, challenge)
        self.split = split if self.challenge else splits.check_split(split)
        self.resolution = check_resolution(resolution)
        self.render_mode = render_mode
        self.building, make_scene, self.episodes, pooled = self._load_building(building)
        # Simulators of split buildings are reused within a process (envs/sim_pool.py says why).
        source = (self.challenge.sha256,) if self.challenge else ()  # two challenge splits share building names
        self._pool_key = (self.task, self.building, self.resolution, renderer, *source) if pooled else None
        self.sim = sim_pool.take(self._pool_key) if self._pool_key else None
        if self.sim is None:
            floor_key = (self.building, *source)
            self.sim = Simulator(make_scene(), self.resolution, renderer,
                                 navgrid=sim_pool.navgrid(floor_key) if pooled else None)
            if pooled:
                sim_pool.keep_navgrid(floor_key, self.sim.navgrid)
        try:
            self._setup_simulator()
            if self.episodes is None:
                self._check_episodes_exist(building)
        except BaseException:
            self.sim.close()
            self.sim = None
            raise
        self.action_space = spaces.Discrete(3)
        self.observation_space = spaces.Dict({
            "rgb": spaces.Box(0, 255, (self.resolution, self.resolution, 3), np.uint8),
            **self._side_spaces(),
        })
        self._topdown = TopDownView(self.sim) if render_mode == "rgb_array" else None
        self.episode: Episode | None = None
        self.pose = Pose(0.0, 0.0, 0.0)
        self._sampled = 0

    # --- set-up --------------------------------------------------------------------------------
    def _load_building(self, building):
        """(name, scene maker, frozen episodes or None, poolable) for a building of the split or a mesh path.

        A split building's scene is made only when no pooled simulator has it; a mesh file is read
        now (so that a bad one fails here) and its simulator is never pooled."""
        if self.challenge:
            return self._challenge_building(building)
        names = splits.buildings(self.task, self.split)
        if building is None:
            building = names[0]
        if isinstance(building, str) and building in names:
            episodes = None if self.split == "train" else splits.load_episodes(self.task, building)
            return building, lambda: scene_from_spec(splits.load_spec(building)), episodes, True
        if isinstance(building, Path) or (isinstance(building, str) and (
                Path(building).exists() or building.lower().endswith(MESH_SUFFIXES))):
            scene = scene_from_mesh(building)
            return str(building), lambda: scene, None, False
        raise ValueError(
            f"building {building!r} is not in the {self.split} split of {self.task}; "
            f"allowed: {', '.join(names)}, or a path to a mesh file"
        )

    def _challenge_building(self, building):
        names = self.challenge.buildings(self.task)
        building = names[0] if building is None else building
        if building not in names:
            raise ValueError(f"building {building!r} is not in the challenge split of {self.task}; "
                             f"allowed: {', '.join(names)}")
        episodes = self.challenge.load_episodes(self.task, building)
        return building, lambda: self.challenge.scene(building), episodes, True

    def _check_episodes_exist(self, building) -> None:
        """Fail now, not at some later reset, when a mesh building cannot hold this task's episodes."""
        try:
            SAMPLERS[self.task](np.random.default_rng(0), self.sim, self.split, "check")
        except RuntimeError as error:
            raise ValueError(f"building {str(building)!r} has no room for {self.task} episodes "
                             f"({error}); it needs more floor the agent fits on") from None

    def _setup_simulator(self) -> None:
        """Hook for tasks that add bodies (the MidNav crate)."""

    def _side_spaces(self) -> dict:
        return {}

    # --- gymnasium API -------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._sampled = 0  # sampled episode ids count from the last seed
        self.episode = self._choose_episode(options or {})
        self.pose = self.episode.start_pose
        self.steps = 0
        self.collisions = 0
        self.path_length = 0.0
        self.path = [(self.pose.x, self.pose.y)]
        self._begin_episode()
        self._render_frame()
        self._first_frame_rendered()
        return self._observation(), self._info()

    def _choose_episode(self, options: dict) -> Episode:
        allowed = {"episode", "episode_index"}
        unknown = sorted(set(options) - allowed)
        if unknown:
            raise ValueError(f"reset options {unknown} are not allowed; allowed: {sorted(allowed)}")
        if "episode" in options:
            episode = options["episode"]
            return self._checked_episode(episode if isinstance(episode, Episode) else Episode.from_dict(episode))
        if self.episodes is not None:
            count = len(self.episodes)
            index = options.get("episode_index", None)
            if index is None:
                index = int(self.np_random.integers(count))
            if isinstance(index, bool) or not isinstance(index, (int, np.integer)) or not 0 <= index < count:
                raise ValueError(f"episode_index {index!r} is not allowed; allowed: 0 to {count - 1}")
            return self.episodes[index]
        if "episode_index" in options:
            raise ValueError(f"episode_index needs a frozen episode list; the {self.split} split samples episodes")
        self._sampled += 1
        return SAMPLERS[self.task](self.np_random, self.sim, self.split, f"{self.building}/sampled-{self._sampled:06d}")

    def _checked_episode(self, episode: Episode) -> Episode:
        """A hand-made episode must start clear of geometry and, where the task has one, name a goal
        on the building's free floor."""
        x, y, _ = episode.start
        if not self.sim.navgrid.inside([x, y]) or self.sim.collides(x, y):
            raise ValueError(f"episode start ({x}, {y}) is inside geometry or outside building {self.building!r}")
        if self.needs_goal and len(episode.goal) != 2:
            raise ValueError(f"{self.task} episodes need goal [x, y], got {episode.goal!r}")
        if self.needs_goal and not self.sim.navgrid.fits_at(episode.goal):
            raise ValueError(f"episode goal ({episode.goal[0]}, {episode.goal[1]}) is inside geometry or outside "
                             f"building {self.building!r}; allowed: a point of its floor where the agent fits")
        return episode

    def step(self, action):
        if isinstance(action, (bool, np.bool_)) or not self.action_space.contains(action):
            raise ValueError(f"action {action!r} is not allowed; allowed: 0 ({ACTION_MEANINGS[0]}), "
                             f"1 ({ACTION_MEANINGS[1]}), 2 ({ACTION_MEANINGS[2]})")
        if self.episode is None:
            raise RuntimeError("call reset() before step()")
        self.pose, collided = self.sim.step_pose(self.pose, int(action))
        self.steps += 1
        self.collisions += collided
        if int(action) == 0 and not collided:
            self.path_length += FORWARD_STEP
            self.path.append((self.pose.x, self.pose.y))
        if collided:  # the pose, so the view, is as it was: the same frame (rendering is deterministic)
            self.frame = self._view.copy()
        else:
            self._render_frame()
        reward, terminated = self._task_step(collided)
        truncated = not terminated and self.steps >= self.max_episode_steps
        return self._observation(), float(reward), terminated, truncated, self._info()

    needs_depth = False  # tasks whose reward reads the depth image (the exploration scanner)

    def _render_frame(self) -> None:
        """Render the current view once; the observation and the task both read it. The frame handed
        out is a copy: what a caller does to it cannot reach the view a bump hands out again."""
        if self.needs_depth:
            self._view, self.depth = self.sim.render_rgb_depth(self.pose)
        else:
            self._view, self.depth = self.sim.render_rgb(self.pose), None
        self.frame = self._view.copy()

    def _observation(self) -> dict:
        return {"rgb": self.frame, **self._side_observation()}

    def _info(self) -> dict:
        return {
            "building": self.building,
            "episode_id": self.episode.episode_id,
            "pose": self.pose.as_array(),
            "collisions": self.collisions,
            "path_length": self.path_length,
            **self._task_info(),
        }

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        return self._topdown.frame(self.pose, self.path, self.frame, **self._render_marks())

    def close(self):
        if getattr(self, "sim", None) is not None:
            if self._pool_key:
                sim_pool.give_back(self._pool_key, self.sim)
            else:
                self.sim.close()
            self.sim = None

    def render_labels(self) -> dict[str, np.ndarray]:
        """Label renders of the current view (depth, normals, semantics, rooms); never observations."""
        return self.sim.render_labels(self.pose)

    # --- task hooks ----------------------------------------------------------------------------
    def _begin_episode(self) -> None:
        """Set the task's episode state (place the target) before the first frame is rendered."""

    def _first_frame_rendered(self) -> None:
        """Hook for tasks that read the first frame (the exploration scanner)."""

    def _side_observation(self) -> dict:
        return {}

    def _task_step(self, collided: bool) -> tuple[float, bool]:
        raise NotImplementedError

    def _task_info(self) -> dict:
        """The goal-reaching tasks' info (MidExplore overrides it)."""
        success = getattr(self, "success", False)
        return {"success": success, "distance_to_goal": self.distance,
                "geodesic_distance": self.episode.geodesic_distance, "spl": self._spl(success)}

    def _distance(self) -> float:
        """Metres from the agent to the goal (the crate's footprint for MidNav); tasks keep the
        current value in ``self.distance``, updated once a step."""
        raise NotImplementedError

    def _render_marks(self) -> dict:
        return {}

    # --- shared by the goal-reaching tasks -----------------------------------------------------
    def _spl(self, success: bool) -> float:
        """Success weighted by path length (Anderson et al. 2018): S * l / max(l, p)."""
        shortest = self.episode.geodesic_distance
        if not success or not math.isfinite(shortest):
            return 0.0
        return shortest / max(shortest, self.path_length, 1e-9)
