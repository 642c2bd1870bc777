"""The baseline zoo: agent names, policy towers, stacking, PPO runs that write, resume and skip,
sweeps (local pool and a local Ray instance), and stable-baselines3 on every env."""

import contextlib
import csv
import fcntl
import hashlib
import io
import json
import math
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from click.testing import CliRunner
from stable_baselines3 import PPO
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.vec_env import DummyVecEnv, VecFrameStack

from midbench.baselines.agents import parse_agent
from midbench.baselines.config import PPOConfig, RunConfig
from midbench.baselines.frame_encoder import FrameEncoder, pixels
from midbench.baselines.networks import MidBenchExtractor
from midbench.baselines.sweep import is_finished, load_zoo, run_local
from midbench.baselines.train import train_run
from midbench.baselines.vec import STACK_ORDER, FrameStacker, make_training_env
from midbench.cli import main
from midbench.features.networks import Encoder
from midbench.envs import splits
from midbench.results import load

TINY_PPO = PPOConfig(n_envs=2, n_steps=64, batch_size=64, n_epochs=1)


def _quiet(model: PPO) -> PPO:
    """stable-baselines3's own PPO with no log folder (its default logger makes one in the temp dir
    at each ``learn()``; MidBench's PPO does this itself)."""
    model.set_logger(Logger(folder=None, output_formats=[]))
    return model


@pytest.fixture(scope="module")
def bank_dir(tmp_path_factory):
    directory = tmp_path_factory.mktemp("bank")
    for seed, name in enumerate(["normal", "depth_zbuffer"]):
        torch.manual_seed(seed)
        torch.save(Encoder().state_dict(), directory / f"{name}.pt")
    return directory


def test_agent_names():
    assert parse_agent("scratch").kind == "scratch"
    assert parse_agent("feature:normal").features == ("normal",)
    assert parse_agent("random_set:k3:s7") == parse_agent("random_set:k3:s7")
    assert len(parse_agent("random_set:k3:s7").features) == 3
    assert len(parse_agent("max_coverage:k2", affinity="taskonomy").features) == 2
    # random_set:k<k> draws with the run's seed: seed s trains the set random_set:k<k>:s<s> names
    assert parse_agent("random_set:k3", seed=7).features == parse_agent("random_set:k3:s7").features
    assert parse_agent("random_set:k3", seed=7).features != parse_agent("random_set:k3", seed=8).features
    with pytest.raises(ValueError, match="draws its set with the run's seed"):
        parse_agent("random_set:k3")
    for bad, message in (("feature:depth", "not in the bank"), ("hero", "allowed: scratch, blind"),
                         ("random_set:k30:s1", "more than the bank's 20"), ("max_coverage:k0", "not a zoo agent")):
        with pytest.raises(ValueError, match=message):
            parse_agent(bad)


def test_pixels_are_eight_channels_of_sixteen_by_sixteen():
    rgb = np.random.default_rng(0).integers(0, 256, (3, 64, 64, 3), dtype=np.uint8)
    out = pixels(rgb)
    assert out.shape == (3, 8, 16, 16) and out.min() >= -1 and out.max() <= 1
    assert np.allclose(out[:, :3], out[:, 3:6]) and np.allclose(out[:, 6], out[:, 7])


@pytest.mark.parametrize("task", ["MidNav", "MidExplore", "MidPlan"])
@pytest.mark.parametrize("agent", ["scratch", "blind", "pixels", "feature:normal"])
def test_policy_towers_take_each_task_s_stacked_observations(task, agent, bank_dir):
    spec = parse_agent(agent)
    encoder = FrameEncoder(spec, 0, bank_dir) if spec.encodes else None
    venv = make_training_env(task, spec, encoder, 2, 0)
    model = _quiet(PPO("MultiInputPolicy", venv, n_steps=8, batch_size=8, n_epochs=1, device="cpu",
                       policy_kwargs={"features_extractor_class": MidBenchExtractor, "net_arch": []}))
    extractor = model.policy.features_extractor
    assert extractor.visual == ("features" if spec.encodes else "rgb")
    assert extractor.has_map == (task == "MidExplore") and extractor.has_target == (task == "MidPlan")
    observation = venv.reset()
    if spec.encodes:
        assert observation["features"].shape == (2, 32, 16, 16)  # 4 frames x 8 channels
    else:
        assert observation["rgb"].shape == (2, 64, 64, 12)
    if agent == "blind":
        assert not observation["rgb"].any()
    model.learn(16)
    venv.close()


def test_frame_stacker_matches_vec_frame_stack():
    venv = VecFrameStack(DummyVecEnv([lambda: gym.make("MidPlan-v0")] * 2), 4,
                         channels_order={k: STACK_ORDER[k] for k in ("rgb", "target")})
    stacker = FrameStacker()
    raw = venv.venv
    observation = raw.reset()
    stacked = venv.stacked_obs.reset(observation)
    ours = stacker(observation, np.array([True, True]))
    for key in stacked:
        assert np.array_equal(stacked[key], ours[key])
    for step in range(450):  # past an episode end (400 steps)
        observation, _, dones, infos = raw.step(np.array([step % 3, 0]))
        stacked, _ = venv.stacked_obs.update(observation, dones, infos)
        ours = stacker(observation, dones)
        for key in stacked:
            assert np.array_equal(stacked[key], ours[key]), (step, key)
    venv.close()


