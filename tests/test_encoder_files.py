"""Bring your own encoder: the encoder file format's checks, zoo runs with each example encoder,
the refusal of a changed file, and the bank's ``normal`` re-expressed as an encoder file giving the
same observations and the same first PPO update as ``feature:normal``."""

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import torch
from click.testing import CliRunner

from midbench.baselines.agents import directory_name, parse_agent
from midbench.baselines.config import PPOConfig, RunConfig
from midbench.baselines.frame_encoder import FrameEncoder
from midbench.baselines.train import train_run
from midbench.baselines.zoo_agent import load_run
from midbench.cli import main
from midbench.features.encoder_file import EncoderError, load_encoder_file
from midbench.results import load

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "encoders"
TINY_PPO = PPOConfig(n_envs=2, n_steps=64, batch_size=64, n_epochs=1)
FRAMES = np.random.default_rng(1).integers(0, 256, (5, 64, 64, 3), dtype=np.uint8)


def _write(tmp_path, text: str, name: str = "enc.py") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


GOOD = textwrap.dedent("""\
    import torch
    from torch import nn

    def make_encoder():
        return nn.Sequential(nn.Conv2d(3, 4, 4, stride=4), nn.Flatten()).requires_grad_(False)
    """)


@pytest.mark.parametrize("source, message", [
    ("x = 1\n", "defines no encoder: it needs make_encoder()"),
    ("def make_encoder():\n    return 3\n", "returned int, not a torch.nn.Module"),
    ("import torch\ndef make_encoder():\n    return torch.nn.Linear(3, 3)\n",
     r"2 trainable parameter tensors \(weight, ...\).*requires_grad_\(False\)"),
    ("import torch\nclass E(torch.nn.Module):\n    def forward(self, x):\n        return x[:, 0]\n"
     "def make_encoder():\n    return E()\n", r"returned shape \(2, 64, 64\) for 2 frames; allowed: a map"),
    ("import torch\nclass E(torch.nn.Module):\n    def forward(self, x):\n        return x.flatten(1) / 0\n"
     "def make_encoder():\n    return E()\n", "non-finite values"),
    ("import torch\nclass E(torch.nn.Module):\n    def forward(self, x):\n        return [x]\n"
     "def make_encoder():\n    return E()\n", "returned list; it must return a tensor"),
    (GOOD + "RESOLUTION = 2000\n", r"RESOLUTION: resolution 2000 is not allowed; allowed: an integer from 16 to 512"),
    (GOOD + "NAME = 'my encoder!'\n", "NAME must be 1 to 40 letters"),
    (GOOD + "def preprocess(frames):\n    raise ValueError('no')\n",
     r"enc\.py:7: preprocess\(frames\) raised ValueError: no"),
    ("def make_encoder(:\n", r"enc\.py:1: syntax error"),
    ("raise RuntimeError('weights missing')\n", r"enc\.py:1: importing the encoder file raised RuntimeError"),
])
def test_broken_encoder_files_say_what_is_wrong(tmp_path, source, message):
    with pytest.raises(EncoderError, match=message):
        load_encoder_file(_write(tmp_path, source))


def test_a_good_file_its_shape_and_its_name(tmp_path):
    file = load_encoder_file(_write(tmp_path, GOOD + "NAME = 'tiny'\nRESOLUTION = 32\n"))
    assert file.name == "tiny" and file.resolution == 32 and file.raw_shape == (4 * 8 * 8,)
    assert file.shape == (256,) and not file.is_map and file.parameters == 4 * 3 * 16 + 4
    assert file.encode(FRAMES[:, :32, :32]).shape == (5, 256)
    assert directory_name("encoder:some/dir/enc.py") == "encoder-enc"
    with pytest.raises(ValueError, match="names an existing encoder file"):
        parse_agent("encoder:does/not/exist.py")


