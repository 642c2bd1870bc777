"""The frozen splits: checksums, disjointness, the paper's areas, the frozen episode lists."""

import json
import math
import shutil
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from edit_loop import representatives

from midbench.envs import splits
from midbench.envs.buildings import BuildingSpec, data_path, sha256_file
from midbench.envs.episodes import NAV_DISTANCE, PLAN_MAX_DETOUR, SUCCESS_DISTANCE, crate_distance
from midbench.envs.meshes import scene_from_spec
from midbench.envs.simulator import Simulator

# Pinned here as well as in the package: changing the frozen data takes two deliberate edits.
FROZEN_MANIFEST_SHA256 = "b71ec66559a39cdc2a835bd8a3e41682d998dd258df25a65a272d561c83b9fc0"


def test_manifest_is_the_pinned_one():
    assert splits.MANIFEST_SHA256 == FROZEN_MANIFEST_SHA256
    assert sha256_file(data_path("splits.json")) == FROZEN_MANIFEST_SHA256


def test_every_data_file_matches_its_checksum_and_none_is_unlisted():
    files = splits.manifest()["files"]
    on_disk = {str(p.relative_to(data_path())) for p in data_path().rglob("*") if p.is_file()} - {"splits.json"}
    assert on_disk == set(files)
    for relative, digest in files.items():
        assert sha256_file(data_path(relative)) == digest, relative


def test_a_tampered_building_is_refused(tmp_path, monkeypatch):
    copy = tmp_path / "data"
    shutil.copytree(data_path(), copy)
    spec_path = copy / "buildings" / "nav_test_03.json"
    spec = json.loads(spec_path.read_text())
    spec["walls"] = spec["walls"][1:]
    spec_path.write_text(json.dumps(spec))
    monkeypatch.setattr(splits, "data_path", lambda *parts: copy.joinpath(*parts))
    with pytest.raises(splits.FrozenDataError, match="nav_test_03.json"):
        splits.load_spec("nav_test_03")
    splits.load_spec("nav_test_04")  # the others still load


def test_buildings_and_textures_are_disjoint_across_splits():
    manifest = splits.manifest()
    owner_of_building, owner_of_texture = {}, {}
    for by_split in manifest["tasks"].values():
        for split, names in by_split.items():
            for name in names:
                assert owner_of_building.setdefault(name, split) == split
                spec = splits.load_spec(name)
                assert spec.split == split
                for texture in spec.textures():
                    assert texture.startswith(f"{split}_"), (name, texture)
                    assert owner_of_texture.setdefault(texture, split) == split
    for name in splits.vision_buildings():
        assert owner_of_building.setdefault(name, "vision") == "vision"
        spec = splits.load_spec(name)
        assert spec.split == "vision"
        for texture in spec.textures():
            assert texture.startswith("vision_") and owner_of_texture.setdefault(texture, "vision") == "vision"
    assert {"train", "val", "test", "vision"} == set(owner_of_building.values())


def test_the_vision_split_has_many_buildings_of_both_families_and_no_episodes():
    names = splits.vision_buildings()
    assert len(names) >= 100
    assert {splits.load_spec(n).family for n in names} == {"nav", "large"}
    files = splits.manifest()["files"]
    assert not [f for f in files if f.startswith("episodes/") and any(f"/{n}.json" in f for n in names)]


@pytest.mark.parametrize("task", splits.TASKS)
def test_a_complete_test_evaluation_of_one_seed_fits_the_step_budget_and_val_costs_less(task):
    import gymnasium as gym

    from midbench.envs.freeze import TEST_STEP_BUDGET

    limit = gym.spec(f"{task}-v0").max_episode_steps
    episodes = {split: [len(splits.load_episodes(task, n)) for n in splits.buildings(task, split)]
                for split in ("val", "test")}
    assert sum(episodes["test"]) * limit <= TEST_STEP_BUDGET
    assert sum(episodes["val"]) < sum(episodes["test"])
    main, *others = episodes["test"]
    assert main >= 40 and main > max(others) and min(others) >= 12  # main building result, per-building ranks