def test_ppo_learns_from_scaled_rewards_while_the_episode_returns_stay_the_env_s():
    """reward_scale: the same steps give rewards times the scale, and Monitor's episode returns
    (what curves.csv records) are the env's on both."""
    rewards, episode_returns = {}, {}
    for scale in (1.0, 0.1):
        venv = make_training_env("MidPlan", parse_agent("blind"), None, 2, 4, reward_scale=scale)
        venv.reset()
        rewards[scale], episode_returns[scale] = [], []
        for step in range(420):  # past an episode end (400 steps)
            _, reward, _, infos = venv.step(np.array([0, step % 3]))
            rewards[scale].append(reward)
            episode_returns[scale] += [info["episode"]["r"] for info in infos if "episode" in info]
        venv.close()
    assert np.allclose(np.array(rewards[0.1]), 0.1 * np.array(rewards[1.0])) and np.abs(rewards[1.0]).sum() > 1
    assert episode_returns[0.1] == episode_returns[1.0] and len(episode_returns[1.0]) >= 2


@pytest.mark.parametrize("env_id", ["MidNav-v0", "MidExplore-v0", "MidPlan-v0"])
def test_stable_baselines3_multi_input_policy_runs_on_every_env(env_id, tmp_path, monkeypatch):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    env = gym.make(env_id)
    model = _quiet(PPO("MultiInputPolicy", env, n_steps=128, batch_size=64, n_epochs=1, device="cpu", seed=0))
    model.learn(256)
    assert not list(tmp_path.glob("SB3-*"))
    action, _ = model.predict(env.observation_space.sample())
    assert env.action_space.contains(int(action))


def _tiny_run(tmp_path, agent="scratch", task="MidPlan", frames=256, final_split="val", eval_every=128, **kwargs):
    return RunConfig(task=task, agent=agent, seed=1, frames=frames, eval_every=eval_every, eval_episodes=1,
                     checkpoint_every=128, final_split=final_split, final_episodes=1, ppo=TINY_PPO, **kwargs)


@pytest.mark.slow
def test_a_run_writes_config_curves_checkpoint_results_and_is_not_run_twice(tmp_path, bank_dir):
    config = _tiny_run(tmp_path, agent="feature:normal", bank=str(bank_dir))
    results_path = train_run(config, tmp_path, progress=False)
    run_dir = results_path.parent
    assert run_dir == tmp_path / "MidPlan" / "feature-normal" / "seed1"
    stored = json.loads((run_dir / "config.json").read_text())
    assert stored["features"] == ["normal"] and stored["ppo"]["n_envs"] == 2
    curves = (run_dir / "curves.csv").read_text().splitlines()
    assert curves[0] == "frames,split,mean_return,episodes,success,mean_length"
    for row in csv.DictReader(io.StringIO("\n".join(curves))):  # MidPlan: a success rate and a length per point
        assert 0 <= float(row["success"]) <= 1 and 1 <= float(row["mean_length"]) <= 400
    assert [line.split(",")[:2] for line in curves[1:] if ",test," in line] == [["0", "test"], ["128", "test"],
                                                                                 ["256", "test"]]
    updates = list(csv.DictReader(io.StringIO((run_dir / "learner.csv").read_text())))
    rollout = TINY_PPO.n_envs * TINY_PPO.n_steps
    assert [int(u["frames"]) for u in updates] == list(range(rollout, 257, rollout))  # one row an update
    assert all(0 < float(u["entropy"]) <= math.log(3) and float(u["value_loss"]) >= 0
               and 0 <= float(u["clip_fraction"]) <= 1 for u in updates)
    results = load(results_path, allow_partial=True)
    assert results.agent == "feature:normal" and results.seeds == [1] and len(results.episodes) == 3
    spent = json.loads((run_dir / "compute.json").read_text())["wall_seconds"]
    assert set(spent) == {"training", "test_curve_evaluation", "final_evaluation"}
    assert 0 < spent["test_curve_evaluation"] < spent["training"] and spent["final_evaluation"] > 0
    modified = (run_dir / "model.zip").stat().st_mtime
    assert train_run(config, tmp_path, progress=False) == results_path
    assert (run_dir / "model.zip").stat().st_mtime == modified
    with pytest.raises(ValueError, match="belongs to another run"):
        train_run(_tiny_run(tmp_path, agent="feature:normal", bank=str(bank_dir), frames=512), tmp_path)
    assert stored["bank_weights"] == {"normal": hashlib.sha256((bank_dir / "normal.pt").read_bytes()).hexdigest()}
    (run_dir / "results_val.json").unlink()  # an unfinished run whose bank was retrained meanwhile
    retrained = tmp_path / "retrained"
    retrained.mkdir()
    torch.manual_seed(99)
    torch.save(Encoder().state_dict(), retrained / "normal.pt")
    with pytest.raises(ValueError, match="the bank's weights files"):
        train_run(_tiny_run(tmp_path, agent="feature:normal", bank=str(retrained)), tmp_path)


def test_random_actions_train_nothing(tmp_path):
    results = load(train_run(_tiny_run(tmp_path, agent="random_actions"), tmp_path, progress=False),
                   allow_partial=True)
    assert len(results.episodes) == 3
    assert not (tmp_path / "MidPlan" / "random_actions" / "seed1" / "model.zip").exists()


def test_each_seed_of_random_actions_is_its_own_sample_and_reproducible(tmp_path):
    def actions(seed: int, out: str) -> list:
        config = RunConfig(**{**_tiny_run(tmp_path, agent="random_actions", task="MidNav").__dict__, "seed": seed})
        records = load(train_run(config, tmp_path / out, progress=False), allow_partial=True).episodes
        return [(r["return"], r["length"]) for r in records]

    first = [actions(seed, "a") for seed in (0, 1, 2)]
    assert len({tuple(a) for a in first}) == 3  # three seeds: three samples (study-2.0's were one)
    assert actions(1, "b") == first[1]  # a seed is the same episodes again


