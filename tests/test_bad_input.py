"""Bad input fails at construction (or at the call) with a ValueError naming the value and what is allowed."""

import gymnasium as gym
import numpy as np
import pytest
import trimesh


@pytest.mark.parametrize("kwargs,message", [
    ({"split": "validation"}, r"split 'validation' is not allowed; allowed: train, val, test"),
    ({"building": "nav_test_00"}, r"building 'nav_test_00' is not in the train split of MidNav; allowed: nav_train_00"),
    ({"split": "test", "building": "atlantis"}, r"'atlantis' .* allowed: nav_test_00, nav_test_01"),
    ({"resolution": 15}, r"resolution 15 is not allowed; allowed: an integer from 16 to 512"),
    ({"resolution": 513}, r"resolution 513 is not allowed"),
    ({"resolution": 64.0}, r"resolution 64.0 is not allowed"),
    ({"resolution": "64"}, r"resolution '64' is not allowed"),
    ({"render_mode": "ansi"}, r"render_mode 'ansi' is not allowed; allowed: None, 'rgb_array'"),
    ({"renderer": "opengl"}, r"renderer 'opengl' is not allowed; allowed: 'raster', 'tiny'"),
    ({"building": "/no/such/home.obj"}, r"mesh file '/no/such/home.obj' does not exist"),
])
def test_bad_constructor_arguments(kwargs, message):
    with pytest.raises(ValueError, match=message):
        gym.make("MidNav-v0", **kwargs)


def test_mesh_without_floor(tmp_path):
    pillar = trimesh.creation.box(extents=[0.3, 0.3, 2.0])
    pillar.apply_transform(trimesh.transformations.rotation_matrix(0.4, [1, 0, 0]))  # no level face
    path = tmp_path / "pillar.obj"
    pillar.export(path)
    with pytest.raises(ValueError, match="holds no floor"):
        gym.make("MidExplore-v0", building=str(path))


@pytest.mark.parametrize("extent,offset", [((1e7, 4, 0.1), (0, 0, 0)), ((4, 4, 0.1), (1e18, 0, 0))])
def test_mesh_of_huge_coordinates(extent, offset, tmp_path):
    floor = trimesh.creation.box(extents=extent)
    floor.apply_translation(offset)
    path = tmp_path / "huge.obj"
    floor.export(path)
    with pytest.raises(ValueError, match=r"spans .* m, from .*; allowed: at most 500 m across, within 10000 m"):
        gym.make("MidExplore-v0", building=str(path))


def test_mesh_over_the_triangle_budget(tmp_path, monkeypatch):
    from midbench.envs import meshes

    monkeypatch.setattr(meshes, "MAX_MESH_TRIANGLES", 100)  # the same check as at 500,000, on a small file
    floor = trimesh.creation.box(extents=[4, 4, 0.1]).subdivide().subdivide()
    path = tmp_path / "dense.obj"
    floor.export(path)
    with pytest.raises(ValueError, match=r"has 192 triangles; allowed: at most 100"):
        gym.make("MidExplore-v0", building=str(path))


def test_mesh_of_an_unknown_format(tmp_path):
    path = tmp_path / "home.xyz"
    path.write_text("1 2 3\n")
    with pytest.raises(ValueError, match=r"suffix '.xyz'; allowed: .obj, .glb"):
        gym.make("MidExplore-v0", building=str(path))


def test_unreadable_mesh(tmp_path):
    path = tmp_path / "broken.glb"
    path.write_bytes(b"not a glb file")
    with pytest.raises(ValueError, match="could not be read|holds no triangles"):
        gym.make("MidPlan-v0", building=str(path))


@pytest.mark.parametrize("action", [3, -1, 1.5, "0", None, np.int64(7), True, np.bool_(False)])
def test_bad_actions(action, make_env):
    env = make_env("MidNav-v0", resolution=16)
    env.reset(seed=0)
    with pytest.raises((ValueError, AssertionError), match="action|Discrete"):
        env.step(action)


def test_numpy_actions_are_fine(make_env):
    env = make_env("MidNav-v0", resolution=16)
    env.reset(seed=0)
    env.step(np.int64(0))
    env.step(np.array(2))