@pytest.mark.parametrize("task,train_area,test_area", [("MidNav", 40.2, 415.6), ("MidExplore", 154.9, 1270.1),
                                                       ("MidPlan", 154.9, 1270.1)])
def test_split_areas_are_the_papers(task, train_area, test_area):
    area = {split: sum(splits.load_spec(n).area for n in splits.buildings(task, split)) for split in splits.SPLITS}
    assert area["train"] == pytest.approx(train_area, rel=0.02)
    assert area["test"] == pytest.approx(test_area, rel=0.02)
    assert len(splits.buildings(task, "test")) >= 10 and len(splits.buildings(task, "val")) >= 3


@pytest.mark.parametrize("task", representatives(splits.TASKS, keep=["MidNav"]))
def test_frozen_episodes_are_valid(task):
    from midbench.envs.freeze import episodes_per_building

    for split in ("val", "test"):
        for index, name in enumerate(splits.buildings(task, split)):
            episodes = splits.load_episodes(task, name)
            count = episodes_per_building(task, split, index)
            assert len(episodes) == count and len({e.episode_id for e in episodes}) == count
            sim = Simulator(scene_from_spec(splits.load_spec(name)), 16)
            try:
                for e in episodes:
                    x, y, yaw = e.start
                    assert sim.navgrid.fits_at([x, y]) and not sim.collides(x, y)
                    assert -math.pi <= yaw <= math.pi
                    if task == "MidNav":
                        lo, hi = NAV_DISTANCE[split]
                        assert lo <= math.hypot(e.goal[0] - x, e.goal[1] - y) <= hi
                        assert crate_distance([x, y], np.array(e.goal), e.goal_yaw) > SUCCESS_DISTANCE
                    if task == "MidPlan":
                        distance = math.hypot(e.goal[0] - x, e.goal[1] - y)
                        assert sim.navgrid.fits_at(e.goal) and distance >= 1.0
                        assert e.geodesic_distance <= PLAN_MAX_DETOUR * (distance - SUCCESS_DISTANCE)  # 2.1: local
                    if task != "MidExplore":
                        assert math.isfinite(e.geodesic_distance) and e.geodesic_distance > 0
            finally:
                sim.close()


def test_midplan_training_episodes_are_as_local_as_the_frozen_ones():
    env = gym.make("midbench:MidPlan-v0", split="train")
    for seed in range(12):
        env.reset(seed=seed)
        e = env.unwrapped.episode
        straight = math.dist(e.start[:2], e.goal) - SUCCESS_DISTANCE
        assert 0 < e.geodesic_distance <= PLAN_MAX_DETOUR * straight
    env.close()


def test_plan_goal_distances_follow_the_papers_distribution():
    distances = [math.dist(e.start[:2], e.goal) for n in splits.buildings("MidPlan", "test")
                 for e in splits.load_episodes("MidPlan", n)]
    assert np.mean(distances) == pytest.approx(5.0, abs=0.35)
    assert np.std(distances) == pytest.approx(math.sqrt(2), abs=0.3)


def test_split_hashes_differ_and_are_stable():
    hashes = {(t, s): splits.split_hash(t, s) for t in splits.TASKS for s in splits.SPLITS}
    assert hashes[("MidNav", "test")] != hashes[("MidPlan", "test")]
    assert hashes[("MidNav", "test")] == splits.split_hash("MidNav", "test")


@pytest.mark.slow
def test_make_splits_reproduces_the_shipped_data_byte_for_byte():
    result = subprocess.run([sys.executable, "-m", "midbench.cli", "make-splits", "--check"],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "identical to the shipped data" in result.stdout
    assert FROZEN_MANIFEST_SHA256 in result.stdout


def test_spec_round_trips_and_rejects_another_format():
    spec = splits.load_spec("nav_train_00")
    again = BuildingSpec.from_dict(json.loads(spec.to_json()))
    assert again == spec
    with pytest.raises(ValueError, match="format 99"):
        BuildingSpec.from_dict({**json.loads(spec.to_json()), "format": 99})
