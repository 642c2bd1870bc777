"""Labels for every feature, and the training recipe on a tiny run (resume, cards, seeds)."""

import json

import numpy as np
import pytest
import torch

from midbench.envs.buildings import SEMANTIC_CLASSES
from midbench.features import FEATURES
from midbench.features.frames import Frames, render_frames
from midbench.features.labels import LABELS, _reshading, inputs_and_targets
from midbench.features.networks import FEATURE_SHAPE, Encoder, random_projection, readout
from midbench.features.train import BankFrames, Recipe, train_feature


@pytest.fixture(scope="module")
def frames():
    return render_frames("train", 24, seed=0, progress=False)


def test_frames_come_from_train_buildings_and_are_seeded(frames, tmp_path):
    assert set(frames.building) == {"nav_train_00", "large_train_00"}
    assert frames.rgb.shape == (24, 64, 64, 3) and frames.rgb.dtype == np.uint8
    again = render_frames("train", 24, seed=0, progress=False)
    assert (again.rgb == frames.rgb).all() and (again.yaw == frames.yaw).all()
    frames.save(tmp_path / "f.npz")
    loaded = Frames.load(tmp_path / "f.npz")
    assert (loaded.normal == frames.normal).all() and list(loaded.building) == list(frames.building)


@pytest.mark.parametrize("name", FEATURES)
def test_every_label_has_targets_of_its_kind(name, frames):
    label = LABELS[name]
    inputs, targets = inputs_and_targets(name, frames, np.random.default_rng(0))
    assert inputs.shape == frames.rgb.shape and inputs.dtype == np.uint8
    assert len(targets) == len(frames) and np.isfinite(targets).all()
    if label.kind == "dense":
        assert targets.shape[1:] == (label.channels, 32, 32) and targets.dtype == np.float32
        assert targets.min() >= -1.0 - 1e-6 and targets.max() <= 1.0 + 1e-6
        assert targets.std() > 0  # not a constant
    elif label.kind == "dense_classes":
        assert targets.shape[1:] == (32, 32) and targets.max() < label.channels
    elif label.kind in ("classes",):
        assert targets.shape == (len(frames),) and 0 <= targets.min() and targets.max() < label.channels
    else:
        assert targets.shape == (len(frames), label.channels)


def test_labels_mean_what_they_say(frames):
    rng = np.random.default_rng(0)
    # denoising: the input is noisy, the target is the clean frame
    noisy, clean = inputs_and_targets("denoising", frames, rng)
    assert np.abs(noisy.astype(int) - frames.rgb).mean() > 10
    assert np.allclose(clean, LABELS["autoencoding"].target(frames))
    # jigsaw: order 0 is the identity permutation, and the tiles are a permutation of the frame
    shuffled, orders = inputs_and_targets("jigsaw", frames, rng)
    assert (np.sort(shuffled.reshape(len(frames), -1), 1) == np.sort(frames.rgb.reshape(len(frames), -1), 1)).all()
    identity = orders == 0
    assert (shuffled[identity] == frames.rgb[identity]).all()
    # reshading: floors are lit the same everywhere
    shade = _reshading(frames)
    floor = frames.semantic == SEMANTIC_CLASSES.index("floor")
    assert floor.any() and np.ptp(shade[floor]) < 1e-4
    # depth targets grow with depth
    depth = LABELS["depth_zbuffer"].target(frames)[:, 0]
    pooled = frames.depth.reshape(len(frames), 32, 2, 32, 2).mean((2, 4))
    assert np.corrcoef(depth.ravel(), pooled.ravel())[0, 1] > 0.9


def test_encoder_shape_and_random_projection_is_frozen_and_seeded():
    x = torch.randint(0, 256, (5, 3, 64, 64), dtype=torch.uint8)
    assert Encoder()(x).shape == (5, *FEATURE_SHAPE)
    a, b = random_projection(3), random_projection(3)
    assert torch.equal(a(x), b(x)) and not torch.equal(a(x), random_projection(4)(x))
    assert not any(p.requires_grad for p in a.parameters())
    out = a(x)
    assert out.mean().abs() < 1e-4 and (out.std() - 1).abs() < 0.05  # normalised maps


def test_tiny_training_run_writes_a_card_and_resumes(frames, tmp_path):
    data = BankFrames(frames.subset(np.arange(16)), frames.subset(np.arange(16, 20)), frames.subset(np.arange(20, 24)))
    recipe = Recipe(steps=6, batch=4, eval_every=2, checkpoint_every=3, learn_frames=16, val_frames=4, controls=2)
    card = train_feature("normal", data, recipe, tmp_path)
    assert card["feature"] == "normal" and card["loss"] == "L1"
    assert np.isfinite(card["val_error"]) and np.isfinite(card["random_projection_val_error"])
    assert [c["seed"] for c in card["random_projection"]] == [500, 501]
    low, high = card["random_projection_val_range"]
    assert low <= card["random_projection_val_error"] <= high
    assert card["beats_random_projection"] == (card["val_error"] < low - (high - low))
    assert card["architecture"]["parameters"] == sum(p.numel() for p in Encoder().parameters())
    assert card["data"]["learn"]["frames"] == 16 and card["recipe"]["precision"] in ("fp32", "bf16")
    assert card["kept_step"] in (2, 4, 6) and np.isfinite(card["train_error"])
    assert (tmp_path / "normal.pt").is_file() and not (tmp_path / "normal.ckpt").exists()
    weights = torch.load(tmp_path / "normal.pt")
    Encoder().load_state_dict(weights)
    assert json.loads((tmp_path / "normal.json").read_text()) == card
    # a finished feature is not trained again
    assert train_feature("normal", data, recipe, tmp_path) == card


