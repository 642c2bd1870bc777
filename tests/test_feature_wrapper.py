"""The feature bank's loader and the observation wrappers, on real weight files made here."""

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.wrappers import FrameStackObservation

from midbench.features.bank import FeatureBank
from midbench.features.networks import Encoder
from midbench.features.wrapper import FeatureObservation, VectorFeatureObservation


@pytest.fixture
def bank_dir(tmp_path):
    for seed, name in enumerate(["normal", "depth_zbuffer"]):
        torch.manual_seed(seed)
        torch.save(Encoder().state_dict(), tmp_path / f"{name}.pt")
    return tmp_path


def test_single_env_wrapper_and_frame_stack_encode_each_frame_once(bank_dir, make_env):
    bank = FeatureBank(["normal", "depth_zbuffer"], bank_dir)
    calls = []
    encode = bank.encode
    bank.encode = lambda rgb: calls.append(len(rgb)) or encode(rgb)
    env = FrameStackObservation(FeatureObservation(make_env("MidPlan-v0", resolution=32), bank), 4)
    obs, _ = env.reset(seed=0)
    assert obs["features"].shape == (4, 16, 16, 16) and obs["target"].shape == (4, 3)
    for _ in range(5):
        obs, *_ = env.step(0)
    assert env.observation_space.contains(obs)
    assert calls == [1] * 6  # one frame a call: reset + 5 steps, never the whole stack again


def test_features_match_the_encoders_and_carry_no_gradient(bank_dir, make_env):
    bank = FeatureBank(["normal"], bank_dir)
    env = make_env("MidNav-v0")
    wrapped = FeatureObservation(env, bank)
    obs, _ = wrapped.reset(seed=1)
    frame = env.unwrapped.frame
    encoder = Encoder()
    encoder.load_state_dict(torch.load(bank_dir / "normal.pt"))
    with torch.no_grad():
        expected = encoder(torch.from_numpy(frame).permute(2, 0, 1)[None].float())[0].numpy()
    assert np.allclose(obs["features"], expected, atol=1e-5)
    assert all(not p.requires_grad for e in bank.encoders for p in e.parameters())


def test_vector_wrapper_encodes_all_sub_envs_in_one_batch(bank_dir):
    bank = FeatureBank(["depth_zbuffer"], bank_dir)
    calls = []
    encode = bank.encode
    bank.encode = lambda rgb: calls.append(len(rgb)) or encode(rgb)
    envs = VectorFeatureObservation(gym.make_vec("MidExplore-v0", num_envs=3, vectorization_mode="sync"), bank)
    try:
        obs, _ = envs.reset(seed=0)
        obs, *_ = envs.step(envs.action_space.sample())
        assert obs["features"].shape == (3, 8, 16, 16) and obs["map"].shape == (3, 64, 64, 1)
        assert calls == [3, 3]
    finally:
        envs.close()


def test_missing_or_mismatched_weights(tmp_path):
    with pytest.raises(ValueError, match=r"no weights for feature 'normal': normal.pt is not in"):
        FeatureBank(["normal"], tmp_path)
    torch.save({"not": torch.zeros(2)}, tmp_path / "normal.pt")
    with pytest.raises(ValueError, match="does not hold 'normal' encoder weights"):
        FeatureBank(["normal"], tmp_path)
    with pytest.raises(ValueError, match="feature 'telepathy' is not in the bank"):
        FeatureBank(["telepathy"], tmp_path)
