"""The frozen building spec: what a MidBench building is, as data.

A building is a JSON file (``envs/data/buildings/<name>.json``) holding everything needed to
build its meshes, with no randomness left:

- ``rooms``: interior rectangles ``[x0, y0, x1, y1]`` (metres) with a room ``type``, a
  ``floor_texture`` and a ``light`` level (a factor on the shading of what is in the room); their
  union is the building's episode region;
- ``walls``: axis-aligned boxes ``[cx, cy, cz, sx, sy, sz]`` (door openings are already cut, the
  lintels above doors are boxes too);
- ``objects``: furniture, each a semantic ``category``, the ``room`` it stands in, a ``texture``
  and its boxes ``[cx, cy, cz, sx, sy, sz, yaw]``;
- ``wall_texture``, ``ceiling_texture``, ``wall_height``.

Texture names are those of :mod:`midbench.envs.textures`. The generator that wrote these files is
:mod:`midbench.envs.generator`; the benchmark is the files, pinned by the checksums in
``envs/data/splits.json``.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field
from importlib import resources
from pathlib import Path


def split_digest(files: dict[str, str], task: str, names: list[str], textures: set[str]) -> str:
    """One SHA-256 over the manifest entries (path: SHA-256) of every file that defines a task's
    split: its buildings' specs and episode lists, their textures and the crate's."""
    relevant = ([f"buildings/{n}.json" for n in names] + [f"episodes/{task}/{n}.json" for n in names]
                + [f"textures/{t}.png" for t in textures | {"crate"}])
    digest = hashlib.sha256()
    for relative in sorted(r for r in set(relevant) if r in files):
        digest.update(f"{relative}:{files[relative]}\n".encode())
    return digest.hexdigest()


def data_path(*parts: str) -> Path:
    """A file of the frozen data shipped in the package (``envs/data/``)."""
    return Path(str(resources.files("midbench.envs"))) / "data" / Path(*parts)

SPEC_FORMAT = 2  # 2: rooms have a light level
RL_SPLITS = ("train", "val", "test")  # the splits tasks have episodes in
DATA_SPLITS = RL_SPLITS + ("vision",)  # every split of the frozen data (vision: frames for the feature bank)
CHALLENGE = "challenge"  # made on a leaderboard server from a secret seed (envs/challenge.py); never shipped
CHALLENGE_LIKE = "test"  # the split whose recipe (buildings, episode counts) a challenge split follows

ROOM_TYPES = ("kitchen", "bedroom", "office", "living_room", "bathroom", "dining_room", "corridor")
FURNITURE_CATEGORIES = (
    "chair", "table", "desk", "sofa", "bed", "shelf", "cabinet", "plant", "fridge", "bathtub",
    "toilet", "tv",
)
# Per-pixel semantic classes; index = class id in `segment_semantic` renders.
SEMANTIC_CLASSES = ("unlabeled", "floor", "wall", "ceiling", "crate") + FURNITURE_CATEGORIES


@dataclass
class Room:
    type: str
    rect: list[float]
    floor_texture: str
    light: float = 1.0

    @property
    def area(self) -> float:
        x0, y0, x1, y1 = self.rect
        return (x1 - x0) * (y1 - y0)


@dataclass
class SceneObject:
    category: str
    room: int
    texture: str
    boxes: list[list[float]]


@dataclass
class BuildingSpec:
    name: str
    split: str
    family: str
    wall_height: float
    wall_texture: str
    ceiling_texture: str
    rooms: list[Room]
    walls: list[list[float]]
    objects: list[SceneObject] = field(default_factory=list)
    format: int = SPEC_FORMAT

    @property
    def area(self) -> float:
        """Area of the episode region (sum of room interiors), m^2."""
        return sum(room.area for room in self.rooms)

    def textures(self) -> set[str]:
        names = {self.wall_texture, self.ceiling_texture}
        names.update(room.floor_texture for room in self.rooms)
        names.update(obj.texture for obj in self.objects)
        return names

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=1, sort_keys=True) + "\n"

    @classmethod
    def from_dict(cls, data: dict) -> BuildingSpec:
        if data.get("format") != SPEC_FORMAT:
            raise ValueError(
                f"building spec format {data.get('format')!r} is not supported; "
                f"this MidBench reads format {SPEC_FORMAT}"
            )
        data = dict(data)
        data["rooms"] = [Room(**room) for room in data["rooms"]]
        data["objects"] = [SceneObject(**obj) for obj in data["objects"]]
        return cls(**data)

    @classmethod
    def load(cls, path: str | Path) -> BuildingSpec:
        return cls.from_dict(json.loads(Path(path).read_text()))


def sha256_file(path: str | Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()
