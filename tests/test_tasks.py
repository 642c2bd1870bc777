"""Each task's reward, termination and info on scripted episodes."""

import math

import numpy as np
import pytest

from midbench.envs.buildings import SEMANTIC_CLASSES
from midbench.envs.episodes import SUCCESS_DISTANCE
from midbench.envs.simulator import FORWARD_STEP, TURN_STEP
from midbench.envs.tasks import CRATE_SIZE


def _free_line(env, length, clearance=0.45, seed=0):
    """A start pose with a straight, wide free corridor of ``length`` metres ahead of it."""
    sim = env.unwrapped.sim
    grid = sim.navgrid
    rng = np.random.default_rng(seed)
    rows, cols = np.nonzero(grid.fits & (grid.clearance > clearance))
    for k in rng.permutation(len(rows)):
        start = grid.cell_centers(rows[k], cols[k])
        for yaw in np.linspace(-math.pi, math.pi, 16, endpoint=False):
            direction = np.array([math.cos(yaw), math.sin(yaw)])
            points = start + np.linspace(0, length, int(length / 0.05) + 1)[:, None] * direction
            if all(grid.inside(p) and grid.clearance[grid.to_cell(p)] > clearance for p in points):
                return start, yaw
    raise AssertionError("no free line found")


def test_midnav_driving_straight_into_the_crate(make_env):
    env = make_env("MidNav-v0")
    start, yaw = _free_line(env, 2.3)
    crate = start + 2.0 * np.array([math.cos(yaw), math.sin(yaw)])
    shortest = 2.0 - CRATE_SIZE / 2 - SUCCESS_DISTANCE
    episode = {"start": [*start, yaw], "goal": list(crate), "goal_yaw": yaw, "geodesic_distance": shortest}
    obs, info = env.reset(seed=0, options={"episode": episode})
    assert not info["success"] and info["distance_to_goal"] == pytest.approx(2.0 - CRATE_SIZE / 2)
    rewards, terminated = [], False
    while not terminated:
        obs, reward, terminated, truncated, info = env.step(0)
        rewards.append(reward)
        assert not truncated
    # 2.0 m to the crate centre, 0.25 m to its face, success within 0.5 m of the face: 13 steps
    assert len(rewards) == math.ceil((2.0 - CRATE_SIZE / 2 - SUCCESS_DISTANCE) / FORWARD_STEP - 1e-9)
    assert rewards[:-1] == pytest.approx([-0.025] * (len(rewards) - 1))
    assert rewards[-1] == pytest.approx(10 - 0.025)
    assert info["success"] and info["collisions"] == 0
    assert info["spl"] == pytest.approx(1.0, abs=0.05)


def test_midnav_first_observation_shows_the_crate(make_env):
    env = make_env("MidNav-v0", resolution=64)
    start, yaw = _free_line(env, 2.3)
    for distance in (1.2, 1.6):  # a second episode must not show the first one's crate
        crate = start + distance * np.array([math.cos(yaw), math.sin(yaw)])
        obs, _ = env.reset(options={"episode": {"start": [*start, yaw], "goal": list(crate), "goal_yaw": 0.0}})
        labels = env.unwrapped.render_labels()
        assert (obs["rgb"] == labels["rgb"]).all()
        crate_pixels = labels["segment_semantic"] == SEMANTIC_CLASSES.index("crate")
        assert crate_pixels.mean() > 0.03
        assert np.median(labels["depth_zbuffer"][crate_pixels]) == pytest.approx(distance - CRATE_SIZE / 2, abs=0.15)


def test_midnav_test_episodes_show_their_crate(make_env):
    env = make_env("MidNav-v0", split="test", resolution=32)
    for index in range(20):
        obs, info = env.reset(options={"episode_index": index})
        assert (obs["rgb"] == env.unwrapped.render_labels()["rgb"]).all()


def test_midnav_times_out_after_400_steps(make_env):
    env = make_env("MidNav-v0")
    env.reset(seed=3)
    total, steps = 0.0, 0
    while True:
        _, reward, terminated, truncated, info = env.step(1)  # turning in place never reaches the crate
        total, steps = total + reward, steps + 1
        if terminated or truncated:
            break
    assert truncated and not terminated and steps == 400
    assert total == pytest.approx(-10.0)  # r_min of the calibration


