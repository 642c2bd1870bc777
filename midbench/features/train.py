"""One training recipe for every feature of the bank (``midbench features train``).

For each feature: the encoder and a readout head train together on train-split frames (Adam, the
same steps, batch and learning rate for all); then a head of the same shape trains on a frozen
random-projection encoder, and both are scored on val-building frames (:func:`~.networks.error_fn`).
Frames get random colour changes while training (:func:`augment_colours`). The card
(``<feature>.json``) records data, loss, score, both val errors and the seeds; the encoder weights
go to ``<feature>.pt``. Training resumes from ``<feature>.ckpt`` and skips finished features.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from .frames import Frames, render_frames
from .labels import LABELS, inputs_and_targets
from .networks import Encoder, error_fn, loss_fn, random_projection, readout


@dataclass
class Recipe:
    steps: int = 1500
    batch: int = 64
    learning_rate: float = 1e-3
    train_frames: int = 6000
    val_frames: int = 1000
    seed: int = 0
    checkpoint_every: int = 250


def load_or_render(split: str, count: int, seed: int, cache: Path) -> Frames:
    path = cache / f"frames_{split}_{count}_{seed}.npz"
    if path.is_file():
        return Frames.load(path)
    frames = render_frames(split, count, seed)
    cache.mkdir(parents=True, exist_ok=True)
    frames.save(path)
    return frames


def _to_tensor(targets: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.ascontiguousarray(targets))


def augment_colours(rgb: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Random brightness, per-channel gain and channel order per frame: val and test buildings use
    textures train never shows, so the encoders must not lean on the train textures' colours."""
    n = len(rgb)
    gain = rng.uniform(0.6, 1.4, (n, 1, 1, 1)) * rng.uniform(0.8, 1.2, (n, 1, 1, 3))
    out = np.clip(rgb * gain, 0, 255).astype(np.uint8)
    orders = rng.permuted(np.tile(np.arange(3), (n, 1)), axis=1)
    return np.take_along_axis(out, orders[:, None, None, :], axis=3)


def _batch(name, frames, index, rng, augment=False):
    batch = frames.subset(index)
    if augment:
        batch.rgb = augment_colours(batch.rgb, rng)  # targets derived from colour follow the new frames
    inputs, targets = inputs_and_targets(name, batch, rng)
    return torch.from_numpy(np.ascontiguousarray(inputs.transpose(0, 3, 1, 2))), _to_tensor(targets)


def score(name: str, encoder: Encoder, head: torch.nn.Module, frames: Frames, seed: int) -> float:
    """Mean error of ``encoder`` + ``head`` on ``frames`` (:func:`error_fn`, lower is better)."""
    rng = np.random.default_rng([seed, 99])
    loss = error_fn(LABELS[name].kind)
    total, count = 0.0, 0
    with torch.no_grad():
        for start in range(0, len(frames), 256):
            index = np.arange(start, min(start + 256, len(frames)))
            x, y = _batch(name, frames, index, rng)
            total += float(loss(head(encoder(x)), y)) * len(index)
            count += len(index)
    return total / count


def _fit(name, encoder, head, frames, recipe, rng, checkpoint: Path | None, desc: str):
    trainable = [p for p in list(encoder.parameters()) + list(head.parameters()) if p.requires_grad]
    optimizer = torch.optim.Adam(trainable, lr=recipe.learning_rate)
    loss = loss_fn(LABELS[name].kind)
    start = 0
    if checkpoint is not None and checkpoint.is_file():
        state = torch.load(checkpoint, weights_only=False)
        encoder.load_state_dict(state["encoder"])
        head.load_state_dict(state["head"])
        optimizer.load_state_dict(state["optimizer"])
        rng.bit_generator.state = state["rng"]
        torch.set_rng_state(state["torch_rng"])
        start = state["step"]
    steps = tqdm(range(start, recipe.steps), desc=desc, initial=start, total=recipe.steps, unit="step", leave=False)
    for step in steps:
        x, y = _batch(name, frames, rng.integers(len(frames), size=recipe.batch), rng, augment=True)
        value = loss(head(encoder(x)), y)
        optimizer.zero_grad()
        value.backward()
        optimizer.step()
        if checkpoint is not None and ((step + 1) % recipe.checkpoint_every == 0 or step + 1 == recipe.steps):
            torch.save({"encoder": encoder.state_dict(), "head": head.state_dict(), "optimizer": optimizer.state_dict(),
                        "rng": rng.bit_generator.state, "torch_rng": torch.get_rng_state(), "step": step + 1},
                       checkpoint)


def train_feature(name: str, train: Frames, val: Frames, recipe: Recipe, out: Path) -> dict:
    """Train one feature's encoder, score it and its random-projection control; write weights and card."""
    card_path = out / f"{name}.json"
    if card_path.is_file():
        return json.loads(card_path.read_text())
    out.mkdir(parents=True, exist_ok=True)
    index = sorted(LABELS).index(name)
    label = LABELS[name]
    torch.manual_seed(recipe.seed * 1000 + index)
    encoder, head = Encoder(), readout(label.kind, label.channels)
    _fit(name, encoder, head, train, recipe, np.random.default_rng([recipe.seed, index]), out / f"{name}.ckpt", name)
    encoder.eval()
    feature_score = score(name, encoder, head, val, recipe.seed)

    projection_seed = recipe.seed * 1000 + 500 + index
    control = random_projection(projection_seed)
    torch.manual_seed(projection_seed)
    control_head = readout(label.kind, label.channels)
    _fit(name, control, control_head, train, recipe, np.random.default_rng([recipe.seed, index, 1]), None,
         f"{name} (random projection)")
    control_score = score(name, control, control_head, val, recipe.seed)

    torch.save(encoder.state_dict(), out / f"{name}.pt")
    card = {
        "feature": name, "target": label.kind, "channels": label.channels,
        "loss": {"dense": "L1", "vector": "L1", "multilabel": "binary cross-entropy"}.get(label.kind, "cross-entropy"),
        "score": {"dense": "L1", "vector": "L1", "multilabel": "Hamming error"}.get(label.kind, "error rate"),
        "data": {"train": f"{len(train)} frames of the train buildings {sorted(set(train.building))}",
                 "val": f"{len(val)} frames of the val buildings {sorted(set(val.building))}"},
        "recipe": asdict(recipe),
        "val_error": feature_score, "random_projection_val_error": control_score,
        "random_projection_seed": projection_seed,
        "beats_random_projection": feature_score < control_score,
    }
    card_path.write_text(json.dumps(card, indent=1) + "\n")
    (out / f"{name}.ckpt").unlink(missing_ok=True)
    return card


def train_bank(features: list[str], recipe: Recipe, out: Path) -> list[dict]:
    cache = out / "frames"
    train = load_or_render("train", recipe.train_frames, recipe.seed, cache)
    val = load_or_render("val", recipe.val_frames, recipe.seed, cache)
    return [train_feature(name, train, val, recipe, out) for name in tqdm(features, desc="features", unit="feature")]
