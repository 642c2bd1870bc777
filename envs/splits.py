"""The frozen train / val / test splits: which buildings each task uses, and their checksums.

``envs/data/splits.json`` (the manifest) lists, per task and split, the building names, the
buildings of the ``vision`` split (frames for the feature bank only, never an RL episode), and the
SHA-256 of every data file (building specs, textures, frozen episode lists). Loading a building
checks its files against the manifest, and the manifest itself against
:data:`MANIFEST_SHA256`, so the benchmark cannot change silently: a changed file fails loudly,
and changing the splits on purpose means changing this constant and the benchmark version.
"""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path

from .buildings import RL_SPLITS, BuildingSpec, data_path, sha256_file, split_digest
from .episode import Episode
from .tasks import TASKS as TASK_TABLE

SPLITS = RL_SPLITS
TASKS = tuple(TASK_TABLE)
# The SHA-256 of envs/data/splits.json; `midbench make-splits` prints the new value.
MANIFEST_SHA256 = "b71ec66559a39cdc2a835bd8a3e41682d998dd258df25a65a272d561c83b9fc0"


class FrozenDataError(RuntimeError):
    """A shipped data file does not match the checksum the manifest pins."""


@lru_cache(maxsize=1)
def manifest() -> dict:
    path = data_path("splits.json")
    digest = sha256_file(path)
    if digest != MANIFEST_SHA256:
        raise FrozenDataError(
            f"{path} has SHA-256 {digest}, but this MidBench pins {MANIFEST_SHA256}: "
            "the frozen splits were changed; reinstall MidBench or run `midbench make-splits --check`"
        )
    return json.loads(path.read_text())


def benchmark_version() -> str:
    return manifest()["benchmark_version"]


def check_split(split: str) -> str:
    if split not in SPLITS:
        raise ValueError(f"split {split!r} is not allowed; allowed: {', '.join(SPLITS)}")
    return split


def buildings(task: str, split: str) -> list[str]:
    """Names of the buildings of ``task``'s ``split``; the first of test is the main test building."""
    return list(manifest()["tasks"][task][check_split(split)])


def vision_buildings() -> list[str]:
    """Names of the vision split's buildings: where the feature bank's training frames come from."""
    return list(manifest()["vision"])


def view_buildings(split: str) -> list[str]:
    """The buildings first-person views of a split are drawn from: both families' (MidNav's and
    MidExplore's) for the RL splits, the vision split's own."""
    if split == "vision":
        return vision_buildings()
    return sorted(set(buildings("MidNav", split)) | set(buildings("MidExplore", split)))


def _checked_path(relative: str) -> Path:
    expected = manifest()["files"].get(relative)
    path = data_path(relative)
    if expected is None:
        raise FrozenDataError(f"{relative} is not a file of the frozen splits")
    if not path.is_file() or sha256_file(path) != expected:
        raise FrozenDataError(f"{path} is missing or does not match its frozen checksum {expected}")
    return path


def load_spec(name: str) -> BuildingSpec:
    spec = BuildingSpec.load(_checked_path(f"buildings/{name}.json"))
    for texture in sorted(spec.textures()):
        _checked_path(f"textures/{texture}.png")
    _checked_path("textures/crate.png")
    return spec


def load_episodes(task: str, name: str) -> list[Episode]:
    data = json.loads(_checked_path(f"episodes/{task}/{name}.json").read_text())
    return [Episode.from_dict(e) for e in data]


def split_hash(task: str, split: str) -> str:
    """One SHA-256 over every file that defines ``task``'s ``split`` (specs, textures, episodes)."""
    names = buildings(task, split)
    textures = set().union(*(BuildingSpec.load(data_path(f"buildings/{n}.json")).textures() for n in names))
    return split_digest(manifest()["files"], task, names, textures)