def test_midplan_progress_success_and_collision_penalty(make_env):
    env = make_env("MidPlan-v0")
    start, yaw = _free_line(env, 3.0)
    goal = start + 2.05 * np.array([math.cos(yaw), math.sin(yaw)])
    obs, info = env.reset(options={"episode": {"start": [*start, yaw], "goal": list(goal), "geodesic_distance": 1.55}})
    assert obs["target"] == pytest.approx([2.05, 1.0, 0.0], abs=1e-5)
    env.step(1)  # turn left: the goal is now to the right
    obs, reward, *_ = env.step(2)
    assert reward == pytest.approx(-0.05)
    obs, reward, *_ = env.step(1)
    obs, reward, *_ = env.step(2)
    rewards = []
    terminated = False
    while not terminated:
        obs, reward, terminated, truncated, info = env.step(0)
        rewards.append(reward)
    assert rewards[0] == pytest.approx(FORWARD_STEP - 0.05)
    assert rewards[-1] == pytest.approx(FORWARD_STEP - 0.05 + 20.0, abs=1e-6)
    assert len(rewards) == 16  # from 2.05 m to within 0.5 m in 0.1 m steps
    assert info["success"] and info["spl"] == pytest.approx(1.55 / 1.6)


def test_midplan_wall_collision_costs_and_does_not_move(make_env):
    env = make_env("MidPlan-v0")
    sim = env.unwrapped.sim
    env.reset(seed=0)
    # turn and push forward until blocked
    for _ in range(200):
        _, reward, terminated, truncated, info = env.step(0)
        if info["collisions"]:
            break
    assert info["collisions"] == 1
    pose = info["pose"].copy()
    _, reward, *_, info = env.step(0)
    assert reward == pytest.approx(-0.05 - 0.25)
    assert (info["pose"] == pose).all() and info["collisions"] == 2
    assert sim.collides(*(pose[:2] + FORWARD_STEP * np.array([math.cos(pose[2]), math.sin(pose[2])])))


def test_midexplore_rewards_new_cells_only(make_env):
    env = make_env("MidExplore-v0")
    obs, info = env.reset(seed=2)
    assert info["coverage_cells"] >= 0
    seen = info["coverage_cells"]
    for _ in range(round(2 * math.pi / TURN_STEP) + 1):  # a full turn in place
        obs, reward, _, _, info = env.step(1)
        assert reward == pytest.approx(0.1 * (info["coverage_cells"] - seen))
        assert info["coverage_cells"] >= seen
        seen = info["coverage_cells"]
    assert seen >= 3
    # turning again sees nothing new
    for _ in range(round(2 * math.pi / TURN_STEP)):
        _, reward, _, _, info = env.step(1)
        assert reward == 0.0
    assert info["coverage_m2"] <= info["coverage_cells"] + 1e-9
    # the map shows the revealed cells around the agent, nothing beyond the scanner's reach
    revealed = obs["map"][..., 0] > 0
    rows, cols = np.nonzero(revealed)
    metres_per_pixel = 30 / 64
    distance = np.hypot(rows + 0.5 - 32, cols + 0.5 - 32) * metres_per_pixel
    assert revealed.any() and distance.max() < 1.5 + 2 * math.sqrt(2)


@pytest.mark.parametrize("env_id", ["MidNav-v0", "MidExplore-v0", "MidPlan-v0"])
def test_a_bump_keeps_the_frame_a_render_would_give(env_id, make_env):
    """A forward move into geometry is not rendered again (the pose is as it was): its frame is the
    one rendering the pose gives (whatever the caller did to the last one), and MidExplore's depth
    with it; MidExplore's map, kept while the pose and the revealed cells stay, is the one they give
    at every step."""
    env = make_env(env_id)
    inner = env.unwrapped
    obs, _ = env.reset(seed=1)
    rng = np.random.default_rng(0)
    bumps = checked = 0
    for _ in range(300):
        before = obs["rgb"].copy()
        obs["rgb"][:] = 0  # a caller's edit of its frame reaches nothing the env hands out later
        obs, _, terminated, truncated, info = env.step(int(rng.choice(3, p=[0.8, 0.1, 0.1])))
        if "map" in obs:
            assert np.array_equal(obs["map"], inner._window_map()) and obs["map"] is not inner._map[1]
        if info["collisions"] > bumps:
            bumps = info["collisions"]
            assert np.array_equal(obs["rgb"], before)
            if inner.needs_depth:
                rgb, depth = inner.sim.render_rgb_depth(inner.pose)
                assert np.array_equal(depth, inner.depth)
            else:
                rgb = inner.sim.render_rgb(inner.pose)
            assert np.array_equal(obs["rgb"], rgb)
            checked += 1
        if terminated or truncated:
            obs, _ = env.reset()
            bumps = 0
    assert checked > 10


