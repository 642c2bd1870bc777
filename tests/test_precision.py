"""bf16 on the matrix units: the choice of precision and device, one batch in both precisions (same
loss, same gradients), PPO's ratio before the first update, the fp32 learner left as it was, and
checkpoints, resumes and evaluations that keep a run's precision."""

import contextlib
import dataclasses
import importlib.util
import json
import re
from pathlib import Path

import numpy as np
import pytest
import torch
from stable_baselines3.common.policies import MultiInputActorCriticPolicy

from midbench import precision as numerics
from midbench.baselines.agents import parse_agent
from midbench.baselines.config import PPOConfig, RunConfig
from midbench.baselines.frame_encoder import FrameEncoder
from midbench.baselines.networks import Float32Head, MidBenchPolicy
from midbench.baselines.ppo import MidBenchPPO
from midbench.baselines.train import _new_model, train_run
from midbench.baselines.vec import make_training_env
from midbench.baselines.zoo_agent import ZooAgent, load_run
from midbench.features.bank import FeatureBank, encode_frames, shipped_bank
from midbench.results import ResultsError, save

from rollout_helpers import collect_rollout
from scoring_helpers import made_up_results

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
SMALL_PPO = PPOConfig(n_envs=2, n_steps=32, batch_size=64, n_epochs=1)


@pytest.fixture(scope="module")
def bank_dir():
    """The shipped bank: bf16 is judged on the trained encoders runs use (a randomly initialised
    residual encoder's features are less regular, and round differently)."""
    return shipped_bank()


def _model(task: str, agent: str, precision: str, bank_dir, seed: int = 0):
    config = RunConfig(task=task, agent=agent, seed=seed, precision=precision, device="cpu", bank=str(bank_dir),
                       ppo=SMALL_PPO)
    spec = parse_agent(agent)
    encoder = FrameEncoder(spec, seed, bank_dir, precision) if spec.encodes else None
    venv = make_training_env(task, spec, encoder, SMALL_PPO.n_envs, seed, channels_last_images=precision == "bf16")
    return _new_model(config, venv)


def test_precision_and_device_choices():
    assert numerics.resolve_precision("auto", "cuda") == "bf16"
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file():  # the kernel's own word on the CPU's bf16 units, not torch's
        flags = set(cpuinfo.read_text().split())
        assert numerics.cpu_has_bf16() == bool(flags & {"avx512_bf16", "amx_bf16"})
    assert numerics.resolve_precision("auto", "cpu") == ("bf16" if numerics.cpu_has_bf16() else "fp32")
    assert numerics.resolve_precision("fp32", "cuda") == "fp32"
    assert numerics.resolve_precision("bf16", "cpu") == "bf16"  # asked for, bf16 is what runs
    with pytest.raises(ValueError, match="allowed: auto, fp32, bf16"):
        numerics.resolve_precision("fp16", "cpu")
    with pytest.raises(ValueError, match="allowed: auto, cpu, cuda"):
        numerics.resolve_device("tpu")
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match="sees no CUDA GPU"):
            numerics.resolve_device("cuda")
    with pytest.raises(ValueError, match="allowed: auto, fp32, bf16"):
        RunConfig(task="MidPlan", agent="scratch", precision="half").check()


