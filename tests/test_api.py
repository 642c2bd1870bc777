"""The gymnasium contract: check_env, registration without import, vector envs, wrappers."""

import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from conftest import ENV_IDS
from gymnasium.utils.env_checker import check_env
from gymnasium.wrappers import FrameStackObservation

from midbench.envs.topdown import HEIGHT, LEGEND_HEIGHT

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_check_env_passes_without_warnings(env_id, make_env):
    env = make_env(env_id, render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=False)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_check_env_on_a_test_building(env_id, make_env):
    env = make_env(env_id, split="test", building=None)
    check_env(env.unwrapped)


def test_make_with_module_prefix_needs_no_import():
    code = ("import gymnasium as gym\n"
            "for e in ['MidNav-v0', 'MidExplore-v0', 'MidPlan-v0']:\n"
            "    env = gym.make('midbench:' + e)\n"
            "    obs, info = env.reset(seed=0)\n"
            "    print(e, env.spec.max_episode_steps, sorted(obs))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert "MidNav-v0 400 ['rgb']" in out
    assert "MidExplore-v0 1000 ['map', 'rgb']" in out
    assert "MidPlan-v0 400 ['rgb', 'target']" in out


def test_a_clone_named_midbench_in_the_working_directory_gives_way_to_the_installed_package(tmp_path):
    """Python from the folder above a clone named ``midbench`` takes the clone for the package; the
    clone's root ``__init__.py`` imports the installed MidBench instead (or says it is not installed)."""
    import midbench

    clone = tmp_path / "midbench"
    clone.mkdir()
    shutil.copy(ROOT / "__init__.py", clone)  # all of a clone's root that Python reads here
    code = "import midbench, gymnasium as gym; gym.make('MidNav-v0'); print(midbench.__file__)"
    found = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True)
    assert found.returncode == 0, found.stderr
    assert Path(found.stdout.strip()) == Path(midbench.__file__)
    bare = subprocess.run([sys.executable, "-S", "-c", "import midbench"], cwd=tmp_path, capture_output=True, text=True)
    assert f"{clone} is a clone of MidBench, which is not installed: install it" in bare.stderr


@pytest.mark.parametrize("mode", ["sync", "async"])
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_make_vec(env_id, mode):
    envs = gym.make_vec(env_id, num_envs=2, vectorization_mode=mode, resolution=32)
    try:
        obs, info = envs.reset(seed=5)
        assert obs["rgb"].shape == (2, 32, 32, 3)
        for _ in range(30):
            obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())
        assert obs["rgb"].dtype == np.uint8 and reward.shape == (2,)
        assert np.isfinite(reward).all()
        assert list(info["building"]) == [info["building"][0]] * 2
        # different seeds per sub-env give different episodes
        assert not np.allclose(info["pose"][0], info["pose"][1])
    finally:
        envs.close()


def test_frame_stack_wrapper_on_dict_observations(make_env):
    env = FrameStackObservation(make_env("MidPlan-v0"), 4)
    obs, _ = env.reset(seed=0)
    assert obs["rgb"].shape == (4, 64, 64, 3) and obs["target"].shape == (4, 3)
    obs, *_ = env.step(1)
    assert env.observation_space.contains(obs)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_render_shows_map_beside_first_person_view(env_id, make_env):
    env = make_env(env_id, render_mode="rgb_array", resolution=32)
    env.reset(seed=1)
    for action in [0, 0, 1, 0, 0]:
        env.step(action)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[0] == HEIGHT + LEGEND_HEIGHT
    assert frame.shape[1] > HEIGHT + 100  # the map is beside the 256-pixel first-person view
    # the first-person half is the current observation, upscaled
    view = frame[:HEIGHT, -HEIGHT:]
    assert (view[::8, ::8] == env.unwrapped.frame).all()
    # the agent (red) is drawn on the map
    map_half = frame[:HEIGHT, :-HEIGHT - 4]
    assert ((map_half[..., 0] > 200) & (map_half[..., 1] < 60)).any()
    # the legend has a strip of its own under both pictures: nothing is drawn over the map
    unwrapped = env.unwrapped
    drawn = np.asarray(unwrapped._topdown.map(unwrapped.pose, unwrapped.path, **unwrapped._render_marks()))
    top = (HEIGHT - drawn.shape[0]) // 2
    assert (frame[top:top + drawn.shape[0], :drawn.shape[1]] == drawn).all()
    strip = frame[HEIGHT:]
    assert ((strip[..., 0] > 200) & (strip[..., 1] < 60)).any()  # the agent's swatch
