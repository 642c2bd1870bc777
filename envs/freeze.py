"""Writes the frozen benchmark data: textures, building specs, episode lists, the manifest.

``midbench make-splits DIR`` runs :func:`freeze` into a directory; with ``--check`` it compares
the result with the shipped ``envs/data``. Everything follows from the seeds below, so the same
command gives the same bytes. The areas are the paper's: MidNav trains in about 40 m^2 and tests
in about 416 m^2 (ten buildings); MidExplore and MidPlan train in about 155 m^2 and test in about
1270 m^2 (ten buildings).

Besides the RL splits there is the ``vision`` split: :data:`VISION_BUILDINGS` buildings of each
family, with textures and generator seeds of their own, used only to render the feature bank's
training frames (as the paper's encoders were trained on hundreds of buildings, not the policy's
one); no task has episodes in it.

Test protocol (:data:`EPISODES`): one complete test evaluation of one seed costs at most
:data:`TEST_STEP_BUDGET` env steps (episodes x step limit) on every task; the main test building
keeps most episodes (the paper's main-building result), the other nine enough each for the ranks
of agents on them (the paper's universality check); val costs less than test.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
from PIL import Image

from .buildings import DATA_SPLITS, RL_SPLITS, BuildingSpec, sha256_file
from .episodes import SAMPLERS
from .generator import generate_building
from .meshes import scene_from_spec
from .simulator import Simulator
from .tasks import TASKS
from .textures import make_crate_texture, make_texture, texture_names

BENCHMARK_VERSION = "2.1"
FAMILY_OF_TASK = {spec.name: spec.family for spec in TASKS.values()}
VISION_BUILDINGS = 64  # per family
# Total episode-region area (m^2) per family and split (paper for train and test).
SPLIT_AREA = {
    ("nav", "train"): 40.2, ("nav", "val"): 3 * 41.6, ("nav", "test"): 415.6,
    ("large", "train"): 154.9, ("large", "val"): 3 * 127.0, ("large", "test"): 1270.1,
    ("nav", "vision"): VISION_BUILDINGS * 41.6, ("large", "vision"): VISION_BUILDINGS * 127.0,
}
BUILDINGS_PER_SPLIT = {"train": 1, "val": 3, "test": 10, "vision": VISION_BUILDINGS}
MAX_ROOM_AREA = {"nav": 16.0, "large": 22.0}
TEST_STEP_BUDGET = 150_000
# Frozen episodes per building: (main test building, each other test building, each val building).
EPISODES = {"MidNav": (105, 30, 40), "MidExplore": (42, 12, 15), "MidPlan": (105, 30, 40)}
FOOTPRINT_PER_REGION = 1.07  # walls take about a tenth of a footprint
SEED = 20190211


def episodes_per_building(task: str, split: str, index: int) -> int:
    main, other, val = EPISODES[task]
    return val if split == "val" else (main if index == 0 else other)


def _building_seed(family: str, split: str, index: int, attempt: int) -> int:
    """The generator's seed: distinct for every family, split, building and attempt."""
    digest = hashlib.sha256(f"{SEED}/{family}/{split}/{index}/{attempt}".encode()).digest()
    return int.from_bytes(digest[:8], "little")


def _building_areas(family: str, split: str) -> list[float]:
    count = BUILDINGS_PER_SPLIT[split]
    weights = np.random.default_rng([SEED, len(family), len(split)]).uniform(0.75, 1.25, count)
    return list(SPLIT_AREA[family, split] * weights / weights.sum())


def _scene(spec: BuildingSpec, out: Path):
    """The building's scene with its textures read from ``out`` (the data being written, not the shipped data)."""
    scene = scene_from_spec(spec)
    scene.texture_images = {name: np.asarray(Image.open(out / "textures" / f"{name}.png"))
                            for name in sorted(spec.textures() | {"crate"})}
    return scene


def _good_building(spec, out: Path) -> bool:
    """Connected free floor covering most of the rooms, so episodes span the whole building."""
    sim = Simulator(_scene(spec, out), 16)
    try:
        fits_area = sim.navgrid.fits.sum() * 0.01
        return fits_area > 0.55 * spec.area
    finally:
        sim.close()


def _write(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)


