"""Any mesh file trimesh reads becomes a building; its navigable floor comes from the geometry."""

import math

import numpy as np
import pytest
import trimesh
from gymnasium.utils.env_checker import check_env


def _room(width=6.0, depth=4.0, wall=0.15, height=2.5, with_table=True) -> trimesh.Trimesh:
    """A closed room with a 1 m crate-like block and, optionally, a table (top at 0.75 m)."""
    parts = [trimesh.creation.box(extents=[width + 2 * wall, depth + 2 * wall, 0.1])]
    parts[0].apply_translation([0, 0, -0.05])
    walls = [(0, depth / 2 + wall / 2, width + 2 * wall, wall), (0, -depth / 2 - wall / 2, width + 2 * wall, wall),
             (width / 2 + wall / 2, 0, wall, depth), (-width / 2 - wall / 2, 0, wall, depth)]
    for dx, dy, ex, ey in walls:
        box = trimesh.creation.box(extents=[ex, ey, height])
        box.apply_translation([dx, dy, height / 2])
        parts.append(box)
    block = trimesh.creation.box(extents=[1.0, 1.0, 1.2])
    block.apply_translation([1.5, 0.0, 0.6])
    parts.append(block)
    if with_table:
        top = trimesh.creation.box(extents=[1.2, 0.8, 0.05])
        top.apply_translation([-1.5, 0.5, 0.75])
        parts.append(top)  # a floating top: only the ray from above finds it
    return trimesh.util.concatenate(parts)


@pytest.fixture
def room_obj(tmp_path):
    path = tmp_path / "room.obj"
    _room().export(path)
    return path


def test_obj_room_becomes_a_building(room_obj, make_env):
    env = make_env("MidExplore-v0", building=str(room_obj), resolution=32)
    grid = env.unwrapped.sim.navgrid
    assert grid.floor_area() == pytest.approx(6 * 4 + 2 * 0.15 * 10, abs=3.0)
    for xy in ([1.5, 0.0], [1.2, 0.3], [-1.5, 0.5]):  # inside the block, under the table
        assert not grid.fits_at(xy)
    assert grid.fits_at([0.0, -1.0]) and grid.fits_at([-2.0, -1.2])
    fits_area = grid.fits.sum() * 0.01
    # room minus a 0.2 m margin, the block and the table (both grown by the agent's radius)
    assert 10 < fits_area < 24 - 1.0 - 0.96
    check_env(env.unwrapped)


@pytest.mark.parametrize("env_id", ["MidNav-v0", "MidExplore-v0", "MidPlan-v0"])
def test_every_task_runs_in_a_mesh_building(env_id, room_obj, make_env):
    env = make_env(env_id, building=str(room_obj), resolution=32)
    sim = env.unwrapped.sim
    obs, info = env.reset(seed=0)
    assert info["building"] == str(room_obj)
    for _ in range(300):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert np.isfinite(reward) and not sim.collides(*info["pose"][:2])
        if terminated or truncated:
            env.reset()


def test_glb_is_turned_z_up(tmp_path, make_env):
    room = _room(with_table=False)
    room.apply_transform(trimesh.transformations.rotation_matrix(-math.pi / 2, [1, 0, 0]))  # z-up -> y-up
    path = tmp_path / "room.glb"
    room.export(path)
    env = make_env("MidPlan-v0", building=str(path), resolution=32)
    assert env.unwrapped.sim.navgrid.floor_area() == pytest.approx(25.5, abs=3.0)
    with pytest.raises(ValueError, match="up_axis"):
        from midbench.envs.meshes import scene_from_mesh
        scene_from_mesh(path, up_axis="x")


def test_floor_height_of_a_raised_scan(tmp_path, make_env):
    room = _room()
    room.apply_translation([10.0, -3.0, 4.2])  # scans rarely sit at the origin
    path = tmp_path / "raised.ply"
    room.export(path)
    env = make_env("MidNav-v0", building=str(path), resolution=32)
    assert env.unwrapped.sim.scene.floor_z == pytest.approx(4.2, abs=0.01)
    _, info = env.reset(seed=1)
    assert 10.0 - 3.0 < info["pose"][0] < 10.0 + 3.0
