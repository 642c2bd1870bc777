"""Writes the frozen benchmark data: textures, building specs, episode lists, the manifest.

``midbench make-splits DIR`` runs :func:`freeze` into a directory; with ``--check`` it compares
the result with the shipped ``envs/data``. Everything follows from the seeds below, so the same
command gives the same bytes. The areas are the paper's: MidNav trains in about 40 m^2 and tests
in about 416 m^2 (ten buildings); MidExplore and MidPlan train in about 155 m^2 and test in about
1270 m^2 (ten buildings).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from PIL import Image

from .buildings import BuildingSpec, sha256_file
from .episodes import SAMPLERS
from .generator import generate_building
from .meshes import scene_from_spec
from .simulator import Simulator
from .textures import TEXTURES_PER_SPLIT, make_crate_texture, make_texture, texture_names

BENCHMARK_VERSION = "1.0"
FAMILY_OF_TASK = {"MidNav": "nav", "MidExplore": "large", "MidPlan": "large"}
# Total episode-region area (m^2) per family and split (paper for train and test).
SPLIT_AREA = {
    ("nav", "train"): 40.2, ("nav", "val"): 3 * 41.6, ("nav", "test"): 415.6,
    ("large", "train"): 154.9, ("large", "val"): 3 * 127.0, ("large", "test"): 1270.1,
}
BUILDINGS_PER_SPLIT = {"train": 1, "val": 3, "test": 10}
MAX_ROOM_AREA = {"nav": 16.0, "large": 22.0}
EPISODES_PER_BUILDING = {"val": 50, "test": 100}
FOOTPRINT_PER_REGION = 1.07  # walls take about a tenth of a footprint
SEED = 20190211


def _building_areas(family: str, split: str) -> list[float]:
    count = BUILDINGS_PER_SPLIT[split]
    weights = np.random.default_rng([SEED, len(family), len(split)]).uniform(0.75, 1.25, count)
    return list(SPLIT_AREA[family, split] * weights / weights.sum())


def _good_building(spec) -> bool:
    """Connected free floor covering most of the rooms, so episodes span the whole building."""
    sim = Simulator(scene_from_spec(spec), 16)
    try:
        fits_area = sim.navgrid.fits.sum() * 0.01
        return fits_area > 0.55 * spec.area
    finally:
        sim.close()


def _write(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)


def freeze(out: Path, log=print) -> dict:
    out = Path(out)
    for split in TEXTURES_PER_SPLIT:
        for i, name in enumerate(texture_names(split)):
            (out / "textures").mkdir(parents=True, exist_ok=True)
            Image.fromarray(make_texture(split, i)).save(out / "textures" / f"{name}.png", optimize=False)
    Image.fromarray(make_crate_texture()).save(out / "textures" / "crate.png", optimize=False)

    names: dict[tuple[str, str], list[str]] = {}
    info = {}
    for (family, split), _ in SPLIT_AREA.items():
        names[family, split] = []
        for i, area in enumerate(_building_areas(family, split)):
            name = f"{family}_{split}_{i:02d}"
            for attempt in range(50):
                seed = SEED + 1000 * attempt + 7 * i + 101 * len(family) + 13 * len(split)
                spec = generate_building(name, split, family, area * FOOTPRINT_PER_REGION,
                                         MAX_ROOM_AREA[family], texture_names(split), seed)
                if _good_building(spec):
                    break
            else:
                raise RuntimeError(f"no good building found for {name}")
            _write(out / "buildings" / f"{name}.json", spec.to_json())
            names[family, split].append(name)
            info[name] = {"split": split, "family": family, "area_m2": round(spec.area, 2),
                          "rooms": len(spec.rooms), "objects": len(spec.objects)}
            log(f"{name}: {spec.area:.1f} m^2, {len(spec.rooms)} rooms, {len(spec.objects)} objects")

    for task, family in FAMILY_OF_TASK.items():
        for split, count in EPISODES_PER_BUILDING.items():
            for b, name in enumerate(names[family, split]):
                sim = Simulator(scene_from_spec(BuildingSpec.load(out / "buildings" / f"{name}.json")), 16)
                if task == "MidNav":
                    sim.add_crate()
                rng = np.random.default_rng([SEED, len(task), b, len(split)])
                episodes = [SAMPLERS[task](rng, sim, split, f"{name}/{k:03d}").to_dict() for k in range(count)]
                sim.close()
                _write(out / "episodes" / task / f"{name}.json", json.dumps(episodes, indent=0) + "\n")
            log(f"{task} {split}: {count} episodes in each of {len(names[family, split])} buildings")

    data_files = [p for p in sorted(out.rglob("*")) if p.is_file() and p.name != "splits.json"]
    files = {str(p.relative_to(out)): sha256_file(p) for p in data_files}
    manifest = {
        "benchmark_version": BENCHMARK_VERSION,
        "tasks": {task: {split: names[family, split] for split in BUILDINGS_PER_SPLIT}
                  for task, family in FAMILY_OF_TASK.items()},
        "buildings": info,
        "files": files,
    }
    _write(out / "splits.json", json.dumps(manifest, indent=1, sort_keys=True) + "\n")
    return manifest