def make_buildings(out: Path, family: str, split: str, areas: list[float], seed_of, info: dict, log) -> list[str]:
    """Generate and write the split's buildings of ``family``, one per area (m^2 of episode region):
    building ``i`` takes generator seeds ``seed_of(i, attempt)`` until it is a good building.
    Records each in ``info``; returns their names."""
    names = []
    for i, area in enumerate(areas):
        name = f"{family}_{split}_{i:02d}"
        for attempt in range(50):
            spec = generate_building(name, split, family, area * FOOTPRINT_PER_REGION, MAX_ROOM_AREA[family],
                                     seed_of(i, attempt))
            if _good_building(spec, out):
                break
        else:
            raise RuntimeError(f"no good building found for {name}")
        _write(out / "buildings" / f"{name}.json", spec.to_json())
        names.append(name)
        info[name] = {"split": split, "family": family, "area_m2": round(spec.area, 2),
                      "rooms": len(spec.rooms), "objects": len(spec.objects)}
        log(f"{name}: {spec.area:.1f} m^2, {len(spec.rooms)} rooms, {len(spec.objects)} objects")
    return names


def write_episodes(out: Path, task: str, split: str, protocol_split: str, names: list[str], rng_of, log) -> None:
    """Draw and write ``task``'s frozen episodes of the buildings ``names`` (written under ``out``):
    building ``b`` draws with ``rng_of(b)``, as many episodes and in the distance bands as
    ``protocol_split`` (val or test) has."""
    for b, name in enumerate(names):
        sim = Simulator(_scene(BuildingSpec.load(out / "buildings" / f"{name}.json"), out), 16)
        if task == "MidNav":
            sim.add_crate()
        rng = rng_of(b)
        count = episodes_per_building(task, protocol_split, b)
        episodes = [SAMPLERS[task](rng, sim, protocol_split, f"{name}/{k:03d}").to_dict() for k in range(count)]
        sim.close()
        _write(out / "episodes" / task / f"{name}.json", json.dumps(episodes, indent=0) + "\n")
    counts = [episodes_per_building(task, protocol_split, b) for b in range(len(names))]
    log(f"{task} {split}: {sum(counts)} episodes in {len(counts)} buildings ({counts[0]} in the first)")


def file_checksums(out: Path, manifest_name: str) -> dict[str, str]:
    """Every data file under ``out`` (the manifest aside) by its path and SHA-256."""
    data_files = [p for p in sorted(out.rglob("*")) if p.is_file() and p.name != manifest_name]
    return {str(p.relative_to(out)): sha256_file(p) for p in data_files}


def freeze(out: Path, log=print) -> dict:
    """Regenerate the benchmark's frozen data under ``out`` from the seeds in this file: textures,
    building specs, each task's val and test episode lists and the manifest (returned), exactly as
    shipped (``midbench make-splits --check`` compares byte for byte)."""
    out = Path(out)
    (out / "textures").mkdir(parents=True, exist_ok=True)
    for split in DATA_SPLITS:
        for name in texture_names(split):
            Image.fromarray(make_texture(name)).save(out / "textures" / f"{name}.png", optimize=False)
    Image.fromarray(make_crate_texture()).save(out / "textures" / "crate.png", optimize=False)

    names: dict[tuple[str, str], list[str]] = {}
    info = {}
    for (family, split), _ in SPLIT_AREA.items():
        names[family, split] = make_buildings(
            out, family, split, _building_areas(family, split),
            lambda i, attempt, family=family, split=split: _building_seed(family, split, i, attempt), info, log)

    for task, family in FAMILY_OF_TASK.items():
        for split in ("val", "test"):
            write_episodes(out, task, split, split, names[family, split],
                           lambda b, task=task, split=split: np.random.default_rng([SEED, len(task), b, len(split)]),
                           log)

    files = file_checksums(out, "splits.json")
    manifest = {
        "benchmark_version": BENCHMARK_VERSION,
        "tasks": {task: {split: names[family, split] for split in RL_SPLITS}
                  for task, family in FAMILY_OF_TASK.items()},
        "vision": sorted(names["nav", "vision"] + names["large", "vision"]),
        "buildings": info,
        "files": files,
    }
    _write(out / "splits.json", json.dumps(manifest, indent=1, sort_keys=True) + "\n")
    return manifest