def test_training_is_seeded(frames, tmp_path):
    data = BankFrames(frames.subset(np.arange(16)), frames.subset(np.arange(16, 20)), frames.subset(np.arange(20, 24)))
    recipe = Recipe(steps=4, batch=4, eval_every=2, learn_frames=16, val_frames=4, controls=1)
    a = train_feature("vanishing_point", data, recipe, tmp_path / "a")
    b = train_feature("vanishing_point", data, recipe, tmp_path / "b")
    assert a["val_error"] == b["val_error"] and a["random_projection_val_error"] == b["random_projection_val_error"]
    head = readout("vector", 2)
    assert head(torch.zeros(1, *FEATURE_SHAPE)).shape == (1, 2)


@pytest.mark.slow
def test_transfer_matrix_on_a_tiny_bank(frames, tmp_path):
    from midbench.features.affinity import from_file
    from midbench.features.transfer import transfer_matrix, write_matrix

    torch.manual_seed(0)
    encoders = {name: random_projection(k) for k, name in enumerate(FEATURES)}
    train, val = frames.subset(np.arange(16)), frames.subset(np.arange(16, 24))
    errors, control_errors = transfer_matrix(encoders, [random_projection(98), random_projection(99)], train, val,
                                             steps=2, progress=False)
    assert errors.shape == (20, 20) and control_errors.shape == (2, 20)
    random_errors = control_errors.mean(0)
    assert np.isfinite(errors).all() and (errors >= 0).all()
    path = tmp_path / "transfer.tsv"
    write_matrix(path, list(FEATURES), errors, random_errors, "test")
    affinity = from_file(path)
    assert affinity.sources == list(FEATURES) and affinity.values.shape == (20, 20)
    assert np.allclose(affinity.values, random_errors[None, :] / np.maximum(errors, 1e-12), rtol=1e-5)


def test_own_target_readouts_match_the_transfer_matrix(frames):
    from midbench.features.transfer import own_target_readouts, transfer_matrix

    names = ["depth_zbuffer", "jigsaw"]
    encoders = {name: random_projection(k) for k, name in enumerate(names)}
    controls = [random_projection(98), random_projection(99)]
    train, scored = frames.subset(np.arange(16)), frames.subset(np.arange(16, 24))
    readouts = own_target_readouts(encoders, controls, train, scored, steps=3, progress=False)
    errors, control_errors = transfer_matrix(encoders, controls, train, scored, steps=3, progress=False)
    for i, name in enumerate(names):  # the same readout, whichever pairs are asked for
        j = FEATURES.index(name)
        assert readouts[name]["error"] == pytest.approx(errors[i, j], rel=1e-5)
        assert readouts[name]["controls"] == pytest.approx(list(control_errors[:, j]), rel=1e-5)


def test_beating_the_controls_means_outside_their_spread():
    from midbench.features.train import beats_controls

    assert beats_controls(0.5, [1.0, 1.1, 1.2])
    assert not beats_controls(0.85, [1.0, 1.1, 1.2])  # below all, but by less than their range
    assert not beats_controls(1.05, [1.0, 1.1, 1.2])


def test_the_bank_learns_from_vision_buildings_and_selects_on_others():
    from midbench.envs import splits
    from midbench.features.train import BANK_DATA, SELECTION_BUILDINGS_PER_FAMILY, vision_buildings

    learn, select = vision_buildings("learn"), vision_buildings("select")
    assert not set(learn) & set(select) and sorted(learn + select) == sorted(splits.vision_buildings())
    assert len(select) == 2 * SELECTION_BUILDINGS_PER_FAMILY
    assert {BANK_DATA[part][0] for part in ("learn", "select")} == {"vision"}
    assert BANK_DATA["val"][0] == "val" and BANK_DATA["test"][0] == "test"


def test_the_encoder_sees_the_whole_frame():
    from midbench.features.networks import receptive_field

    encoder = Encoder()
    assert receptive_field(encoder) >= 64
    # measured: the gradient of one output unit reaches every input pixel it claims to
    x = torch.zeros(1, 3, 64, 64, requires_grad=True)
    torch.manual_seed(0)
    encoder.net[-2](encoder.net[:-2](x / 127.5 - 1.0))[0, 0, 0, 0].backward()
    reached = (x.grad[0].abs().sum(0) > 0).nonzero()
    assert reached.max().item() >= 60  # a corner unit sees across the frame


def test_balanced_errors_do_not_reward_guessing_the_common_class():
    from midbench.features.networks import class_weights, error_fn

    y = torch.tensor([0] * 90 + [1] * 10)
    always_zero = torch.zeros(100, 2)
    always_zero[:, 0] = 1
    assert float(error_fn("classes")(always_zero, y)) == pytest.approx(0.5)  # plain error rate: 0.1
    perfect = torch.nn.functional.one_hot(y, 2).float()
    assert float(error_fn("classes")(perfect, y)) == 0.0
    labels = torch.zeros(100, 3)
    labels[:10, 0] = 1
    labels[:50, 1] = 1
    assert float(error_fn("multilabel")(torch.full((100, 3), -5.0), labels)) == pytest.approx(0.5)
    weights = class_weights("classes", y, 2)
    assert float(weights[1] / weights[0]) == pytest.approx(9.0)
    assert class_weights("dense", torch.zeros(3), 1) is None
