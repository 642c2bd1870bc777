"""One observation path (issue 37): every entry point of the zoo's policy scales images once.

For every agent kind on every task, on the same real observations of the task's training env, the
action distribution and the value that each entry point computes (``forward``, ``evaluate_actions``,
``get_distribution``, ``predict_values``, ``_predict``, ``predict``, the zoo agent's acting policy)
are the ones ``evaluate_actions`` (what PPO's update trains) computes, and bf16 gives fp32's numbers
within bf16's rounding on the same weights. The policies here are given power first: their heads'
weights are scaled up, so the action distribution is far from uniform and moves with the image
(an untrained head starts almost uniform, where a wrongly scaled image would go unseen).
"""

from pathlib import Path

import numpy as np
import pytest
import torch

from midbench import precision as numerics
from midbench.baselines.agents import parse_agent
from midbench.baselines.config import PPOConfig, RunConfig
from midbench.baselines.frame_encoder import FrameEncoder
from midbench.baselines.networks import MidBenchPolicy
from midbench.baselines.train import _new_model
from midbench.baselines.vec import make_training_env
from midbench.baselines.zoo_agent import ZooAgent
from midbench.envs.tasks import TASKS
from midbench.features.bank import shipped_bank

from edit_loop import representatives
from rollout_helpers import collect_rollout

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "encoders"
PPO = PPOConfig(n_envs=2, n_steps=8, batch_size=16, n_epochs=1)
KINDS = ["scratch", "blind", "random_projection", "pixels", "feature:normal", "max_coverage:k2",
         f"encoder:{Path(__file__).resolve().parents[1] / 'benchmarks' / 'encoder_files' / 'normal_vector.py'}"]
BF16_LOGITS = 0.05  # bf16 rounds each product to 8 bits: on logits of a few units, a few hundredths


def _model(task: str, agent: str, precision: str, ppo: PPOConfig = PPO):
    config = RunConfig(task=task, agent=agent, seed=0, precision=precision, device="cpu", ppo=ppo)
    spec = parse_agent(agent, seed=0)
    encoder = FrameEncoder(spec, 0, shipped_bank(), precision) if spec.encodes else None
    venv = make_training_env(task, spec, encoder, ppo.n_envs, 0, channels_last_images=precision == "bf16")
    return _new_model(config, venv), spec


def _observations(model) -> dict:
    """A rollout's observations of the task's training env, as the update reads them."""
    collect_rollout(model)
    return next(model.rollout_buffer.get(model.n_steps * model.n_envs)).observations


def _give_power(policy) -> None:
    """Outputs that move with the image: every bias drawn (SB3 starts them at 0, so a black frame
    would give zero features), then the action head's weights x 300 (logits of several units) and
    the value head's x 30."""
    generator = torch.Generator().manual_seed(0)
    with torch.no_grad():
        for name, parameter in policy.named_parameters():
            if name.endswith("bias"):
                parameter.copy_(0.1 * torch.randn(parameter.shape, generator=generator))
        for head, gain in ((policy.action_net, 300.0), (policy.value_net, 30.0)):
            for parameter in head.parameters():
                parameter.mul_(gain)


def _reference(policy, observations: dict) -> tuple[torch.Tensor, torch.Tensor]:
    """Log-probabilities of every action and values, by ``evaluate_actions``: PPO's update."""
    n = len(next(iter(observations.values())))
    with torch.no_grad():
        per_action = [policy.evaluate_actions(observations, torch.full((n,), a)) for a in range(3)]
    return torch.stack([log_prob for _, log_prob, _ in per_action], 1), per_action[0][0].flatten()


def _entry_points(policy, observations: dict) -> dict[str, tuple[torch.Tensor, torch.Tensor | None]]:
    """(log-probabilities of every action or of the argmax action, values or None) of each entry point."""
    with torch.no_grad():
        actions, values, log_prob = policy.forward(observations, deterministic=True)
        found = {"forward": (log_prob, values.flatten(), actions),
                 "get_distribution": (policy.get_distribution(observations).distribution.logits, None, None),
                 "predict_values": (None, policy.predict_values(observations).flatten(), None),
                 "_predict": (None, None, policy._predict(observations, deterministic=True))}
    numpy = {k: v.numpy() for k, v in observations.items()}
    predicted, _ = policy.predict(numpy, deterministic=True)
    found["predict"] = (None, None, torch.as_tensor(predicted))
    return found


