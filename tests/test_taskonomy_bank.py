"""The taskonomy bank's loader, on randomly initialised weights saved the way visualpriors names them."""

import hashlib

import numpy as np
import pytest
import torch

from midbench.features.taskonomy import TaskonomyBank, TaskonomyEncoder
from midbench.features.wrapper import FeatureObservation


def _save(directory, name, seed=0, payload=None):
    torch.manual_seed(seed)
    encoder = TaskonomyEncoder().eval()
    for module in encoder.modules():  # non-trivial batch-norm statistics, so loading them matters
        if isinstance(module, torch.nn.BatchNorm2d):
            module.running_mean.uniform_(-0.1, 0.1)
            module.running_var.uniform_(0.5, 1.5)
    tmp = directory / "tmp.pth"
    torch.save(payload if payload is not None else {"state_dict": encoder.state_dict()}, tmp)
    digest = hashlib.sha256(tmp.read_bytes()).hexdigest()
    path = directory / f"{name}_encoder-{digest}.pth"
    tmp.rename(path)
    return encoder, path


def test_state_dict_names_are_the_published_ones():
    keys = set(TaskonomyEncoder().state_dict())
    for key in ("conv1.weight", "bn1.running_var", "layer1.0.downsample.0.weight", "layer1.0.downsample.1.bias",
                "layer2.3.conv3.weight", "layer3.5.bn2.weight", "layer4.2.bn3.running_mean",
                "compress1.weight", "compress_bn.num_batches_tracked"):
        assert key in keys
    assert not any(k.startswith("layer1.2.downsample") for k in keys)  # a max-pool, no parameters
    assert sum(p.numel() for p in TaskonomyEncoder().parameters()) > 20_000_000


def test_loads_and_encodes_like_the_network(tmp_path):
    encoder, _ = _save(tmp_path, "normal")
    bank = TaskonomyBank(["normal"], tmp_path)
    frame = np.random.default_rng(0).integers(0, 256, (1, 256, 256, 3), dtype=np.uint8)
    features = bank.encode(frame)
    assert features.shape == (1, 8, 16, 16)
    with torch.no_grad():
        expected = encoder(torch.from_numpy(frame).permute(0, 3, 1, 2).float() / 127.5 - 1)
    assert np.allclose(features, expected.numpy(), atol=1e-4)
    assert not any(p.requires_grad for p in bank.encoders[0].parameters())


def test_works_in_the_feature_wrapper(tmp_path, make_env):
    _save(tmp_path, "depth_zbuffer")
    env = FeatureObservation(make_env("MidNav-v0", resolution=32), TaskonomyBank(["depth_zbuffer"], tmp_path))
    obs, _ = env.reset(seed=0)
    assert obs["features"].shape == (8, 16, 16) and env.observation_space.contains(obs)


def test_missing_mismatched_and_malformed_files(tmp_path):
    expected_one = rf"expected one file normal_encoder-<sha256>.pth for feature 'normal' in {tmp_path}"
    with pytest.raises(ValueError, match=expected_one):
        TaskonomyBank(["normal"], tmp_path)
    _, path = _save(tmp_path, "normal")
    wrong = tmp_path / f"normal_encoder-{'0' * 64}.pth"
    path.rename(wrong)
    mismatch = rf"{wrong.name} for feature 'normal' in {tmp_path} has SHA-256 .* does not match"
    with pytest.raises(ValueError, match=mismatch):
        TaskonomyBank(["normal"], tmp_path)
    _save(tmp_path, "curvature", payload={"weights": torch.zeros(3)})
    with pytest.raises(ValueError, match=r"for feature 'curvature' .* is not a Taskonomy encoder state dict"):
        TaskonomyBank(["curvature"], tmp_path)
    with pytest.raises(ValueError, match="does not exist"):
        TaskonomyBank(["normal"], tmp_path / "nowhere")
    with pytest.raises(ValueError, match="feature 'telepathy' is not in the bank"):
        TaskonomyBank(["telepathy"], tmp_path)
