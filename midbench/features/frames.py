"""Frames for training and scoring the feature bank: RGB renders with what the simulator knows.

``render_frames(split, count, seed)`` walks the split's buildings (``splits.view_buildings``:
MidNav's and MidExplore's, which are disjoint from each other within a split, or the vision
split's), draws poses uniform over the floor the agent fits on, and renders each at 64 x 64 with
its label images. The bank learns from vision-split frames only (:mod:`.train`); val and test
frames score it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from midbench.envs.buildings import FURNITURE_CATEGORIES, ROOM_TYPES, SEMANTIC_CLASSES
from midbench.envs.episodes import sample_start
from midbench.envs.simulator import Simulator

from ..gallery import view_simulators

FRAME_SIZE = 64
OBJECT_CLASSES = ("crate",) + FURNITURE_CATEGORIES  # class_object's multi-label vector
CRATE_CHANCE = 0.5  # of a frame having the MidNav crate somewhere in the building


@dataclass
class Frames:
    rgb: np.ndarray  # (n, 64, 64, 3) uint8
    depth: np.ndarray  # (n, 64, 64) float32, metres along the view axis
    depth_euclidean: np.ndarray  # (n, 64, 64) float32
    normal: np.ndarray  # (n, 64, 64, 3) float32, camera frame
    semantic: np.ndarray  # (n, 64, 64) uint8
    yaw: np.ndarray  # (n,) camera yaw in the world (buildings are axis-aligned)
    room_type: np.ndarray  # (n,) int, -1 outside every room
    # (n, 6) float32: distances to the room's front, left, back and right walls, cos and sin of 4 yaw
    room_layout: np.ndarray
    building: np.ndarray  # (n,) str

    def __len__(self) -> int:
        return len(self.rgb)

    def subset(self, index) -> Frames:
        return Frames(*(getattr(self, f)[index] for f in self.__dataclass_fields__))

    def save(self, path) -> None:
        np.savez_compressed(path, **{f: getattr(self, f) for f in self.__dataclass_fields__})

    @classmethod
    def load(cls, path) -> Frames:
        with np.load(path) as data:
            return cls(**{f: data[f] for f in cls.__dataclass_fields__})


def _room_layout(sim: Simulator, pose) -> tuple[int, np.ndarray]:
    room = int(sim.room_index(np.array([[pose.x, pose.y]]))[0])
    if room < 0:
        return -1, np.zeros(6, np.float32)
    x0, y0, x1, y1 = sim.scene.rooms[room].rect
    walls = np.array([x1 - pose.x, y1 - pose.y, pose.x - x0, pose.y - y0])  # east, north, west, south
    quarter = int(np.floor((pose.yaw % (2 * math.pi)) / (math.pi / 2) + 0.5)) % 4  # the axis the camera faces
    ordered = np.roll(walls, -quarter)  # front, left, back, right
    layout = np.concatenate([ordered, [math.cos(4 * pose.yaw), math.sin(4 * pose.yaw)]])
    return ROOM_TYPES.index(sim.scene.rooms[room].type), layout.astype(np.float32)


def render_frames(split: str, count: int, seed: int, progress: bool = True,
                  buildings: list[str] | None = None) -> Frames:
    """``count`` labelled frames from the buildings of ``split`` (or its subset ``buildings``),
    spread evenly over them."""
    rng = np.random.default_rng([seed, len(split)])
    columns = {f: [] for f in Frames.__dataclass_fields__}
    bar = tqdm(total=count, desc=f"render {split} frames", disable=not progress, unit="frame")
    for name, sim, n in view_simulators(split, count, FRAME_SIZE, buildings=buildings):
        for _ in range(n):
            pose = sample_start(rng, sim)
            if rng.random() < CRATE_CHANCE:
                spot = sample_start(rng, sim)
                sim.place_crate(spot.x, spot.y, spot.yaw)
            else:
                sim.place_crate(-1000.0, -1000.0, 0.0)
            labels = sim.render_labels(pose)
            room_type, layout = _room_layout(sim, pose)
            for key, value in (("rgb", labels["rgb"]), ("depth", labels["depth_zbuffer"]),
                               ("depth_euclidean", labels["depth_euclidean"]), ("normal", labels["normal"]),
                               ("semantic", labels["segment_semantic"]), ("yaw", pose.yaw),
                               ("room_type", room_type), ("room_layout", layout), ("building", name)):
                columns[key].append(value)
            bar.update()
    bar.close()
    return Frames(**{k: np.asarray(v) for k, v in columns.items()})


def object_presence(semantic: np.ndarray) -> np.ndarray:
    """(n, len(OBJECT_CLASSES)) 1 where an object class covers at least 1 % of the frame."""
    ids = [SEMANTIC_CLASSES.index(c) for c in OBJECT_CLASSES]
    fractions = np.stack([(semantic == i).mean((1, 2)) for i in ids], 1)
    return (fractions >= 0.01).astype(np.float32)