def _precision_script(name: str):
    spec = importlib.util.spec_from_file_location(f"precision_{name}", BENCHMARKS / "precision" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _kernels_module():
    return _precision_script("kernels")


def _assert_rounded_once(found: dict) -> None:
    """Every product equals the float64 result rounded to bf16 (float32 accumulation, one rounding)
    but for the rare element where summation order decides; the error is bf16's rounding alone."""
    kernels = _kernels_module()
    for name, pair in found.items():
        measured = kernels.exactness(*pair)
        assert measured["rounded_once"] >= 0.999, (name, measured)
        assert measured["relative_error"] <= 1.8e-3, (name, measured)  # bf16's rounding: about 1.65e-3


@pytest.mark.parametrize("onednn, instructions", [(True, True), (True, False), (False, False), (False, True)])
def test_bf16_products_take_float32_kernels_unless_onednn_has_bf16_instructions_to_run_on(
        onednn, instructions, monkeypatch):
    """oneDNN's bf16 kernels only where the CPU has bf16 instructions (AMX, AVX-512 BF16): on AVX-512
    without them oneDNN emulates bf16 at about half the speed of float32 kernels on the same values."""
    monkeypatch.setattr(numerics, "onednn_has_bf16", lambda: onednn)
    monkeypatch.setattr(numerics, "cpu_has_bf16", lambda: instructions)
    in_onednn = onednn and instructions
    assert numerics.bf16_in_onednn() == in_onednn
    assert numerics.hardware()["bf16_kernels"] == ("onednn" if in_onednn else "float32 on bf16 values")
    for precision, device in (("fp32", "cpu"), ("bf16", "cuda")):
        assert isinstance(numerics.matrix_kernels(precision, device, force=True), contextlib.nullcontext)
    kernels = numerics.matrix_kernels("bf16", "cpu")
    assert isinstance(kernels, contextlib.nullcontext) == in_onednn
    with numerics.matrix_kernels("bf16", "cpu", force=True):  # a region inside one adds no second mode
        assert isinstance(numerics.matrix_kernels("bf16", "cpu", force=True), contextlib.nullcontext)


def test_float32_kernels_round_each_bf16_product_once():
    with numerics.matrix_kernels("bf16", "cpu", force=True):
        _assert_rounded_once(_kernels_module().products(seed=3))


def test_float32_kernels_widen_a_frozen_weight_once_and_again_when_it_changes():
    torch.manual_seed(0)
    layers = [numerics.frozen(torch.nn.Linear(64, 32), "bf16"), numerics.frozen(torch.nn.Conv2d(4, 8, 3), "bf16")]
    inputs = [torch.randn(5, 64).bfloat16(), torch.randn(2, 4, 9, 9).bfloat16()]
    functions = [torch.nn.functional.linear, torch.nn.functional.conv2d]

    def by_hand(layer, x, function):  # float32 on the bf16 values, rounded once
        return function(x.float(), layer.weight.float(), layer.bias.float()).bfloat16()

    for layer, x, function in zip(layers, inputs, functions, strict=True):
        with torch.no_grad(), numerics.matrix_kernels("bf16", "cpu", force=True):
            assert torch.equal(layer(x), by_hand(layer, x, function))
            widened = layer.weight._float32_copy[1]
            layer(x)
            assert layer.weight._float32_copy[1] is widened  # the same float32 copy, not a new one
            layer.weight.mul_(-2)  # an in-place change (an optimizer's step)
            assert torch.equal(layer(x), by_hand(layer, x, function))
            layer.weight.data = layer.weight.data.flip(0).contiguous()  # new data under the same parameter
            assert torch.equal(layer(x), by_hand(layer, x, function))


@pytest.mark.skipif(not numerics.onednn_has_bf16(), reason="this CPU's oneDNN has no bf16 kernels")
def test_onednn_bf16_products_are_rounded_once_too():
    """The arithmetic float32 kernels give elsewhere is the one of oneDNN's own bf16 kernels."""
    _assert_rounded_once(_kernels_module().products(seed=3))


@pytest.mark.slow
@pytest.mark.parametrize("agent", ["scratch", "feature:depth_zbuffer"])
def test_bf16_training_never_takes_torch_s_slow_bf16_convolution(agent, bank_dir):
    """Rollout, the log-probabilities' recomputation and the epochs' forward and backward passes all
    run their products in oneDNN or as float32 kernels: torch's bf16 fallback (``_slow_conv2d`` on
    bf16, which rounds partial sums) never runs. (In float32 torch takes ``_slow_conv2d`` for some
    small convolutions, such as the encoders' 1 x 1 one at a rollout's batch: float32 accumulation.)"""
    model = _model("MidPlan", agent, "bf16", bank_dir)
    with torch.profiler.profile(activities=[torch.profiler.ProfilerActivity.CPU], record_shapes=True) as profile:
        model.learn(total_timesteps=SMALL_PPO.n_steps * SMALL_PPO.n_envs)
    events = profile.events()
    assert any(event.name == "aten::convolution_backward" for event in events)  # it did train
    assert not [event.name for event in events if "slow_conv" in event.name and "c10::BFloat16" in event.input_dtypes]


def _to_channels_last_images(batch: dict, images: set) -> dict:
    return {k: v.permute(0, 2, 3, 1).contiguous() if k in images else v for k, v in batch.items()}


@pytest.mark.parametrize(("task", "agent"), [("MidPlan", "scratch"), ("MidExplore", "scratch"),
                                             ("MidPlan", "feature:depth_zbuffer")])
def test_one_batch_gives_the_same_loss_and_gradients_in_both_precisions(task, agent, bank_dir):
    fp32, bf16 = _model(task, agent, "fp32", bank_dir), _model(task, agent, "bf16", bank_dir)
    for a, b in zip(fp32.policy.state_dict().values(), bf16.policy.state_dict().values(), strict=True):
        assert torch.equal(a, b)  # the same seed gives the same initial weights in both layouts
    collect_rollout(fp32)  # real observations of the task
    data = next(fp32.rollout_buffer.get(64))
    advantages = (data.advantages - data.advantages.mean()) / (data.advantages.std() + 1e-8)
    actions = data.actions.long().flatten()
    images = bf16.policy.features_extractor.channels_last_images
    losses, gradients = [], []
    for model, observations in ((fp32, data.observations), (bf16, _to_channels_last_images(data.observations, images))):
        values, log_prob, entropy = model.policy.evaluate_actions(observations, actions)
        ratio = torch.exp(log_prob - data.old_log_prob)
        policy_loss = -torch.min(advantages * ratio, advantages * ratio.clamp(0.9, 1.1)).mean()
        loss = policy_loss + 0.5 * (data.returns - values.flatten()).pow(2).mean() - 1e-4 * entropy.mean()
        assert log_prob.dtype == ratio.dtype == values.dtype == torch.float32
        model.policy.zero_grad()
        loss.backward()
        losses.append(loss.item())
        gradients.append([p.grad.flatten().float() for p in model.policy.parameters()])
    assert losses[1] == pytest.approx(losses[0], rel=1e-2)
    for g32, g16 in zip(*gradients, strict=True):
        if g32.norm() > 0:
            assert torch.nn.functional.cosine_similarity(g32, g16, dim=0) >= 0.99


@pytest.mark.parametrize("agent", ["scratch", "feature:depth_zbuffer"])
def test_ppo_ratios_are_exactly_one_before_the_first_update_in_bf16(agent, bank_dir):
    worst = {}
    for precision in ("fp32", "bf16"):
        model = _model("MidPlan", agent, precision, bank_dir)
        collect_rollout(model)
        if precision == "bf16":
            model._recompute_old_log_probs()  # what MidBenchPPO.train does first
        with torch.no_grad():
            ratios = [torch.exp(model.policy.evaluate_actions(d.observations, d.actions.long().flatten())[1]
                                - d.old_log_prob) for d in model.rollout_buffer.get(model.batch_size)]
        worst[precision] = float(torch.cat(ratios).sub(1).abs().max())
    assert worst["bf16"] == 0.0
    assert worst["fp32"] < 1e-5  # SB3's PPO as it is: rollout and update batches differ only by rounding


def test_the_fp32_learner_is_stable_baselines3_s(bank_dir):
    model = _model("MidPlan", "scratch", "fp32", bank_dir)
    assert not isinstance(model.policy.action_net, Float32Head)
    assert model.policy.normalize_images and model.policy.features_extractor.precision == "fp32"
    assert all(p.is_contiguous() for p in model.policy.parameters())
    assert model.env.observation_space["rgb"].shape == (12, 64, 64)  # SB3's VecTransposeImage
    reference = MultiInputActorCriticPolicy(model.observation_space, model.action_space, lambda _: 1e-4,
                                            **model.policy_kwargs)
    assert list(reference.state_dict()) == list(model.policy.state_dict())
    bf16 = _model("MidPlan", "scratch", "bf16", bank_dir)
    assert isinstance(bf16.policy, MidBenchPolicy) and isinstance(bf16.policy.value_net, Float32Head)
    assert bf16.env.observation_space["rgb"].shape == (64, 64, 12)  # images stay channels-last
    assert bf16.policy.features_extractor.before_last[0].weight.is_contiguous(memory_format=torch.channels_last)


def test_bf16_frozen_encoders_stay_close_to_fp32_and_store_what_autocast_computes(bank_dir):
    rgb = np.random.default_rng(0).integers(0, 256, (8, 64, 64, 3), dtype=np.uint8)
    fp32 = FeatureBank(["depth_zbuffer"], bank_dir).encode(rgb)
    bank = FeatureBank(["depth_zbuffer"], bank_dir, precision="bf16")
    bf16 = bank.encode(rgb)
    assert bf16.dtype == np.float32 and bf16.shape == fp32.shape
    assert np.corrcoef(fp32.ravel(), bf16.ravel())[0, 1] > 0.999
    assert all(p.dtype == torch.bfloat16 for p in bank.encoders[0].parameters())
    float32_weights = numerics.prepare(FeatureBank(["depth_zbuffer"], bank_dir).encoders[0], "bf16")
    assert np.array_equal(bf16, encode_frames([float32_weights], rgb, "bf16"))  # bit for bit


@pytest.mark.slow
def test_a_bf16_run_records_its_compute_resumes_in_it_and_evaluates_in_it(tmp_path, bank_dir):
    config = RunConfig(task="MidPlan", agent="feature:depth_zbuffer", frames=128, eval_every=64, eval_episodes=1,
                       checkpoint_every=64, final_split="val", final_episodes=1, bank=str(bank_dir),
                       precision="bf16", device="cpu", ppo=SMALL_PPO)
    results = train_run(config, tmp_path, progress=False)
    run_dir = results.parent
    document = json.loads((run_dir / "config.json").read_text())
    assert document["compute"]["precision"] == "bf16" and document["compute"]["device"] == "cpu"
    assert set(document["compute"]["hardware"]) >= {"cpu_capability", "cpu_bf16", "cpu_amx", "cuda"}
    agent = load_run(run_dir, bank_dir=bank_dir)
    assert agent.encoder.precision == "bf16" and agent.model.policy.features_extractor.precision == "bf16"
    assert isinstance(agent.model, MidBenchPPO)
    trained = MidBenchPPO.load(run_dir / "model.zip", device="cpu").policy  # float32 weights, as in training
    with torch.no_grad():  # the evaluation's bf16 weights give exactly what training's autocast gave
        assert torch.equal(agent.acting_policy().extract_features(_policy_inputs(0)),
                           trained.extract_features(_policy_inputs(0)))
    with pytest.raises(ValueError, match="precision: bf16 there, fp32 now"):
        train_run(RunConfig(**{**config.__dict__, "precision": "fp32"}), tmp_path, progress=False)
    assert train_run(config, tmp_path, progress=False) == results  # finished: not trained again


def _policy_inputs(seed: int) -> dict:
    """Observations of a MidPlan feature agent's policy (8 stacked features and targets)."""
    rng = np.random.default_rng(seed)
    return {"features": torch.as_tensor(rng.standard_normal((8, 32, 16, 16), dtype=np.float32)),
            "target": torch.as_tensor(rng.standard_normal((8, 12), dtype=np.float32))}


def test_a_bf16_agent_acts_with_a_frozen_copy_made_again_when_training_changes_the_weights(bank_dir):
    model = _model("MidPlan", "feature:depth_zbuffer", "bf16", bank_dir)
    agent = ZooAgent(model, parse_agent("feature:depth_zbuffer"))

    def agrees() -> bool:  # the copy's bf16 weights act as autocast's copies of the float32 ones
        with torch.no_grad():
            return torch.equal(agent.acting_policy().extract_features(_policy_inputs(1)),
                               model.policy.extract_features(_policy_inputs(1)))

    acting = agent.acting_policy()
    assert acting is not model.policy and acting.optimizer is None  # Adam's state is not copied
    assert all(p.dtype == torch.bfloat16 for p in acting.features_extractor.parameters())
    assert all(p.dtype == torch.float32 for p in model.policy.parameters())  # training's weights untouched
    assert agrees() and agent.acting_policy() is acting  # the same weights: the same copy
    collect_rollout(model)
    model.train()  # PPO's update: fused Adam moves the weights in place
    assert agent.acting_policy() is not acting and agrees()
    fp32 = ZooAgent(_model("MidPlan", "feature:depth_zbuffer", "fp32", bank_dir), parse_agent("feature:depth_zbuffer"))
    assert fp32.acting_policy() is fp32.model.policy  # fp32 acts with the model's own policy


def test_the_learning_check_refuses_two_seeds_that_are_one_sample(tmp_path):
    """analyse.py counts seeds (its rank test's n): two seeds with the same episodes are one sample, and
    a run directory copied whole (the same seed twice) is not a second seed either."""
    analyse = _precision_script("analyse")
    one = made_up_results("MidPlan", "scratch", [0], mean=-10.0)
    other = made_up_results("MidPlan", "scratch", [1], mean=-10.0, rng_seed=1)
    runs = {}
    for name, seed, episodes in (("seed0", 0, one.episodes), ("seed1", 1, other.episodes),
                                 ("seed2", 2, [{**e, "seed": 2} for e in one.episodes]), ("copy", 0, one.episodes)):
        runs[name] = tmp_path / name
        runs[name].mkdir()
        save(dataclasses.replace(one, episodes=episodes, seeds=[seed]), runs[name] / "results_val.json")
    assert sorted(analyse.seed_episodes("bf16", [runs["seed0"], runs["seed1"]])) == [0, 1]
    with pytest.raises(ResultsError, match="bf16: seeds 0 and 2 of scratch have the same episodes"):
        analyse.seed_episodes("bf16", [runs["seed0"], runs["seed1"], runs["seed2"]])
    with pytest.raises(ResultsError, match="fp32: seed\\(s\\) 0 of scratch are in more than one file"):
        analyse.seed_episodes("fp32", [runs["seed0"], runs["copy"]])


@pytest.mark.slow
def test_bench_train_prints_both_precisions_side_by_side():
    from click.testing import CliRunner

    from midbench.cli import main

    result = CliRunner().invoke(main, ["bench-train", "--agents", "scratch", "--frames", "1024", "--repeats", "1",
                                       "--epochs", "1"])
    assert result.exit_code == 0, result.output
    fp32, bf16 = (line for line in result.output.splitlines() if line.startswith("scratch"))
    assert "fp32:" in fp32 and "(1.00x)" in fp32 and "bf16:" in bf16
    for line in (fp32, bf16):
        assert re.search(r"updates \d+ samples/s vs \d+ standalone \| env steps \d+ frames/s vs \d+ standalone", line)
    bad = CliRunner().invoke(main, ["bench-train", "--precisions", "fp32,int4"])
    assert bad.exit_code != 0 and "allowed: auto, fp32, bf16" in bad.output