def test_a_map_reaches_the_policy_at_16_by_16():
    file = load_encoder_file(EXAMPLES / "small_cnn.py")
    assert file.raw_shape == (32, 8, 8) and file.shape == (32, 16, 16)
    assert file.encode(FRAMES).shape == (5, 32, 16, 16)


def test_the_resnet18_example_says_loudly_that_it_is_random():
    done = subprocess.run([sys.executable, "-c", "from midbench.features.encoder_file import load_encoder_file; "
                           f"print(load_encoder_file({str(EXAMPLES / 'resnet18.py')!r}).raw_shape)"],
                          capture_output=True, text=True, env={"PATH": "/usr/bin:/bin", "OMP_NUM_THREADS": "1"})
    assert done.returncode == 0, done.stderr
    assert "(512,)" in done.stdout and "RANDOMLY INITIALISED" in done.stderr


def test_the_resnet18_example_hands_its_trunk_a_contiguous_batch_and_the_layout_changes_no_feature():
    """docs/encoders.md: ``preprocess`` returns N x 3 x H x W contiguous (the faster layout for this
    trunk in float32); the channels-last layout bf16 gives it computes the same features within 1e-5."""
    file = load_encoder_file(EXAMPLES / "resnet18.py")
    x = file.preprocess(FRAMES)
    assert x.is_contiguous() and not x.is_contiguous(memory_format=torch.channels_last)
    with torch.no_grad():
        plain, channels_last = file.module(x), file.module(x.contiguous(memory_format=torch.channels_last))
    assert plain.shape == (len(FRAMES), 512) and torch.allclose(plain, channels_last, rtol=0, atol=1e-5)
    assert plain.abs().max() > 0.01  # features, not zeros that would agree in any layout


def test_the_taskonomy_example_refuses_without_weights_and_loads_with_them(tmp_path, monkeypatch):
    import hashlib

    from midbench.features.taskonomy import TaskonomyEncoder

    monkeypatch.delenv("MIDBENCH_TASKONOMY_WEIGHTS", raising=False)
    with pytest.raises(EncoderError, match="set MIDBENCH_TASKONOMY_WEIGHTS"):
        load_encoder_file(EXAMPLES / "taskonomy_depth.py")
    torch.manual_seed(0)
    staging = tmp_path / "staging.pth"
    torch.save({"state_dict": TaskonomyEncoder().state_dict()}, staging)
    digest = hashlib.sha256(staging.read_bytes()).hexdigest()[:8]
    staging.rename(tmp_path / f"depth_euclidean_encoder-{digest}.pth")
    monkeypatch.setenv("MIDBENCH_TASKONOMY_WEIGHTS", str(tmp_path))
    file = load_encoder_file(EXAMPLES / "taskonomy_depth.py")
    assert file.shape == (8, 16, 16) and file.encode(FRAMES[:2]).shape == (2, 8, 16, 16)


@pytest.mark.slow
def test_the_bank_normal_file_gives_feature_normal_s_observations_and_first_update(tmp_path):
    """In fp32 (bf16 layouts may pick other kernels): identical features, and after one rollout and
    one PPO update identical policy weights, hence the same first-update loss."""
    bank = FrameEncoder(parse_agent("feature:normal"), 0, precision="fp32")
    ours = FrameEncoder(parse_agent(f"encoder:{EXAMPLES / 'bank_normal.py'}"), 0, precision="fp32")
    assert np.array_equal(bank(FRAMES), ours(FRAMES))
    weights = []
    for agent in ("feature:normal", f"encoder:{EXAMPLES / 'bank_normal.py'}"):
        config = RunConfig(task="MidPlan", agent=agent, seed=3, frames=128, eval_every=128, eval_episodes=1,
                           checkpoint_every=128, final_split="val", final_episodes=1, precision="fp32", ppo=TINY_PPO)
        results = train_run(config, tmp_path, progress=False)
        weights.append(load_run(results.parent, device="cpu").model.policy.state_dict())
    assert weights[0].keys() == weights[1].keys()
    assert all(torch.equal(weights[0][k], weights[1][k]) for k in weights[0])