class _ComputesEverySlot:
    """A zoo agent as the harness sees it without the protocol's optional ``running``."""

    def __init__(self, agent):
        self.agent, self.resolution = agent, agent.resolution

    def act_batch(self, observations, episode_starts):
        return self.agent.act_batch(observations, episode_starts)


@pytest.mark.parametrize("agent, precision", [("random_actions", "fp32"), ("scratch", "fp32"), ("scratch", "bf16")])
def test_an_evaluation_s_episodes_do_not_depend_on_the_batch_they_run_in(agent, precision):
    """Each episode samples from a stream of its own (the run's seed and its first frame), so the
    harness's lockstep batch, its slots and its size decide nothing: what lets a final evaluation
    step more episodes at once without changing its results. Nor does skipping the parked slots
    (``running``): computed or not, the running slots' episodes are the same."""
    from midbench.baselines.train import _new_model, evaluate_policy, policy_runner
    from midbench.baselines.zoo_agent import ZooAgent

    spec = parse_agent(agent)
    config = RunConfig(task="MidPlan", agent=agent, seed=3, precision=precision, device="cpu", ppo=TINY_PPO)
    venv = make_training_env("MidPlan", spec, None, 2, 3, channels_last_images=precision == "bf16")
    model = None if agent == "random_actions" else _new_model(config, venv)
    building = splits.buildings("MidPlan", "val")[:1]
    found = []
    # 3 episodes in 2 slots: the third runs while the other slot is parked
    for batch, computes_every_slot in ((2, False), (1, False), (2, True)):
        zoo = ZooAgent(model, spec, seed=3)
        runner = policy_runner(_ComputesEverySlot(zoo) if computes_every_slot else zoo, agent, "MidPlan", "val",
                               batch=batch)
        found.append(evaluate_policy(runner, 3, 3, buildings=building))
        runner.close()
    assert found[0] == found[1] == found[2] and len(found[0]) == 3


def test_a_zoo_agent_computes_only_the_running_slots_and_never_one_alone(bank_dir):
    from midbench.baselines.train import _new_model
    from midbench.baselines.zoo_agent import ZooAgent

    spec = parse_agent("feature:normal")
    config = RunConfig(task="MidNav", agent="feature:normal", seed=0, precision="bf16", device="cpu", ppo=TINY_PPO)
    encoder = FrameEncoder(spec, 0, bank_dir, "bf16")
    model = _new_model(config, make_training_env("MidNav", spec, encoder, 2, 0))
    frames = np.random.default_rng(0).integers(0, 256, (4, 64, 64, 3), dtype=np.uint8)
    every, some = ZooAgent(model, spec, encoder), ZooAgent(model, spec, encoder)
    for running in ([True] * 4, [True, False, True, False], [False, False, True, False]):
        full = every.probabilities({"rgb": frames}, np.full(4, running == [True] * 4))
        part = some.probabilities({"rgb": frames}, np.full(4, running == [True] * 4), np.array(running))
        computed = ~np.isnan(part).any(1)
        assert np.array_equal(part[computed], full[computed])  # the same bits: never a batch of one (it rounds apart)
        assert (computed[np.array(running)]).all()
        assert computed.sum() == max(2, sum(running))  # a last running slot is computed beside a parked one


def test_slot_features_encode_a_slot_again_only_when_its_frame_changed():
    from midbench.baselines.zoo_agent import ENCODED_AT_ONCE, SlotFeatures

    encoded = []

    def encode(rgb):
        encoded.append(len(rgb))
        return pixels(rgb)

    slots = SlotFeatures(encode)
    frames = np.random.default_rng(0).integers(0, 256, (20, 64, 64, 3), dtype=np.uint8)
    assert (slots(frames, slice(None)) == pixels(frames)).all() and encoded == [20]
    assert (slots(frames.copy(), slice(None)) == pixels(frames)).all() and encoded == [20]  # the same: none
    frames[[2, 19]] = frames[1]  # two frames changed: the call is filled up to ENCODED_AT_ONCE
    assert (slots(frames, slice(None)) == pixels(frames)).all() and encoded[-1] == ENCODED_AT_ONCE == 16
    running = np.arange(20) < 4
    frames[~running] = 255 - frames[~running]  # parked slots' frames are not encoded for themselves
    assert (slots(frames, running)[running] == pixels(frames[running])).all() and len(encoded) == 2
    frames[0] = 0  # but may fill a call up
    assert (slots(frames, running)[running] == pixels(frames[running])).all()
    assert encoded[-1] == 16 and len(encoded) == 3
    few = SlotFeatures(encode)  # a batch under ENCODED_AT_ONCE is encoded whole when a frame changed
    few(frames[:4], slice(None))
    changed = frames[:4].copy()
    changed[3] = 7
    assert (few(changed, slice(None)) == pixels(changed)).all() and encoded[-2:] == [4, 4]
    assert (SlotFeatures(encode)(frames[:1], slice(None)) == pixels(frames[:1])).all() and encoded[-1] == 1


@pytest.mark.parametrize("precision", ["fp32", "bf16"])
def test_slot_features_are_the_bits_of_the_whole_batch_s_encoding(precision, bank_dir):
    """What the zoo agent's evaluation encodes is what encoding every slot's frame gives, bit for bit,
    however few frames changed: a row's features are the same bits in any batch of 16 or more
    (checked here on whatever machine runs it), and fewer are never encoded out of 16 or more."""
    from midbench.baselines.zoo_agent import ENCODED_AT_ONCE, SlotFeatures

    encoder = FrameEncoder(parse_agent("feature:normal"), 0, bank_dir, precision)
    rng = np.random.default_rng(1)
    frames = rng.integers(0, 256, (32, 64, 64, 3), dtype=np.uint8)
    whole = encoder(frames)
    for size in range(ENCODED_AT_ONCE, 32):
        assert np.array_equal(encoder(frames[:size]), whole[:size]), size
    slots = SlotFeatures(encoder)
    slots(frames, slice(None))
    for changed in (1, 5, 15, 20):
        frames[rng.choice(32, changed, replace=False)] = rng.integers(0, 256, (changed, 64, 64, 3), dtype=np.uint8)
        assert np.array_equal(slots(frames, slice(None)), encoder(frames)), changed


