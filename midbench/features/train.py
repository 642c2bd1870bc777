"""One training recipe for every feature of the bank (``midbench features train``).

For each feature: the encoder and a readout head train together on train-split frames (AdamW, the
same steps, batch, learning rate and weight decay for all), with random colour changes on the
frames (:func:`augment_colours`). Every ``eval_every`` steps the pair is scored on *selection*
frames, rendered from the val buildings with another seed, and the best-scoring state is kept
(early stopping: with two train buildings the encoders otherwise fit those buildings). A head of
the same shape then trains the same way on a frozen random-projection encoder, and both are scored
on the val frames (:func:`~.networks.error_fn`), which neither training nor selection saw. Test
buildings are never rendered. The card (``<feature>.json``) records data, loss, score, the train,
selection and val errors of both and the seeds; the encoder weights go to ``<feature>.pt``.
Training resumes from ``<feature>.ckpt`` and skips finished features.
"""

from __future__ import annotations

import copy
import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from .frames import Frames, render_frames
from .labels import LABELS, inputs_and_targets
from .networks import Encoder, class_weights, error_fn, loss_fn, random_projection, readout

LOSS_NAMES = {"dense": "L1", "vector": "L1", "multilabel": "binary cross-entropy, class-balanced",
              "classes": "cross-entropy, class-balanced", "dense_classes": "cross-entropy, class-balanced"}
SCORE_NAMES = {"dense": "L1", "vector": "L1", "multilabel": "balanced error over labels",
               "classes": "balanced error rate", "dense_classes": "balanced error rate per pixel"}
SELECTION_SEED_OFFSET = 1  # selection frames: the val buildings, rendered with seed + 1


@dataclass
class Recipe:
    steps: int = 1500
    batch: int = 64
    learning_rate: float = 1e-3
    weight_decay: float = 1e-3
    eval_every: int = 100
    train_frames: int = 6000
    select_frames: int = 500
    val_frames: int = 1000
    seed: int = 0
    checkpoint_every: int = 250


@dataclass
class BankFrames:
    train: Frames  # train buildings: what the encoders learn from
    select: Frames  # val buildings, another seed: which training step is kept
    val: Frames  # val buildings: the score on the card


def load_or_render(split: str, count: int, seed: int, cache: Path) -> Frames:
    path = cache / f"frames_{split}_{count}_{seed}.npz"
    if path.is_file():
        return Frames.load(path)
    frames = render_frames(split, count, seed)
    cache.mkdir(parents=True, exist_ok=True)
    frames.save(path)
    return frames


def load_bank_frames(recipe: Recipe, cache: Path) -> BankFrames:
    return BankFrames(load_or_render("train", recipe.train_frames, recipe.seed, cache),
                      load_or_render("val", recipe.select_frames, recipe.seed + SELECTION_SEED_OFFSET, cache),
                      load_or_render("val", recipe.val_frames, recipe.seed, cache))


