"""The rasteriser against pybullet's TinyRenderer, and the label renders."""

import numpy as np
import pytest

from midbench.envs import splits
from midbench.envs.buildings import SEMANTIC_CLASSES
from midbench.envs.episodes import sample_start
from midbench.envs.meshes import scene_from_spec
from midbench.envs.simulator import FAR, Pose, Simulator


@pytest.fixture(scope="module")
def sims():
    scene = scene_from_spec(splits.load_spec("large_val_01"))
    made = {r: Simulator(scene, 96, renderer=r) for r in ("raster", "tiny")}
    for sim in made.values():
        sim.add_crate()
        sim.place_crate(*scene.rooms[0].rect[:2], 0.3)
    yield made
    for sim in made.values():
        sim.close()


def _poses(sim, count=25):
    rng = np.random.default_rng(4)
    return [sample_start(rng, sim) for _ in range(count)]


def test_raster_and_tinyrenderer_see_the_same_scene(sims):
    """Two independent renderers agree on what each pixel shows and how far it is."""
    agreement, depth_error = [], []
    for pose in _poses(sims["raster"]):
        a, b = sims["raster"].render_labels(pose), sims["tiny"].render_labels(pose)
        agreement.append((a["segment_semantic"] == b["segment_semantic"]).mean())
        depth_error.append(np.median(np.abs(a["depth_zbuffer"] - b["depth_zbuffer"]) / b["depth_zbuffer"]))
        # colours: same textures, similar light (the two shade differently)
        assert np.abs(a["rgb"].astype(int) - b["rgb"].astype(int)).mean() < 40
    assert np.median(agreement) > 0.97 and min(agreement) > 0.9
    assert max(depth_error) < 0.03


def test_rgb_is_a_fresh_deterministic_array(sims):
    sim = sims["raster"]
    pose = _poses(sim, 1)[0]
    first = sim.render_rgb(pose)
    second = sim.render_rgb(pose)
    assert first is not second and (first == second).all()
    first[:] = 0
    assert (sim.render_rgb(pose) == second).all()
    assert first.shape == (96, 96, 3) and first.dtype == np.uint8


def test_labels_are_consistent(sims):
    sim = sims["raster"]
    bottom_row_floor = []
    for pose in _poses(sim, 10):
        labels = sim.render_labels(pose)
        depth, normal, semantic = labels["depth_zbuffer"], labels["normal"], labels["segment_semantic"]
        assert (depth > 0).all() and (depth <= FAR).all()
        assert (labels["depth_euclidean"] >= depth - 1e-5).all()
        hit = depth < FAR
        assert np.allclose(np.linalg.norm(normal[hit], axis=-1), 1.0, atol=1e-5)
        floor = semantic == SEMANTIC_CLASSES.index("floor")
        ceiling = semantic == SEMANTIC_CLASSES.index("ceiling")
        bottom_row_floor.append(floor[-1].mean())
        assert np.allclose(normal[floor], [0, 1, 0], atol=1e-6)  # floors face up
        assert np.allclose(normal[ceiling], [0, -1, 0], atol=1e-6)
        assert semantic.max() < len(SEMANTIC_CLASSES)
        assert labels["room"].min() >= -1 and labels["room"].max() < len(sim.scene.rooms)
        assert labels["camera_room_type"] >= 0
        # floor pixels lie in a room, and the room type image follows the room image
        assert not floor.any() or (labels["room"][floor] >= 0).mean() > 0.95
        assert ((labels["room"] >= 0) == (labels["room_type"] >= 0)).all()
    assert np.median(bottom_row_floor) > 0.5  # looking level from 0.8 m, the image bottom is mostly floor


def test_crate_moves_in_both_renderers(sims):
    for sim in sims.values():
        pose = Pose(*_poses(sims["raster"], 1)[0].as_array())
        ahead = pose.forward(1.2)
        sim.place_crate(ahead.x, ahead.y, 0.0)
        labels = sim.render_labels(pose)
        crate = labels["segment_semantic"] == SEMANTIC_CLASSES.index("crate")
        assert crate.mean() > 0.05
        sim.place_crate(-1000, -1000, 0.0)
        assert not (sim.render_labels(pose)["segment_semantic"] == SEMANTIC_CLASSES.index("crate")).any()
        # the crate's labelled pixels are the ones it changes (diagnose.py's sighted yardstick relies on it)
        assert ((labels["rgb"] != sim.render_rgb(pose)).any(-1) == crate).mean() > 0.99


def test_the_agent_body_is_invisible(sims):
    """Collision checks move the agent's cylinder around; no renderer may show it."""
    for sim in sims.values():
        pose = _poses(sims["raster"], 1)[0]
        before = sim.render_rgb(pose)
        ahead = pose.forward(0.8)
        sim.collides(ahead.x, ahead.y)
        assert (sim.render_rgb(pose) == before).all()