class _EncodesEveryFrame:
    """A zoo agent's :class:`SlotFeatures` that forgets every frame: each step encodes them all."""

    def __init__(self, slot_features):
        self.slot_features = slot_features

    def __call__(self, rgb, rows):
        self.slot_features.frames = None
        return self.slot_features(rgb, rows)


def test_keeping_an_unchanged_frame_s_features_changes_no_episode(bank_dir):
    """A zoo agent that encodes only changed frames (a forward move into geometry leaves the frame
    as it was) scores the same episodes as one that encodes every frame, bumps included."""
    from midbench.baselines.train import _new_model, evaluate_policy, policy_runner
    from midbench.baselines.zoo_agent import ZooAgent

    spec = parse_agent("feature:normal")
    config = RunConfig(task="MidPlan", agent="feature:normal", seed=0, precision="bf16", device="cpu", ppo=TINY_PPO)
    encoder = FrameEncoder(spec, 0, bank_dir, "bf16")
    model = _new_model(config, make_training_env("MidPlan", spec, encoder, 2, 0, channels_last_images=True))
    building = splits.buildings("MidPlan", "val")[:1]
    found, frames_encoded = [], []
    for forgets in (False, True):
        zoo, encoded = ZooAgent(model, spec, encoder, seed=0), []
        zoo.encoded.encode = lambda rgb, encoded=encoded: (encoded.append(len(rgb)), encoder(rgb))[1]
        if forgets:
            zoo.encoded = _EncodesEveryFrame(zoo.encoded)
        runner = policy_runner(zoo, "feature:normal", "MidPlan", "val", batch=3)
        found.append(evaluate_policy(runner, 3, 3, buildings=building))
        frames_encoded.append(sum(encoded))
        runner.close()
    assert found[0] == found[1] and sum(record["collisions"] for record in found[0]) > 0
    assert frames_encoded[0] < frames_encoded[1]  # the bumps' frames were not encoded again


@pytest.mark.slow
def test_a_final_split_of_both_scores_test_then_val(tmp_path):
    config = _tiny_run(tmp_path, agent="random_actions", final_split="both")
    assert config.final_splits == ("test", "val")
    run_dir = tmp_path / "MidPlan" / "random_actions" / "seed1"
    assert train_run(config, tmp_path, progress=False) == run_dir / "results_test.json"
    counts = {split: len(load(run_dir / f"results_{split}.json", allow_partial=True).episodes)
              for split in ("test", "val")}
    assert counts == {"test": 10, "val": 3}  # the first episode of each building
    assert is_finished(config, tmp_path)
    (run_dir / "results_val.json").unlink()  # stopped between the two: only val runs again
    written = (run_dir / "results_test.json").stat().st_mtime_ns
    assert not is_finished(config, tmp_path)
    train_run(config, tmp_path, progress=False)
    assert (run_dir / "results_val.json").is_file() and (run_dir / "results_test.json").stat().st_mtime_ns == written
    with pytest.raises(ValueError, match="allowed: test, val, both"):
        RunConfig(task="MidPlan", agent="scratch", final_split="train").check()


SMALL_CNN = Path(__file__).resolve().parents[1] / "examples" / "encoders" / "small_cnn.py"


@pytest.mark.slow
@pytest.mark.parametrize("precision", ["fp32", "bf16"])  # bf16: oneDNN's kernels or the float32 ones
def test_a_run_is_fixed_by_its_seed(tmp_path, precision):
    """Two runs of one configuration train the same policy and score the same episodes (so a run
    whose checkpoint is lost can be trained again)."""
    config = _tiny_run(tmp_path, agent="pixels", task="MidNav", frames=512, precision=precision, eval_every=512)
    first, second = (train_run(config, tmp_path / name, progress=False) for name in ("first", "second"))
    assert load(first, allow_partial=True).episodes == load(second, allow_partial=True).episodes
    weights = [PPO.load(path.parent / "model.zip", device="cpu").policy.state_dict() for path in (first, second)]
    assert weights[0].keys() == weights[1].keys()
    assert all(torch.equal(weights[0][name], weights[1][name]) for name in weights[0])
    assert (first.parent / "curves.csv").read_text() == (second.parent / "curves.csv").read_text()
    assert json.loads((first.parent / "compute.json").read_text())["resumed_at_frames"] == []


