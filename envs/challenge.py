"""The challenge split: buildings and episodes that nobody outside a leaderboard server has seen.

:func:`make_challenge` runs the test split's recipe (the two families, ten buildings each with
test's total area and spread of sizes, test's room sizes, materials and number of textures, test's
episode counts and distance bands) with every seed drawn from a secret instead of the public
``SEED`` of :mod:`.freeze`: the textures, floor plans and episodes are new, their statistics are
test's. Its directory is laid out as ``envs/data`` (``textures/``, ``buildings/``,
``episodes/<task>/``) with the manifest ``challenge.json`` (every file's SHA-256); the manifest's
own SHA-256 pins the split as :data:`~.splits.MANIFEST_SHA256` pins the shipped ones.
:class:`ChallengeData` loads it back and checks each file it reads. The package ships the
generator, never a challenge split.
"""

from __future__ import annotations

import hashlib
import json
from functools import cached_property
from pathlib import Path

import numpy as np
from PIL import Image

from .buildings import CHALLENGE, BuildingSpec, sha256_file, split_digest
from .buildings import CHALLENGE_LIKE as LIKE
from .episode import Episode
from .freeze import (
    BENCHMARK_VERSION,
    BUILDINGS_PER_SPLIT,
    FAMILY_OF_TASK,
    SPLIT_AREA,
    _write,
    file_checksums,
    make_buildings,
    write_episodes,
)
from .meshes import Scene, scene_from_spec
from .textures import make_crate_texture, make_texture, texture_names

MANIFEST = "challenge.json"
MIN_SECRET_CHARACTERS = 16


class ChallengeDataError(RuntimeError):
    """A challenge split's file is missing or does not match its manifest, or the manifest its pin."""


def secret_seed(secret: str, *parts) -> int:
    """A 63-bit seed from the secret and what it is for (distinct for every part)."""
    digest = hashlib.sha256("/".join([secret, *map(str, parts)]).encode()).digest()
    return int.from_bytes(digest[:8], "little") >> 1


def _texture_offset(secret: str) -> int:
    return secret_seed(secret, "textures") % 2**40 * 100_000  # room for 1000 x material + index


def _areas(secret: str, family: str) -> list[float]:
    """Test's total area for the family, split among the buildings with test's spread of weights."""
    count = BUILDINGS_PER_SPLIT[LIKE]
    weights = np.random.default_rng(secret_seed(secret, family, "areas")).uniform(0.75, 1.25, count)
    return list(SPLIT_AREA[family, LIKE] * weights / weights.sum())


def check_secret(secret: str) -> str:
    secret = secret.strip()
    if len(secret) < MIN_SECRET_CHARACTERS:
        raise ValueError(f"a challenge secret has at least {MIN_SECRET_CHARACTERS} characters (it seeds buildings "
                         f"no one may guess); this one has {len(secret)}")
    return secret


def make_challenge(out: str | Path, secret: str, log=print) -> str:
    """Write a challenge split made from ``secret`` into ``out`` (an empty or new directory);
    returns the SHA-256 of its manifest, the value that pins it."""
    secret, out = check_secret(secret), Path(out)
    if out.exists() and any(out.iterdir()):
        raise ValueError(f"{out} is not empty: a challenge split is written into a new directory")
    (out / "textures").mkdir(parents=True)
    offset = _texture_offset(secret)
    for name in texture_names(CHALLENGE):
        Image.fromarray(make_texture(name, offset)).save(out / "textures" / f"{name}.png", optimize=False)
    Image.fromarray(make_crate_texture()).save(out / "textures" / "crate.png", optimize=False)
    info, names = {}, {}
    for family in sorted(set(FAMILY_OF_TASK.values())):
        names[family] = make_buildings(out, family, CHALLENGE, _areas(secret, family),
                                       lambda i, attempt, family=family: secret_seed(secret, family, i, attempt),
                                       info, log)
    for task, family in FAMILY_OF_TASK.items():
        write_episodes(out, task, CHALLENGE, LIKE, names[family],
                       lambda b, task=task: np.random.default_rng(secret_seed(secret, task, "episodes", b)), log)
    manifest = {"benchmark_version": BENCHMARK_VERSION, "split": CHALLENGE, "like": LIKE,
                "tasks": {task: names[family] for task, family in FAMILY_OF_TASK.items()},
                "buildings": info, "files": file_checksums(out, MANIFEST)}
    _write(out / MANIFEST, json.dumps(manifest, indent=1, sort_keys=True) + "\n")
    return sha256_file(out / MANIFEST)


class ChallengeData:
    """A challenge split's directory, read back: its buildings per task, their specs, scenes and
    frozen episodes, each file checked against the manifest, and the manifest against ``pinned``
    (its SHA-256 when the split was made) when given."""

    def __init__(self, root: str | Path, pinned: str | None = None):
        self.root = Path(root)
        path = self.root / MANIFEST
        if not path.is_file():
            raise ChallengeDataError(f"{self.root} is not a challenge split: it has no {MANIFEST}")
        self.sha256 = sha256_file(path)
        if pinned is not None and self.sha256 != pinned:
            raise ChallengeDataError(f"{path} has SHA-256 {self.sha256}, but the challenge is pinned to {pinned}: "
                                     "its files changed since it was made")
        self.manifest = json.loads(path.read_text())
        if self.manifest.get("benchmark_version") != BENCHMARK_VERSION:
            raise ChallengeDataError(f"{self.root} is a challenge split of benchmark "
                                     f"{self.manifest.get('benchmark_version')}; this MidBench is {BENCHMARK_VERSION}")

    def buildings(self, task: str) -> list[str]:
        """The task's challenge buildings; the first is the main one (as test's)."""
        return list(self.manifest["tasks"][task])

    def _checked(self, relative: str) -> Path:
        expected, path = self.manifest["files"].get(relative), self.root / relative
        if expected is None or not path.is_file() or sha256_file(path) != expected:
            raise ChallengeDataError(f"{path} is missing or does not match the challenge manifest")
        return path

    def load_spec(self, name: str) -> BuildingSpec:
        return BuildingSpec.load(self._checked(f"buildings/{name}.json"))

    def scene(self, name: str) -> Scene:
        """The building's scene, its textures read from the challenge directory."""
        spec = self.load_spec(name)
        scene = scene_from_spec(spec)
        scene.texture_images = {t: np.asarray(Image.open(self._checked(f"textures/{t}.png")))
                                for t in sorted(spec.textures() | {"crate"})}
        return scene

    def load_episodes(self, task: str, name: str) -> list[Episode]:
        data = json.loads(self._checked(f"episodes/{task}/{name}.json").read_text())
        return [Episode.from_dict(e) for e in data]

    @cached_property
    def split_hashes(self) -> dict[str, str]:
        """Per task, one SHA-256 over the files that define its challenge split (the manifest's
        entries of its buildings, episodes and textures), as :func:`~.splits.split_hash`."""
        hashes = {}
        for task in self.manifest["tasks"]:
            names = self.buildings(task)
            textures = set().union(*(self.load_spec(n).textures() for n in names))
            hashes[task] = split_digest(self.manifest["files"], task, names, textures)
        return hashes