def test_mip_pyramid_halves_each_level_and_keeps_the_mean():
    from midbench.envs.raster import mip_pyramid

    image = np.random.default_rng(0).integers(0, 256, (64, 32, 3), dtype=np.uint8)
    levels = mip_pyramid(image)
    assert [level.shape[:2] for level in levels] == [(64, 32), (32, 16), (16, 8), (8, 4), (4, 2), (2, 1), (1, 1)]
    for level in levels:
        assert np.allclose(level.mean((0, 1)), image.mean((0, 1)), atol=1e-3)


@pytest.mark.slow
def test_mipmapped_textures_shimmer_less_and_change_only_texture_colours():
    from midbench.gallery import frame_statistics, random_views

    nearest = frame_statistics("test", views=24, resolution=64, texture_filter="nearest")
    mipmap = frame_statistics("test", views=24, resolution=64, texture_filter="mipmap")
    assert mipmap["shimmer"] < 0.6 * nearest["shimmer"]
    a, _ = random_views("test", 6, 64, seed=2, texture_filter="mipmap")
    b, _ = random_views("test", 6, 64, seed=2, texture_filter="mipmap")
    c, _ = random_views("test", 6, 64, seed=2, texture_filter="nearest")
    assert np.array_equal(a, b)  # deterministic
    assert np.abs(a.astype(int) - c.astype(int)).mean() < 25  # the same scene, prefiltered
    with pytest.raises(ValueError, match="allowed: nearest, mipmap"):
        Simulator(scene_from_spec(splits.load_spec(splits.buildings("MidNav", "val")[0])), 16, texture_filter="cubic")


def _wall_view(distance: float, texture_filter: str) -> np.ndarray:
    """A 64 x 64 view of a large wall ``distance`` metres ahead, textured with one-texel checkers."""
    import trimesh

    from midbench.envs.raster import RasterScene

    scene = RasterScene(texture_filter)
    checkers = (np.indices((64, 64)).sum(0) % 2 * 255).astype(np.uint8)
    texture = scene.texture("checkers", np.repeat(checkers[..., None], 3, -1))
    y, z = 60.0, 60.0  # half-sizes: the wall fills the view
    vertices = np.array([[distance, y, -z], [distance, -y, -z], [distance, -y, z], [distance, y, z]])
    mesh = trimesh.Trimesh(vertices, [[0, 1, 2], [0, 2, 3]], process=False)  # facing the camera (-x)
    scene.add_mesh(0, mesh, vertices[:, 1:], texture, (1, 1, 1, 1))
    return scene.draw([0.0, 0.0, 0.0], 0.0, 64, np.tan(np.radians(37.5)), 0.05, 1000.0)[0].astype(float)


def test_mipmaps_pick_the_full_texture_up_close_and_a_prefiltered_level_far_away():
    near_mip, near_nearest = _wall_view(0.5, "mipmap"), _wall_view(0.5, "nearest")
    assert np.array_equal(near_mip, near_nearest)  # texels as large as pixels: level 0, the same texels
    far_mip, far_nearest = _wall_view(20.0, "mipmap"), _wall_view(20.0, "nearest")
    assert far_nearest.std() > 50  # nearest texels alias into black and white noise
    assert far_mip.std() < 5 and abs(far_mip.mean() - near_nearest.mean()) < 10  # the checkers' average grey


def test_only_tinyrenderer_writes_scene_textures_to_a_folder_and_close_removes_it(tmp_path, monkeypatch):
    """Sweep workers exit without finalizers: a raster-only simulator must not leave a temp folder."""
    import tempfile

    from PIL import Image

    from midbench.envs.buildings import data_path

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    scene = scene_from_spec(splits.load_spec("large_val_01"))
    name = next(part.texture for part in scene.parts if part.name == "walls")
    scene.texture_images = {name: np.asarray(Image.open(data_path("textures", f"{name}.png")).convert("RGB"))}
    bank_only = Simulator(scene_from_spec(splits.load_spec("large_val_01")), 32)
    raster = Simulator(scene, 32)
    assert list(tmp_path.iterdir()) == []
    pose = _poses(raster, 1)[0]
    assert np.array_equal(raster.render_rgb(pose), bank_only.render_rgb(pose))  # the scene's copy is the same image
    tiny = Simulator(scene, 32, renderer="tiny")
    assert [p.name.startswith("midbench-textures-") for p in tmp_path.iterdir()] == [True]
    for sim in (bank_only, raster, tiny):
        sim.close()
    assert list(tmp_path.iterdir()) == []