@pytest.mark.slow
@pytest.mark.parametrize("agent, directory, results_agent", [
    ("pixels", "pixels", "pixels"),
    (f"encoder:{SMALL_CNN}", "encoder-small_cnn", "encoder:small_cnn"),  # an encoder file's run (issue 15)
])
def test_a_killed_run_resumes_from_its_checkpoint(tmp_path, monkeypatch, agent, directory, results_agent):
    out, temp = tmp_path / "runs", tmp_path / "temp"
    temp.mkdir()
    command = [sys.executable, "-m", "midbench.cli", "train", "--task", "MidNav", "--agent", agent, "--seed",
               "2", "--frames", "1024", "--eval-every", "256", "--eval-episodes", "1", "--final-split", "val",
               "--final-episodes", "1", "--n-envs", "2", "--epochs", "1", "--out", str(out)]
    run_dir = out / "MidNav" / directory / "seed2"
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                               start_new_session=True, env={**os.environ, "TMPDIR": str(temp)})
    deadline = time.time() + 240
    while not (run_dir / "model.zip").exists() and time.time() < deadline and process.poll() is None:
        time.sleep(0.2)
    os.killpg(process.pid, signal.SIGKILL)
    process.wait()
    assert (run_dir / "model.zip").exists() and not (run_dir / "results_val.json").exists()
    frames_at_kill = PPO.load(run_dir / "model.zip", device="cpu").num_timesteps
    assert 0 < frames_at_kill < 1024
    monkeypatch.setattr(tempfile, "tempdir", str(temp))
    result = CliRunner().invoke(main, command[3:])
    assert result.exit_code == 0, result.output
    assert not list(temp.glob("SB3-*"))  # a new run and a resumed one: stable-baselines3 leaves no log folder
    assert PPO.load(run_dir / "model.zip", device="cpu").num_timesteps >= 1024
    assert json.loads((run_dir / "compute.json").read_text())["resumed_at_frames"] == [frames_at_kill]
    assert load(run_dir / "results_val.json", allow_partial=True).agent == results_agent
    frames = [int(line.split(",")[0]) for line in (run_dir / "curves.csv").read_text().splitlines()[1:]
              if ",test," in line]
    assert frames == sorted(set(frames)) and frames[0] == 0 and frames[-1] >= 1024
    updates = [int(line.split(",")[0]) for line in (run_dir / "learner.csv").read_text().splitlines()[1:]]
    # one row an update, none twice: the rollout in flight at the kill was lost with it, so its update never ran
    assert updates == sorted(set(updates)) and all(u % (2 * 128) == 0 for u in updates) and updates[-1] >= 1024


def test_corrupt_checkpoint_and_bad_input_give_clear_errors(tmp_path):
    config = _tiny_run(tmp_path)
    run_dir = tmp_path / "MidPlan" / "scratch" / "seed1"
    run_dir.mkdir(parents=True)
    (run_dir / "model.zip").write_bytes(b"not a zip file")
    with pytest.raises(ValueError, match="cannot be resumed"):
        train_run(config, tmp_path, progress=False)
    runner = CliRunner()
    for args, message, code in ((["--agent", "feature:depth"], "not in the bank", 1),
                                (["--agent", "hero"], "not a zoo agent", 1),
                                (["--agent", "scratch", "--frames", "0"], "0 is not in the range x>=1", 2)):
        result = runner.invoke(main, ["train", "--task", "MidPlan", "--out", str(tmp_path / "x"), *args])
        assert result.exit_code == code and message in result.output, result.output
    with pytest.raises(ValueError, match="frames must be at least 1"):  # zoo files reach RunConfig's own check
        RunConfig(task="MidPlan", agent="scratch", frames=0).check()
    result = runner.invoke(main, ["train", "--task", "MidFly", "--agent", "scratch"])
    assert result.exit_code == 2 and "MidFly" in result.output