def _assert_same(reference: tuple, found: dict, exact: bool) -> None:
    log_probs, values = reference
    close = (lambda a, b: torch.equal(a, b)) if exact else (lambda a, b: torch.allclose(a, b, atol=1e-5, rtol=1e-5))
    best = log_probs.argmax(1)
    for name, (found_log_probs, found_values, found_actions) in found.items():
        if found_log_probs is not None:
            expected = log_probs if found_log_probs.dim() == 2 else log_probs.gather(1, best[:, None])[:, 0]
            assert close(found_log_probs, expected), name
        if found_values is not None:
            assert close(found_values, values), name
        if found_actions is not None:
            assert torch.equal(found_actions.flatten(), best), name


def _channels_last(observations: dict, policy) -> dict:
    images = policy.features_extractor.channels_last_images
    return {k: v.permute(0, 2, 3, 1).contiguous() if k in images else v for k, v in observations.items()}


@pytest.mark.parametrize("agent", KINDS, ids=lambda a: a.split("/")[-1])
@pytest.mark.parametrize("task", representatives(TASKS, keep=["MidExplore"]))  # MidExplore: frames and a map
def test_every_entry_point_sees_what_the_update_sees_in_both_precisions(task, agent):
    fp32, spec = _model(task, agent, "fp32")
    bf16, _ = _model(task, agent, "bf16")
    assert isinstance(bf16.policy, MidBenchPolicy) and not bf16.policy.normalize_images
    for a, b in zip(fp32.policy.state_dict().values(), bf16.policy.state_dict().values(), strict=True):
        assert torch.equal(a, b)  # the same seed: the same weights in both precisions
    for model in (fp32, bf16):
        _give_power(model.policy)
    observations = _observations(fp32)
    reference = {}
    for precision, model, batch in (("fp32", fp32, observations), ("bf16", bf16, _channels_last(observations, bf16.policy))):
        log_probs, values = reference[precision] = _reference(model.policy, batch)
        assert log_probs.exp().max(1).values.mean() > 0.6, "the powered policy is not far from uniform"
        if not (spec.kind == "blind" and task == "MidNav"):  # MidNav's blind sees nothing at all
            assert log_probs.argmax(1).unique().numel() > 1 or values.std() > 0.1, "its output does not move"
        _assert_same(reference[precision], _entry_points(model.policy, batch), exact=precision == "fp32")
        acting = ZooAgent(model, spec).acting_policy()  # bf16: a frozen copy, the weights in bf16
        with torch.no_grad():
            acted = acting.get_distribution(batch).distribution.logits
        assert torch.allclose(acted, log_probs, atol=1e-5) if precision == "fp32" else torch.equal(acted, log_probs)
    (log_probs32, values32), (log_probs16, values16) = reference["fp32"], reference["bf16"]
    assert (log_probs16 - log_probs32).abs().max() < BF16_LOGITS * max(1.0, float(log_probs32.abs().max()))
    assert (values16 - values32).abs().max() < BF16_LOGITS * max(1.0, float(values32.abs().max()))


def test_a_trained_zoo_agent_acts_on_its_training_observations_as_it_trained():
    """A policy fitted on its own rollout's observations through ``evaluate_actions`` (PPO's update
    path) to an action that depends on the image acts the same through the harness's acting path:
    not uniform, and the action it learnt. (With images scaled twice, every frame was black to the
    acting path and it chose one action for all.)"""
    model, spec = _model("MidNav", "scratch", "bf16", PPOConfig(n_envs=2, n_steps=16, batch_size=32, n_epochs=1))
    observations = _observations(model)
    brightness = observations["rgb"][..., -3:].float().mean((1, 2, 3))  # the newest frame's
    taught = (brightness > brightness.median()).long()  # bright views: forward; dark: turn left
    optimizer = torch.optim.Adam(model.policy.parameters(), lr=1e-3)
    with numerics.matrix_kernels("bf16", "cpu"):
        for _ in range(60):
            _, log_prob, _ = model.policy.evaluate_actions(observations, taught)
            optimizer.zero_grad()
            (-log_prob.mean()).backward()
            optimizer.step()
    log_probs, _ = _reference(model.policy, observations)
    with torch.no_grad():
        acted = ZooAgent(model, spec).acting_policy().get_distribution(observations).distribution.logits
    assert torch.equal(acted, log_probs)
    entropy = -(log_probs.exp() * log_probs).sum(1)
    assert float(entropy.mean()) < np.log(3) - 0.5, float(entropy.mean())
    assert float((acted.argmax(1) == taught).float().mean()) >= 0.8