def augment_colours(rgb: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Random brightness, per-channel gain and channel order per frame: val and test buildings use
    textures train never shows, so the encoders must not lean on the train textures' colours."""
    n = len(rgb)
    gain = rng.uniform(0.6, 1.4, (n, 1, 1, 1)) * rng.uniform(0.8, 1.2, (n, 1, 1, 3))
    out = np.clip(rgb * gain, 0, 255).astype(np.uint8)
    orders = rng.permuted(np.tile(np.arange(3), (n, 1)), axis=1)
    return np.take_along_axis(out, orders[:, None, None, :], axis=3)


class LabelledFrames:
    """Frames with one feature's targets. Targets that do not depend on the frame's colours are
    computed once for all frames; the others per batch, after augmentation."""

    def __init__(self, name: str, frames: Frames):
        self.name, self.frames = name, frames
        label = LABELS[name]
        self.fixed = label.target(frames) if label.corrupt is None and not label.from_rgb else None

    def __len__(self) -> int:
        return len(self.frames)

    def batch(self, index: np.ndarray, rng: np.random.Generator, augment: bool = False):
        batch = self.frames.subset(index)
        if augment:
            batch.rgb = augment_colours(batch.rgb, rng)
        if self.fixed is not None:
            inputs, targets = batch.rgb, self.fixed[index]
        else:
            inputs, targets = inputs_and_targets(self.name, batch, rng)
        return (torch.from_numpy(np.ascontiguousarray(inputs.transpose(0, 3, 1, 2))),
                torch.from_numpy(np.ascontiguousarray(targets)))


def score(encoder: Encoder, head: torch.nn.Module, frames: LabelledFrames, seed: int) -> float:
    """The error of ``encoder`` + ``head`` on all of ``frames`` (:func:`error_fn`, lower is better)."""
    rng = np.random.default_rng([seed, 99])
    outputs, targets = [], []
    with torch.no_grad():
        for start in range(0, len(frames), 256):
            x, y = frames.batch(np.arange(start, min(start + 256, len(frames))), rng)
            outputs.append(head(encoder(x)))
            targets.append(y)
    return float(error_fn(LABELS[frames.name].kind)(torch.cat(outputs), torch.cat(targets)))


def _training_weights(frames: LabelledFrames) -> torch.Tensor | None:
    label = LABELS[frames.name]
    if frames.fixed is None:
        return None  # jigsaw's orders are drawn uniformly; the other per-batch targets are regressions
    return class_weights(label.kind, torch.from_numpy(frames.fixed), label.channels)


def _fit(encoder, head, train: LabelledFrames, select: LabelledFrames, recipe, rng, checkpoint, desc) -> dict:
    """Train ``encoder`` and ``head`` (only their trainable parameters), leave them in the state that
    scored best on ``select``; return that step and its selection error."""
    trainable = [p for p in list(encoder.parameters()) + list(head.parameters()) if p.requires_grad]
    optimizer = torch.optim.AdamW(trainable, lr=recipe.learning_rate, weight_decay=recipe.weight_decay)
    loss = loss_fn(LABELS[train.name].kind, _training_weights(train))
    start, best = 0, {"step": 0, "selection_error": float("inf"), "encoder": None, "head": None}
    if checkpoint is not None and checkpoint.is_file():
        state = torch.load(checkpoint, weights_only=False)
        encoder.load_state_dict(state["encoder"])
        head.load_state_dict(state["head"])
        optimizer.load_state_dict(state["optimizer"])
        rng.bit_generator.state = state["rng"]
        torch.set_rng_state(state["torch_rng"])
        start, best = state["step"], state["best"]
    steps = tqdm(range(start, recipe.steps), desc=desc, initial=start, total=recipe.steps, unit="step", leave=False)
    for step in steps:
        x, y = train.batch(rng.integers(len(train), size=recipe.batch), rng, augment=True)
        value = loss(head(encoder(x)), y)
        optimizer.zero_grad()
        value.backward()
        optimizer.step()
        if (step + 1) % recipe.eval_every == 0 or step + 1 == recipe.steps:
            error = score(encoder, head, select, recipe.seed)
            if error < best["selection_error"]:
                best = {"step": step + 1, "selection_error": error,
                        "encoder": copy.deepcopy(encoder.state_dict()), "head": copy.deepcopy(head.state_dict())}
            steps.set_postfix(selection_error=f"{error:.4f}", best=f"{best['selection_error']:.4f}")
        if checkpoint is not None and ((step + 1) % recipe.checkpoint_every == 0 or step + 1 == recipe.steps):
            torch.save({"encoder": encoder.state_dict(), "head": head.state_dict(), "optimizer": optimizer.state_dict(),
                        "rng": rng.bit_generator.state, "torch_rng": torch.get_rng_state(), "step": step + 1,
                        "best": best}, checkpoint)
    if best["encoder"] is not None:
        encoder.load_state_dict(best["encoder"])
        head.load_state_dict(best["head"])
    return {"step": best["step"], "selection_error": best["selection_error"]}


def _train_and_score(encoder, head, data: BankFrames, name, recipe, rng, checkpoint, desc) -> dict:
    labelled = {split: LabelledFrames(name, getattr(data, split)) for split in ("train", "select", "val")}
    kept = _fit(encoder, head, labelled["train"], labelled["select"], recipe, rng, checkpoint, desc)
    train_sample = LabelledFrames(name, data.train.subset(np.arange(min(len(data.train), recipe.val_frames))))
    return {"kept_step": kept["step"], "selection_error": kept["selection_error"],
            "train_error": score(encoder, head, train_sample, recipe.seed),
            "val_error": score(encoder, head, labelled["val"], recipe.seed)}


def train_feature(name: str, data: BankFrames, recipe: Recipe, out: Path) -> dict:
    """Train one feature's encoder, score it and its random-projection control; write weights and card."""
    card_path = out / f"{name}.json"
    if card_path.is_file():
        return json.loads(card_path.read_text())
    out.mkdir(parents=True, exist_ok=True)
    index = sorted(LABELS).index(name)
    label = LABELS[name]
    torch.manual_seed(recipe.seed * 1000 + index)
    encoder, head = Encoder(), readout(label.kind, label.channels)
    feature = _train_and_score(encoder, head, data, name, recipe, np.random.default_rng([recipe.seed, index]),
                               out / f"{name}.ckpt", name)
    encoder.eval()

    projection_seed = recipe.seed * 1000 + 500 + index
    control = random_projection(projection_seed)
    torch.manual_seed(projection_seed)
    control_head = readout(label.kind, label.channels)
    control_rng = np.random.default_rng([recipe.seed, index, 1])
    control_scores = _train_and_score(control, control_head, data, name, recipe, control_rng, None,
                                      f"{name} (random projection)")

    torch.save(encoder.state_dict(), out / f"{name}.pt")
    card = {
        "feature": name, "target": label.kind, "channels": label.channels,
        "loss": LOSS_NAMES[label.kind], "score": SCORE_NAMES[label.kind],
        "data": {split: f"{len(frames)} frames of the {kind} buildings {sorted(map(str, set(frames.building)))}"
                 for split, kind, frames in (("train", "train", data.train), ("select", "val", data.select),
                                             ("val", "val", data.val))},
        "recipe": asdict(recipe),
        **feature,
        "random_projection": control_scores,
        "random_projection_val_error": control_scores["val_error"],
        "random_projection_seed": projection_seed,
        "beats_random_projection": feature["val_error"] < control_scores["val_error"],
    }
    card_path.write_text(json.dumps(card, indent=1) + "\n")
    (out / f"{name}.ckpt").unlink(missing_ok=True)
    return card


def train_bank(features: list[str], recipe: Recipe, out: Path) -> list[dict]:
    data = load_bank_frames(recipe, out / "frames")
    return [train_feature(name, data, recipe, out) for name in tqdm(features, desc="features", unit="feature")]