@pytest.mark.slow
def test_train_quick_says_what_it_will_do_and_scores_a_few_val_episodes(tmp_path):
    """--quick (issue 39): the quick settings where an option is not given (--frames is, here), the
    plan printed before the run, a final val evaluation on one episode a building: partial."""
    result = CliRunner().invoke(main, ["train", "--quick", "--task", "MidPlan", "--agent", "blind", "--frames", "128",
                                       "--n-envs", "2", "--n-steps", "64", "--batch-size", "64", "--epochs", "1",
                                       "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    buildings = len(splits.buildings("MidPlan", "val"))
    assert (f"blind on MidPlan, seed 0, 1 torch thread(s): 128 training frames, 1 test-curve point(s) of 2 "
            f"main-test-building episodes, then val on {buildings} episodes ({buildings} buildings)") in result.output
    run_dir = tmp_path / "MidPlan" / "blind" / "seed0"
    config = json.loads((run_dir / "config.json").read_text())
    assert (config["frames"], config["final_split"], config["final_episodes"]) == (128, "val", 1)
    assert len(load(run_dir / "results_val.json", allow_partial=True).episodes) == buildings
    with pytest.raises(ValueError, match="episodes"):
        load(run_dir / "results_val.json")  # partial: not a results file a board takes


ZOO = """
frames: 128
tasks: [MidPlan]
agents: [random_actions, pixels]
seeds: [0, 1]
run: {eval_every: 128, eval_episodes: 1, final_split: val, final_episodes: 1, checkpoint_every: 128}
ppo: {n_envs: 2, n_steps: 64, batch_size: 64, n_epochs: 1}
"""


@pytest.mark.slow
def test_sweep_runs_each_run_once_in_a_process_pool(tmp_path):
    zoo = tmp_path / "zoo.yaml"
    zoo.write_text(ZOO)
    runs = load_zoo(zoo)
    assert [(r.agent, r.seed) for r in runs] == [("random_actions", 0), ("random_actions", 1), ("pixels", 0),
                                                 ("pixels", 1)]
    assert len(run_local(runs, tmp_path / "runs", workers=2)) == 4
    assert run_local(runs, tmp_path / "runs", workers=2) == []  # all finished: nothing runs twice
    result = CliRunner().invoke(main, ["sweep", str(zoo), "--out", str(tmp_path / "runs"), "--dry-run"])
    assert result.output.count("finished") == 4


def test_a_quick_sweep_runs_every_run_of_the_file_on_the_quick_settings(tmp_path):
    """sweep --quick (issue 39): the file's runs, agents and seeds, each on train --quick's budget."""
    zoo = tmp_path / "zoo.yaml"
    zoo.write_text(ZOO)
    result = CliRunner().invoke(main, ["sweep", str(zoo), "--out", str(tmp_path / "runs"), "--dry-run", "--quick"])
    assert result.exit_code == 0, result.output
    assert result.output.count("2,048 frames  to run") == 4 and "128 frames" not in result.output


def test_a_drained_sweep_starts_no_run(tmp_path):
    zoo = tmp_path / "zoo.yaml"
    zoo.write_text(ZOO.replace("agents: [random_actions, pixels]", "agents: [random_actions]"))
    (tmp_path / "runs").mkdir()
    (tmp_path / "runs" / "DRAIN").touch()
    result = CliRunner().invoke(main, ["sweep", str(zoo), "--out", str(tmp_path / "runs")])
    assert result.exit_code == 0, result.output
    assert "0 trained now" in result.output and "drained" in result.output and "2 runs not finished" in result.output
    assert not (tmp_path / "runs" / "MidPlan").exists()
    (tmp_path / "runs" / "DRAIN").unlink()
    assert len(run_local(load_zoo(zoo), tmp_path / "runs")) == 2


@pytest.mark.slow
def test_draining_a_sweep_lets_the_runs_in_flight_finish_and_starts_no_other(tmp_path):
    zoo = tmp_path / "zoo.yaml"
    zoo.write_text(ZOO.replace("agents: [random_actions, pixels]", "agents: [pixels]").replace(
        "seeds: [0, 1]", "seeds: [0, 1, 2]"))
    out = tmp_path / "runs"
    sweep = subprocess.Popen([sys.executable, "-m", "midbench.cli", "sweep", str(zoo), "--out", str(out),
                              "--workers", "2"], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    run_dirs = [out / "MidPlan" / "pixels" / f"seed{seed}" for seed in (0, 1, 2)]
    deadline = time.time() + 120
    while not all((d / "config.json").exists() for d in run_dirs[:2]) and time.time() < deadline:
        time.sleep(0.1)
    (out / "DRAIN").touch()  # seeds 0 and 1 in flight, one on each worker
    output, _ = sweep.communicate(timeout=300)
    assert sweep.returncode == 0
    assert all((d / "results_val.json").exists() for d in run_dirs[:2])
    assert not run_dirs[2].exists()
    assert "2 trained now" in output and "1 runs not finished" in output


@pytest.mark.slow
def test_a_killed_sweep_takes_its_workers_with_it(tmp_path):
    """SIGKILL of the sweep ends the runs in flight (their locks are free: a new sweep resumes them),
    where the pool's workers used to train on as orphans beside the next sweep."""
    zoo = tmp_path / "zoo.yaml"
    zoo.write_text(ZOO.replace("agents: [random_actions, pixels]", "agents: [pixels]").replace(
        "frames: 128", "frames: 100000"))
    out = tmp_path / "runs"
    sweep = subprocess.Popen([sys.executable, "-m", "midbench.cli", "sweep", str(zoo), "--out", str(out),
                              "--workers", "2"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                             start_new_session=True)  # its own process group, for the cleanup below
    try:
        _kill_sweep_and_wait_for_its_runs(sweep, [out / "MidPlan" / "pixels" / f"seed{seed}" / ".lock"
                                                  for seed in (0, 1)])
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(sweep.pid, signal.SIGKILL)  # orphans the old code left behind


def _kill_sweep_and_wait_for_its_runs(sweep: subprocess.Popen, locks: list[Path]) -> None:
    deadline = time.time() + 120  # config.json is written under the lock: polling it first cannot steal a run
    while not all((lock.parent / "config.json").exists() for lock in locks) and time.time() < deadline:
        time.sleep(0.2)
    assert all(_held(lock) for lock in locks), "the two runs never started"
    sweep.kill()
    sweep.wait()
    deadline = time.time() + 30
    while any(_held(lock) for lock in locks) and time.time() < deadline:
        time.sleep(0.2)
    assert not any(_held(lock) for lock in locks), "a worker trains on after its sweep was killed"


def _held(lock: Path) -> bool:
    """Whether a process holds a run directory's lock (train's ``_locked``)."""
    with lock.open("w") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
        fcntl.flock(handle, fcntl.LOCK_UN)
        return False


def test_a_zoo_file_gives_each_task_its_own_ppo_and_extra_seeds(tmp_path):
    zoo = tmp_path / "study.yaml"
    zoo.write_text(ZOO.replace("tasks: [MidPlan]", "tasks:\n  MidNav:\n  MidPlan:\n    ppo: {n_epochs: 4}\n"
                               "    extra_seeds: {pixels: [5]}"))
    runs = load_zoo(zoo)
    assert [(r.task, r.agent, r.seed, r.ppo.n_epochs, r.ppo.n_envs) for r in runs] == [
        ("MidNav", "random_actions", 0, 1, 2), ("MidNav", "random_actions", 1, 1, 2),
        ("MidPlan", "random_actions", 0, 4, 2), ("MidPlan", "random_actions", 1, 4, 2),
        ("MidNav", "pixels", 0, 1, 2), ("MidNav", "pixels", 1, 1, 2),
        ("MidPlan", "pixels", 0, 4, 2), ("MidPlan", "pixels", 1, 4, 2), ("MidPlan", "pixels", 5, 4, 2)]


def test_a_zoo_file_gives_some_agents_seeds_of_their_own(tmp_path):
    zoo = tmp_path / "study.yaml"
    zoo.write_text(ZOO + "agent_seeds: {pixels: [0]}\n")
    assert [(r.agent, r.seed) for r in load_zoo(zoo)] == [("random_actions", 0), ("random_actions", 1), ("pixels", 0)]
    zoo.write_text(ZOO + "agent_seeds: {scratch: [0]}\n")
    with pytest.raises(ValueError, match=re.escape("agent_seeds names agents that are not in agents: ['scratch']")):
        load_zoo(zoo)


def test_a_zoo_file_gives_a_task_frames_and_run_settings_of_its_own(tmp_path):
    zoo = tmp_path / "study.yaml"
    zoo.write_text(ZOO.replace("tasks: [MidPlan]", "tasks:\n  MidNav:\n  MidPlan:\n    frames: 256\n"
                               "    run: {eval_every: 64, eval_episodes: 2}"))
    runs = {(r.task, r.agent, r.seed): r for r in load_zoo(zoo)}
    nav, plan = runs[("MidNav", "pixels", 0)], runs[("MidPlan", "pixels", 0)]
    assert (nav.frames, nav.eval_every, nav.eval_episodes, nav.final_episodes) == (128, 128, 1, 1)
    assert (plan.frames, plan.eval_every, plan.eval_episodes, plan.final_episodes) == (256, 64, 2, 1)
    for own, message in (("    run: {eval_evry: 64}", "task MidPlan's run has unknown fields ['eval_evry']"),
                         ("    run: [64]", "task MidPlan's run maps fields to values"),
                         ("    frames: 1e5", "task MidPlan's frames is a whole number of frames, not '1e5'")):
        zoo.write_text(ZOO.replace("tasks: [MidPlan]", f"tasks:\n  MidPlan:\n{own}"))
        with pytest.raises(ValueError, match=re.escape(message)):
            load_zoo(zoo)


def test_a_shuffled_zoo_goes_seed_by_seed_in_an_order_that_keeps_when_seeds_are_added(tmp_path):
    zoo = tmp_path / "study.yaml"
    text = ZOO.replace("tasks: [MidPlan]", "tasks: [MidPlan, MidNav]").replace(
        "agents: [random_actions, pixels]", "agents: [random_actions, pixels, scratch, blind]") + "shuffle: 7\n"
    zoo.write_text(text.replace("shuffle: 7\n", ""))
    plain = load_zoo(zoo)
    zoo.write_text(text)
    runs = load_zoo(zoo)
    assert sorted(map(repr, runs)) == sorted(map(repr, plain))  # the same runs, in another order
    assert [r.seed for r in runs] == [0] * 8 + [1] * 8
    assert [(r.agent, r.task) for r in runs[:8]] != [(r.agent, r.task) for r in plain if r.seed == 0]
    assert [(r.agent, r.task) for r in runs[:8]] != [(r.agent, r.task) for r in runs[8:]]  # each seed its own
    zoo.write_text(text.replace("seeds: [0, 1]", "seeds: [0, 1, 2]"))
    assert load_zoo(zoo)[:16] == runs  # a seed added: the first seeds' order is kept
    zoo.write_text(text + "agent_seeds: {blind: [1]}\n")
    assert load_zoo(zoo) == [r for r in runs if not (r.agent == "blind" and r.seed == 0)]  # runs taken out
    zoo.write_text(text.replace("shuffle: 7", "shuffle: yes"))
    with pytest.raises(ValueError, match="shuffle is a whole number"):
        load_zoo(zoo)


def test_a_search_zoo_runs_each_point_in_its_own_directory(tmp_path):
    zoo = tmp_path / "search.yaml"
    zoo.write_text(ZOO.replace("agents: [random_actions, pixels]", "agents: [random_actions]").replace(
        "seeds: [0, 1]", "seeds: [0]") + "search:\n  paper: {}\n  fast: {learning_rate: 3.0e-4, n_epochs: 2}\n")
    runs = load_zoo(zoo)
    assert [(r.variant, r.ppo.learning_rate, r.ppo.n_epochs, r.ppo.n_envs) for r in runs] == [
        ("paper", 1e-4, 1, 2), ("fast", 3e-4, 2, 2)]
    assert len(run_local(runs, tmp_path / "runs", workers=1)) == 2
    for variant, rate in (("paper", 1e-4), ("fast", 3e-4)):
        config = json.loads((tmp_path / "runs" / variant / "MidPlan" / "random_actions" / "seed0" /
                             "config.json").read_text())
        assert config["variant"] == variant and config["ppo"]["learning_rate"] == rate
    result = CliRunner().invoke(main, ["sweep", str(zoo), "--out", str(tmp_path / "runs"), "--dry-run"])
    assert "fast  MidPlan" in result.output and result.output.count("finished") == 2


@pytest.mark.slow
def test_sweep_on_a_local_ray_instance(tmp_path):
    pytest.importorskip("ray", reason="the ray extra is not installed")
    zoo = tmp_path / "zoo.yaml"
    zoo.write_text(ZOO.replace("agents: [random_actions, pixels]", "agents: [random_actions]"))
    result = CliRunner().invoke(main, ["sweep", str(zoo), "--out", str(tmp_path / "runs"), "--backend", "ray"])
    assert result.exit_code == 0, result.output
    assert len(list((tmp_path / "runs").rglob("results_val.json"))) == 2


@pytest.mark.parametrize("text, message", [
    ("tasks: [MidPlan]\nagents: [scratch]\n", "missing keys \\['seeds'\\]"),
    ("tasks: [MidPlan]\nagents: [hero]\nseeds: [0]\n", "not a zoo agent"),
    ("tasks: [MidFly]\nagents: [scratch]\nseeds: [0]\n", "task 'MidFly'"),
    ("tasks: [MidPlan]\nagents: [scratch]\nseeds: [0]\nppo: {lr: 1}\n", "ppo has unknown fields \\['lr'\\]"),
    ("tasks: [MidPlan\n", "cannot read zoo file"),
    ("tasks: [MidPlan]\nagents: [scratch]\nseeds: [0]\nsearch: {a: {lr: 1}}\n",
     "search point 'a' has unknown fields \\['lr'\\]"),
    ("tasks: [MidPlan]\nagents: [scratch]\nseeds: [0]\nsearch: [1, 2]\n", "search maps point names"),
    ("tasks: {MidPlan: {pp: {}}}\nagents: [scratch]\nseeds: [0]\n", "task MidPlan has unknown keys \\['pp'\\]"),
    ("tasks: {MidPlan: {ppo: {lr: 1}}}\nagents: [scratch]\nseeds: [0]\n",
     "task MidPlan's ppo has unknown fields \\['lr'\\]"),
    ("tasks: {MidPlan: {extra_seeds: {blind: [3]}}}\nagents: [scratch]\nseeds: [0]\n",
     "names agents that are not in agents: \\['blind'\\]"),
    ("tasks: {MidPlan: {extra_seeds: {scratch: [0]}}}\nagents: [scratch]\nseeds: [0]\n", "a seed twice"),
    ("tasks: {MidPlan: {extra_seeds: [3]}}\nagents: [scratch]\nseeds: [0]\n", "extra_seeds maps agents"),
    ("tasks: MidPlan\nagents: [scratch]\nseeds: [0]\n", "tasks is a list of tasks or a mapping"),
    ("tasks: [MidPlan]\nagents: [scratch]\nseeds: [0]\nsearch: {a: {}, b: {}}\nrule: {control: a, candidate: c}\n",
     "rule is \\{control: P, candidate: Q\\} with P and Q among the search's points \\['a', 'b'\\]"),
    ("tasks: [MidPlan]\nagents: [scratch]\nseeds: [0]\nsearch: {a: {}, b: {}}\nrule: {control: a}\n", "rule is"),
])
def test_bad_zoo_files_are_refused(tmp_path, text, message):
    zoo = tmp_path / "zoo.yaml"
    zoo.write_text(text)
    with pytest.raises(ValueError, match=message):
        load_zoo(zoo)


@pytest.mark.slow
def test_the_zoo_checkpoint_example_agent_evaluates_a_run(tmp_path, monkeypatch):
    results_path = train_run(_tiny_run(tmp_path, agent="pixels", task="MidNav", eval_every=256), tmp_path,
                             progress=False)
    monkeypatch.setenv("MIDBENCH_RUNS", str(tmp_path))
    monkeypatch.setenv("MIDBENCH_TASK", "MidNav")
    monkeypatch.setenv("MIDBENCH_AGENT", "pixels")
    example = Path(__file__).resolve().parent.parent / "examples" / "zoo_agent.py"
    out = tmp_path / "evaluated.json"
    result = CliRunner().invoke(main, ["evaluate", str(example), "--task", "MidNav", "--split", "val", "--seeds", "1",
                                       "--episodes", "1", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert load(out, allow_partial=True).agent == "pixels"
    assert results_path.is_file()
    again = tmp_path / "again.json"
    CliRunner().invoke(main, ["evaluate", str(example), "--task", "MidNav", "--split", "val", "--seeds", "1",
                              "--episodes", "1", "--out", str(again)])
    assert load(again, allow_partial=True).episodes == load(out, allow_partial=True).episodes  # sampling is seeded


def test_a_run_another_process_is_training_is_refused_and_a_sweep_leaves_it_to_that_process(tmp_path):
    from midbench.baselines.config import run_directory
    from midbench.baselines.sweep import run_local
    from midbench.baselines.train import RunBusy

    config = RunConfig(task="MidNav", agent="random_actions", seed=0, final_split="val", final_episodes=1)
    run_dir = run_directory(tmp_path, "MidNav", "random_actions", 0)
    run_dir.mkdir(parents=True)
    holder = subprocess.Popen([sys.executable, "-c", "import fcntl, sys, time\n"
                               f"f = open({str(run_dir / '.lock')!r}, 'w'); fcntl.flock(f, fcntl.LOCK_EX)\n"
                               "print('locked', flush=True); time.sleep(60)"], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        with pytest.raises(RunBusy, match="being trained by another process"):
            train_run(config, tmp_path, progress=False)
        assert run_local([config], tmp_path) == []  # skipped, not trained twice
        assert not (run_dir / "results_val.json").exists()
    finally:
        holder.kill()
        holder.wait()
    assert train_run(config, tmp_path, progress=False) == run_dir / "results_val.json"  # free again


@pytest.mark.slow
@pytest.mark.parametrize("task, agent", [("MidPlan", "scratch"), ("MidNav", "feature:normal")])
def test_an_exported_run_is_small_and_acts_exactly_as_the_run(tmp_path, bank_dir, task, agent):
    from midbench.baselines.train import evaluate_policy, policy_runner
    from midbench.baselines.zoo_agent import export_run, load_run

    config = _tiny_run(tmp_path, agent=agent, task=task, bank=str(bank_dir) if agent != "scratch" else None,
                       eval_every=256)
    run_dir = train_run(config, tmp_path / "runs", progress=False).parent
    shipped = export_run(run_dir, tmp_path / "shipped")
    assert (shipped / "model.zip").stat().st_size < 0.5 * (run_dir / "model.zip").stat().st_size
    assert {p.name for p in shipped.iterdir()} == {"config.json", "curves.csv", "learner.csv", "compute.json",
                                                   "model.zip"}
    records = []
    for directory in (run_dir, shipped):
        runner = policy_runner(load_run(directory, bank_dir=bank_dir), agent, task, "val")
        records.append(evaluate_policy(runner, config.seed, episodes_per_building=1))
        runner.close()
    assert records[0] == records[1]