def reveal_reference(sim, pose, depth, revealed, cell_floor_m2) -> int:
    """MidExplore's reveal in numpy from ``Simulator.scan``'s points (the env's, before it was
    compiled): marks ``revealed``, returns how many cells are new."""
    ij = np.floor((sim.scan(pose, depth) - sim.navgrid.origin) / 1.0).astype(int)
    rows, cols = revealed.shape
    ok = (ij[:, 0] >= 0) & (ij[:, 0] < cols) & (ij[:, 1] >= 0) & (ij[:, 1] < rows)
    r, c = ij[ok, 1], ij[ok, 0]
    floor = cell_floor_m2[r, c] > 0
    r, c = r[floor], c[floor]
    new = np.unique(r[~revealed[r, c]] * cols + c[~revealed[r, c]])
    revealed.flat[new] = True
    return len(new)


@pytest.mark.parametrize("building,resolution", [(None, 64), ("large_test_00", 64), (None, 16)])
def test_midexplore_reveals_the_cells_of_the_scanners_points(building, resolution, make_env):
    """The compiled reveal (the env's) marks what the scanner's points mark in numpy, step by step
    over random episodes, and from an empty grid with floor in every cell (every point counts)."""
    kwargs = {"split": "test", "building": building} if building else {}
    env = make_env("MidExplore-v0", resolution=resolution, **kwargs)
    inner = env.unwrapped
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    everywhere = np.ones_like(inner.cell_floor_m2)
    for step in range(300):
        before = inner.revealed.copy()
        _, reward, _, truncated, _ = env.step(int(rng.choice(3, p=[0.6, 0.2, 0.2])))
        new = reveal_reference(inner.sim, inner.pose, inner.depth, before, inner.cell_floor_m2)
        assert (inner.revealed == before).all() and reward == pytest.approx(0.1 * new), step
        alone = np.zeros_like(before)
        reveal_reference(inner.sim, inner.pose, inner.depth, alone, everywhere)
        compiled = np.zeros_like(before)
        inner.cell_floor_m2, kept = everywhere, inner.cell_floor_m2
        inner.revealed, revealed = compiled, inner.revealed
        inner._reveal()
        inner.cell_floor_m2, inner.revealed = kept, revealed
        assert (compiled == alone).all() and alone.any(), step
        if truncated:
            env.reset()


def test_midexplore_runs_1000_steps(make_env):
    env = make_env("MidExplore-v0", resolution=16)
    env.reset(seed=0)
    steps, truncated = 0, False
    while not truncated:
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        steps += 1
        assert not terminated and steps <= 1000
    assert steps == 1000


@pytest.mark.parametrize("task", ["MidNav", "MidExplore", "MidPlan"])
def test_every_step_reward_lies_in_the_task_tables_range(task, make_env):
    """The results loader bounds returns with TASKS' step_reward_range and success_reward."""
    from midbench.envs.tasks import TASKS

    spec = TASKS[task]
    env = make_env(f"{task}-v0", resolution=16)
    rng = np.random.default_rng(0)
    low, high = spec.step_reward_range
    for episode in range(3):
        env.reset(seed=episode)
        for _ in range(200):
            _, reward, terminated, truncated, info = env.step(int(rng.choice(3, p=[0.6, 0.2, 0.2])))
            bonus = spec.success_reward if info.get("success") else 0.0
            assert low - 1e-9 <= reward - bonus <= high + 1e-9
            if terminated or truncated:
                break
    assert env.unwrapped.max_episode_steps == spec.max_episode_steps and env.unwrapped.r_min() == spec.r_min