@pytest.mark.slow
def test_a_changed_encoder_file_is_refused(tmp_path):
    path = tmp_path / "mine.py"
    shutil.copy(EXAMPLES / "small_cnn.py", path)
    config = RunConfig(task="MidNav", agent=f"encoder:{path}", seed=0, frames=128, eval_every=128, eval_episodes=1,
                       checkpoint_every=128, final_split="val", final_episodes=1, ppo=TINY_PPO)
    results = train_run(config, tmp_path / "runs", progress=False)
    assert results.parent == tmp_path / "runs" / "MidNav" / "encoder-mine" / "seed0"
    stored = json.loads((results.parent / "config.json").read_text())["encoder"]
    assert stored["name"] == "small_cnn" and stored["parameters"] == 25424 and len(stored["sha256"]) == 64
    assert load(results, allow_partial=True).agent == "encoder:small_cnn"
    path.write_text(path.read_text() + "\n# changed\n")
    with pytest.raises(ValueError, match="the encoder file: SHA-256 .* \\(the file changed\\)"):
        train_run(config, tmp_path / "runs", progress=False)
    with pytest.raises(ValueError, match="changed since the run trained"):
        load_run(results.parent)


@pytest.mark.slow
def test_off_64_resolution_is_in_the_results_name(tmp_path):
    path = _write(tmp_path, GOOD.replace("stride=4", "stride=8") + "NAME = 'wide'\nRESOLUTION = 128\n")
    result = CliRunner().invoke(main, ["train", "--task", "MidPlan", "--agent", f"encoder:{path}", "--frames", "128",
                                       "--eval-every", "128", "--eval-episodes", "1", "--final-split", "val",
                                       "--final-episodes", "1", "--n-envs", "2", "--n-steps", "64",
                                       "--batch-size", "64", "--epochs", "1", "--vf-coef", "0.001", "--threads", "2",
                                       "--out", str(tmp_path / "runs")])
    torch.set_num_threads(int(os.environ["OMP_NUM_THREADS"]))  # the command set this process's threads
    assert result.exit_code == 0, result.output
    run_dir = tmp_path / "runs" / "MidPlan" / "encoder-enc" / "seed0"
    results = load(run_dir / "results_val.json", allow_partial=True)
    assert results.agent == "encoder:wide@128px"
    assert json.loads((run_dir / "config.json").read_text())["ppo"]["vf_coef"] == 0.001
    assert json.loads((run_dir / "compute.json").read_text())["torch_threads"] == 2


# A map example on every task and a vector one on every task (a map's or a vector's wiring into each
# task's policy is the same whatever the encoder computes): small_cnn's maps, GOOD's vectors on MidNav
# and MidExplore and the ResNet-18's on MidPlan; bank_normal's map (the bank imported from an encoder
# file) on MidPlan.
EXAMPLE_RUNS = [("small_cnn", task) for task in ("MidNav", "MidExplore", "MidPlan")]
EXAMPLE_RUNS += [("bank_normal", "MidPlan"), ("resnet18", "MidPlan"), ("vector", "MidNav"), ("vector", "MidExplore")]


@pytest.mark.slow
@pytest.mark.parametrize("example, task", EXAMPLE_RUNS)
def test_each_example_encoder_trains_on_each_task(tmp_path, task, example):
    path = _write(tmp_path, GOOD, "vector.py") if example == "vector" else EXAMPLES / f"{example}.py"
    config = RunConfig(task=task, agent=f"encoder:{path}", seed=0, frames=512,
                       eval_every=512, eval_episodes=1, checkpoint_every=256, final_split="val", final_episodes=1,
                       ppo=PPOConfig(n_envs=2, n_steps=128, batch_size=128, n_epochs=1))  # two updates, a checkpoint
    results = load(train_run(config, tmp_path, progress=False), allow_partial=True)
    assert results.agent == f"encoder:{example}" and len(results.episodes) == 3
    assert all(np.isfinite(e["return"]) for e in results.episodes)
