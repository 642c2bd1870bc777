"""The challenge split (issue 17): made from a secret with test's recipe, statistically like test,
sharing no file with any shipped split, pinned, and playable by the three envs."""

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from scipy.stats import ks_2samp

from midbench.envs import splits
from midbench.envs.challenge import ChallengeData, ChallengeDataError, check_secret, make_challenge
from midbench.envs.textures import make_texture

SECRET = "the tests' challenge secret, not a real one"


@pytest.fixture(scope="module")
def challenge(tmp_path_factory):
    root = tmp_path_factory.mktemp("challenge") / "split"
    pinned = make_challenge(root, SECRET, log=lambda line: None)
    return root, pinned


def _test_buildings(task):
    return [splits.manifest()["buildings"][n] for n in splits.buildings(task, "test")]


@pytest.mark.slow
@pytest.mark.parametrize("task", ["MidNav", "MidExplore", "MidPlan"])
def test_the_challenge_is_statistically_like_test(challenge, task):
    data = ChallengeData(*challenge)
    ours = [data.manifest["buildings"][n] for n in data.buildings(task)]
    theirs = _test_buildings(task)
    assert len(ours) == len(theirs) == 10
    total = sum(b["area_m2"] for b in theirs)
    assert sum(b["area_m2"] for b in ours) == pytest.approx(total, rel=0.03)
    for key in ("area_m2", "rooms"):  # each building's size and rooms within test's range, give or take a quarter
        values = [b[key] for b in theirs]
        assert 0.75 * min(values) <= min(b[key] for b in ours) and max(b[key] for b in ours) <= 1.25 * max(values)
    assert np.mean([b["rooms"] for b in ours]) == pytest.approx(np.mean([b["rooms"] for b in theirs]), rel=0.3)
    ours_episodes = [e for n in data.buildings(task) for e in data.load_episodes(task, n)]
    test_episodes = [e for n in splits.buildings(task, "test") for e in splits.load_episodes(task, n)]
    assert [len(data.load_episodes(task, n)) for n in data.buildings(task)] == [
        len(splits.load_episodes(task, n)) for n in splits.buildings(task, "test")]
    if task != "MidExplore":  # goal tasks: the geodesic distances come from one distribution
        distances = [[e.geodesic_distance for e in episodes] for episodes in (ours_episodes, test_episodes)]
        assert ks_2samp(*distances).pvalue > 0.01


@pytest.mark.slow
def test_the_challenge_shares_no_file_or_name_with_the_shipped_splits(challenge):
    root, _ = challenge
    data = ChallengeData(root)
    shipped = splits.manifest()
    # the crate is MidNav's target object, the same in every split
    ours = {sha for name, sha in data.manifest["files"].items() if name != "textures/crate.png"}
    assert not ours & set(shipped["files"].values())
    assert not set(data.manifest["buildings"]) & set(shipped["buildings"])
    names = {p.name for p in (root / "textures").iterdir()} - {"crate.png"}
    assert names and all(name.startswith("challenge_") for name in names)


@pytest.mark.slow
def test_the_same_secret_makes_the_same_split_and_another_secret_another(challenge, tmp_path):
    _, pinned = challenge
    assert make_challenge(tmp_path / "again", SECRET, log=lambda line: None) == pinned
    other = make_challenge(tmp_path / "other", SECRET + "!", log=lambda line: None)
    assert other != pinned
    assert (tmp_path / "other" / "buildings" / "nav_challenge_00.json").read_bytes() != (
        tmp_path / "again" / "buildings" / "nav_challenge_00.json").read_bytes()


@pytest.mark.slow
def test_a_changed_file_or_manifest_is_refused(challenge, tmp_path):
    root, pinned = challenge
    copy = tmp_path / "copy"
    copy.mkdir()
    for path in root.rglob("*"):
        if path.is_file():
            (copy / path.relative_to(root)).parent.mkdir(parents=True, exist_ok=True)
            (copy / path.relative_to(root)).write_bytes(path.read_bytes())
    episodes = copy / "episodes" / "MidNav" / "nav_challenge_00.json"
    edited = json.loads(episodes.read_text())
    edited[0]["start"][0] += 0.5
    episodes.write_text(json.dumps(edited))
    data = ChallengeData(copy, pinned)  # the manifest itself is intact
    with pytest.raises(ChallengeDataError, match="does not match the challenge manifest"):
        data.load_episodes("MidNav", "nav_challenge_00")
    manifest = copy / "challenge.json"
    manifest.write_text(manifest.read_text().replace(json.loads(manifest.read_text())["files"][
        "episodes/MidNav/nav_challenge_00.json"], "0" * 64))
    with pytest.raises(ChallengeDataError, match="pinned to"):
        ChallengeData(copy, pinned)
    with pytest.raises(ValueError, match="not empty"):
        make_challenge(root, SECRET)


@pytest.mark.slow
@pytest.mark.parametrize("env_id", ["MidNav-v0", "MidExplore-v0", "MidPlan-v0"])
def test_every_env_plays_the_challenge_split(challenge, env_id):
    root, pinned = challenge
    data = ChallengeData(root, pinned)
    env = gym.make(env_id, split="challenge", challenge=data)
    task = env.unwrapped.task
    observation, info = env.reset(options={"episode_index": 3})
    assert info["episode_id"] == f"{data.buildings(task)[0]}/003"
    assert observation["rgb"].shape == (64, 64, 3) and observation["rgb"].std() > 0
    for _ in range(5):
        observation, reward, terminated, truncated, info = env.step(0)
    env.close()
    last = data.buildings(task)[-1]
    env = gym.make(env_id, split="challenge", challenge=str(root), building=last)  # a directory is opened
    assert env.unwrapped.building == last and len(env.unwrapped.episodes) == len(data.load_episodes(task, last))
    env.close()


def test_the_challenge_split_needs_its_directory_and_a_real_secret(tmp_path):
    with pytest.raises(ValueError, match="needs its directory"):
        gym.make("MidNav-v0", split="challenge")
    with pytest.raises(ValueError, match="only the challenge split takes one"):
        gym.make("MidNav-v0", split="test", challenge=tmp_path)
    with pytest.raises(ChallengeDataError, match="no challenge.json"):
        gym.make("MidNav-v0", split="challenge", challenge=tmp_path)
    with pytest.raises(ValueError, match="at least 16 characters"):
        check_secret("short")
    with pytest.raises(ValueError, match="only for them"):
        make_texture("challenge_brick_00")
    with pytest.raises(ValueError, match="only for them"):
        make_texture("test_brick_00", 5)


@pytest.mark.slow
def test_an_agent_is_scored_on_the_challenge_episodes_in_the_plan_s_order(challenge):
    from midbench.agents import load_agent_file
    from midbench.evaluate import evaluate_challenge

    data = ChallengeData(*challenge)
    source = load_agent_file(Path(__file__).resolve().parents[1] / "examples" / "random_agent.py")
    results = evaluate_challenge(source, "MidNav", data, seeds=[0, 1], episodes_per_building=2)
    assert results.split == "challenge" and results.split_hash == data.split_hashes["MidNav"]
    assert [(e["seed"], e["episode_id"]) for e in results.episodes] == [
        (seed, f"{b}/{k:03d}") for seed in (0, 1) for b in data.buildings("MidNav") for k in range(2)]
    assert all(0 < e["length"] <= 400 and e["success"] in (True, False) for e in results.episodes)