@pytest.mark.parametrize("options,message", [
    ({"episode_idx": 3}, r"reset options \['episode_idx'\] are not allowed; allowed: \['episode', 'episode_index'\]"),
    ({"episode_index": 105}, r"episode_index 105 is not allowed; allowed: 0 to 104"),
    ({"episode_index": -1}, r"episode_index -1 is not allowed"),
    ({"episode": {"start": [1, 2]}}, r"episode start must be \[x, y, yaw\]"),
    ({"episode": {"begin": [1, 2, 0]}}, r"an episode needs 'start'"),
    ({"episode": {"start": [-50.0, 2.0, 0.0], "goal": [1, 1]}},
     r"episode start \(-50.0, 2.0\) is inside geometry or outside"),
    ({"episode": {"start": [0.0, 0.0, 0.0], "goal": [1, 1]}}, r"episode start \(0.0, 0.0\) is inside geometry"),
    ({"episode_index": True}, r"episode_index True is not allowed; allowed: 0 to 104"),
    ({"episode": 7}, r"an episode is a dict with 'start' and optionally .*, not int 7"),
    ({"episode": {"start": [1.0, 2.0, float("nan")]}}, r"episode start must be \[x, y, yaw\] of finite numbers"),
    ({"episode": {"start": [1.0, "2", 0.0]}}, r"episode start must be \[x, y, yaw\] of finite numbers"),
    ({"episode": {"start": [1.0, 2.0, 0.0], "goal": [float("nan"), 1.0]}}, r"episode goal must be \[x, y\]"),
    ({"episode": {"start": [1.0, 2.0, 0.0], "goal": [1.0, 2.0], "goal_yaw": "north"}},
     r"episode goal_yaw must be a finite number, got \['north'\]"),
])
def test_bad_reset_options(options, message, make_env):
    env = make_env("MidPlan-v0", split="test", resolution=16)
    with pytest.raises(ValueError, match=message):
        env.reset(options=options)


def test_hand_made_episode_needs_a_goal(make_env):
    env = make_env("MidNav-v0", resolution=16)
    _, info = env.reset(seed=0)
    with pytest.raises(ValueError, match=r"MidNav episodes need goal \[x, y\], got \[\]"):
        env.reset(options={"episode": {"start": list(info["pose"])}})


@pytest.mark.parametrize("task", ["MidNav-v0", "MidPlan-v0"])
@pytest.mark.parametrize("where", ["far away", "in a wall"])
def test_hand_made_goals_must_lie_on_free_floor(task, where, make_env):
    env = make_env(task, resolution=16)
    _, info = env.reset(seed=0)
    grid = env.unwrapped.sim.navgrid
    if where == "far away":
        goal = [1e6, 3.0]
    else:  # the centre of a floor-less or blocked cell inside the building's footprint
        rows, cols = np.nonzero(~grid.fits)
        goal = list(map(float, grid.cell_centers(rows[len(rows) // 2], cols[len(cols) // 2])))
    with pytest.raises(ValueError, match=r"episode goal .* is inside geometry or outside building .*agent fits"):
        env.reset(options={"episode": {"start": list(info["pose"]), "goal": goal}})


def test_calibration_floors_are_the_papers():
    from midbench.envs.explore import MidExploreEnv
    from midbench.envs.nav import MidNavEnv
    from midbench.envs.plan import MidPlanEnv
    assert (MidNavEnv.r_min(), MidExploreEnv.r_min(), MidPlanEnv.r_min()) == (-10.0, 0.0, -20.0)


def test_episode_index_on_the_sampled_train_split(make_env):
    env = make_env("MidPlan-v0", resolution=16)
    with pytest.raises(ValueError, match="episode_index needs a frozen episode list"):
        env.reset(options={"episode_index": 0})


def test_step_before_reset(make_env):
    env = make_env("MidPlan-v0", resolution=16, disable_env_checker=True)
    with pytest.raises(RuntimeError, match="reset"):
        env.unwrapped.step(0)


def test_mesh_too_small_for_the_task_fails_at_construction(tmp_path):
    """A 1.2 m x 1.2 m closet has floor, but no MidPlan goal 5 m away: refused now, not at reset."""
    floor = trimesh.creation.box(extents=[1.2, 1.2, 0.1])
    floor.apply_translation([0, 0, -0.05])
    path = tmp_path / "closet.obj"
    floor.export(path)
    with pytest.raises(ValueError, match=r"closet.obj' has no room for MidPlan episodes"):
        gym.make("MidPlan-v0", building=str(path))
    gym.make("MidExplore-v0", building=str(path)).close()  # exploring a closet is possible
